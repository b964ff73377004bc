# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'ehs_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.*')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'ehs_runtime', 'ehs_hardware'],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'Simulated electro-hydraulic rotary actuator (eqs 1-4, Table 1 of the PPC paper, eq-60 '
        'disturbances, deviations and sensor effects), its node and the emulated I/O board.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant_node = ehs_plant.plant_node:main',
            'ehs_board_emulator = ehs_plant.emulator.cli:main',
        ],
    },
)
