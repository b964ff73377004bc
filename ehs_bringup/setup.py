# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
import os

from setuptools import find_packages, setup

package_name = 'ehs_bringup'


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
    install_requires=[
        'setuptools',
        'numpy',
        'PyYAML',
        'mcap',
        'rosbags',
        'matplotlib',
        'scipy',
        'pyarrow',
        'tqdm',
        'dask[distributed]',
        'foxglove-sdk',
    ],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        'Launcher, scenarios, offline closed-loop simulator, MCAP bag recorder and '
        'analysis (paper metrics tables and figures) for ehs_ppc.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ehs_offline = ehs_bringup.offline:main',
            'ehs_launch = ehs_bringup.launcher:main',
            'ehs_analyze = ehs_bringup.analyze:main',
            'ehs_bag_recover = ehs_bringup.bag.recover:main',
            'recorder_node = ehs_bringup.recorder_node:main',
            'live_view_node = ehs_bringup.live_view_node:main',
            'ehs_study = ehs_bringup.study:main',
            'ehs_campaign = ehs_bringup.campaign.cli:main',
        ],
    },
)
