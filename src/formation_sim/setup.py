"""Package setup for formation_sim (ament_python)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'formation_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.yaml')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/formations', glob('config/formations/*.yaml')),
        ('share/' + package_name + '/worlds', glob('worlds/*.yaml')),
        ('share/' + package_name + '/maps', glob('maps/*.npz')),
        ('share/' + package_name + '/security', glob('security/*.xml')),  # SROS2 policy (README)
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Formation developers',
    maintainer_email='formation@example.com',
    description='Simulator of Pioneer 3-AT robots with SICK LMS-200 / Hokuyo URG-04LX lasers in office worlds, and the a-priori stochastic map builder and server.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim = formation_sim.sim_node:main',
            'map_server = formation_sim.map_server_node:main',
            'build_prior_map = formation_sim.build_prior_map:main',
            'benchmark_scan = formation_sim.benchmark_scan:main',
            'mission_monitor = formation_sim.mission_monitor_node:main',
            'recorder = formation_sim.recorder_node:main',
            'live_view = formation_sim.live_view_node:main',
            'map_draws = formation_sim.map_draws:main',
        ],
    },
)
