# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'ehs_planner'


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.*')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'ehs_runtime'],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'Discrete-time minimum-time nonlinear-filter trajectory planner with velocity and '
        'acceleration bounds (Zanasi et al. 2000; eqs 31-33 of the PPC paper), plus the '
        'planner node.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'planner_node = ehs_planner.planner_node:main',
        ],
    },
)
