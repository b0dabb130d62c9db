"""Package setup for formation_localization (ament_python)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'formation_localization'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.yaml')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Formation developers',
    maintainer_email='formation@example.com',
    description='Per-robot feature observers and the leader MD-EKF: leader-centric formation state, JCBB data association, EKF / MD-EKF / Schmidt filters, feature fusion, consistency benchmark.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'observer = formation_localization.observer_node:main',
            'md_ekf = formation_localization.md_ekf_node:main',
            'consistency = formation_localization.consistency:main',
            'benchmark_update = formation_localization.benchmark_update:main',
            'replay = formation_localization.replay:main',
        ],
    },
)
