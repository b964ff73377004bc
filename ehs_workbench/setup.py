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
    # The batch engine's compiled kernels (ehs_workbench.batch); without it every run takes
    # the scalar engine. The optimiser cma is the second of ehs_tune's two.
    extras_require={'batch': ['numba'], 'cma': ['cma']},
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
