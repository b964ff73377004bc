# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'ehs_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.*')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.*')),
    ],
    install_requires=[
        'setuptools',
        'numpy',
        'PyYAML',
        'rosbags',
        'ehs_runtime',
        'ehs_observers',
        'ehs_planner',
        'ehs_controller',
        'ehs_hardware',
        'ehs_plant',
        'ehs_workbench',
    ],
    # Per role (README, "Install for a role"): the live view's WebSocket server, and the
    # study's figures; a rig needs neither.
    extras_require={
        'live': ['foxglove-sdk'],
        'study': ['ehs_workbench[plots]'],
        'all': ['foxglove-sdk', 'ehs_workbench[all]'],
    },
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'Bring-up of the ehs_ppc node graph: the launcher, the composed container, the board '
        'bring-up, the MCAP recorder, the live view, the monitor and the study command.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ehs_launch = ehs_bringup.launcher:main',
            'recorder_node = ehs_bringup.recorder_node:main',
            'live_view_node = ehs_bringup.live_view_node:main',
            'ehs_study = ehs_bringup.study:main',
        ],
    },
)
