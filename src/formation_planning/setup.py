"""Package setup for formation_planning (ament_python)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'formation_planning'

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
    description='Sampled risk maps, global minimum-risk planner, local risk-cost planner with probabilistic field of view.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'risk_map = formation_planning.risk_map_node:main',
            'global_planner = formation_planning.global_planner_node:main',
            'local_planner = formation_planning.local_planner_node:main',
            'benchmark = formation_planning.benchmark:main',
            'benchmark_local = formation_planning.benchmark_local:main',
            'figures = formation_planning.figures:main',
        ],
    },
)
