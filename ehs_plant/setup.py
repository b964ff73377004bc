# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
import os

from setuptools import find_packages, setup

package_name = 'ehs_plant'


def config_files():
    """Every file under config/, keeping sub-folders (installed to share/<pkg>/config)."""
    out = []
    for folder, _dirs, files in os.walk('config'):
        if files:
            out.append(
                (
                    os.path.join('share', package_name, folder),
                    [os.path.join(folder, f) for f in sorted(files)],
                )
            )
    return out


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *config_files(),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML'],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'Simulated electro-hydraulic rotary actuator (eqs 1-4, Table 1 of the PPC paper), '
        'the nominal model every ehs_ppc package loads, and the node-graph contract '
        '(topics, QoS, stamps).'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant_node = ehs_plant.plant_node:main',
            'ehs_board_emulator = ehs_plant.board.emulator:main',
            'valve_driver_node = ehs_plant.valve_driver_node:main',
        ],
    },
)
