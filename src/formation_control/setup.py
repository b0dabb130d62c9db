"""Package setup for formation_control (ament_python)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'formation_control'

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
    description='Spring-damper formation control: the virtual-force model of the formation (also the localization motion model), leader and follower controllers.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'leader = formation_control.leader_node:main',
            'follower = formation_control.follower_node:main',
            'scenarios = formation_control.scenarios_cli:main',
        ],
    },
)
