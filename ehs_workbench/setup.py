# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'ehs_workbench'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.*')),
        ('share/' + package_name + '/config/campaigns', glob('config/campaigns/*.*')),
        ('share/' + package_name + '/config/tuning', glob('config/tuning/*.*')),
        ('share/' + package_name + '/config/models', glob('config/models/*.*')),
    ],
    # A rig needs only the scenarios, the bags and the offline loop: the rest is per role.
    install_requires=[
        'setuptools',
        'numpy',
        'PyYAML',
        'mcap',
        'rosbags',
        'ehs_runtime',
        'ehs_observers',
        'ehs_planner',
        'ehs_controller',
        'ehs_hardware',
        'ehs_plant',
    ],
    zip_safe=True,
    maintainer='ehs_ppc maintainers',
    maintainer_email='maintainers@ehs-ppc.org',
    description=(
        "The control engineer's bench for ehs_ppc, without ROS: scenarios, the offline closed "
        'loop, metrics, the latency model, rosbag2 MCAP bags, analysis, plots and robustness '
        'campaigns.'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
    # Per role (README, "Install for a role"). batch: the compiled kernels of campaigns and
    # tuning (without numba every run takes the scalar engine); cma: ehs_tune's CMA-ES.
    extras_require={
        'plots': ['matplotlib'],
        'identify': ['scipy', 'matplotlib'],
        'batch': ['numba'],
        'campaign': ['scipy', 'pyarrow', 'tqdm', 'dask[distributed]', 'numba', 'matplotlib'],
        'cma': ['cma'],
        'tune': ['scipy', 'tqdm', 'dask[distributed]', 'numba', 'cma', 'matplotlib'],
        'all': [
            'matplotlib',
            'scipy',
            'pyarrow',
            'tqdm',
            'dask[distributed]',
            'numba',
            'cma',
        ],
    },
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ehs_offline = ehs_workbench.offline:main',
            'ehs_analyze = ehs_workbench.analyze:main',
            'ehs_bag_recover = ehs_workbench.bag.recover:main',
            'ehs_campaign = ehs_workbench.campaign.cli:main',
            'ehs_identify = ehs_workbench.identify.cli:main',
            'ehs_tune = ehs_workbench.tune.cli:main',
        ],
    },
)
