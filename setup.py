# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ament_python package forest_ros: the forest_ros nodes and the forest_model library."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'forest_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['forest_ros', 'forest_ros.*',
                                    'forest_model', 'forest_model.*']),
    package_data={'forest_model': ['checkpoints/*.pt']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='forest_ros maintainers',
    maintainer_email='forest-ros@example.com',
    description='FOREST visual foresight for robotic stow, served over ROS 2.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'forest = forest_model.cli:main',
            'foresight_node = forest_ros.foresight_node:main',
            'planner_node = forest_ros.planner_node:main',
            'bag_replay = forest_ros.bag_replay:main',
        ],
    },
)
