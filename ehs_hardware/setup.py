# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'ehs_hardware'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.*')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'ehs_runtime'],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'The real actuator side of ehs_ppc: the actuator contract, its backends and safety '
        'supervisor, the I/O board protocol, link and calibration, and the valve driver node.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'valve_driver_node = ehs_hardware.valve_driver_node:main',
        ],
    },
)
