# rosdep keys of ehs_ppc that rosdistro does not define (checked against the snapshot of
# rosdistro's keys in rosdistro_keys_jazzy.txt, whose first line gives its commit and date):
# Python libraries that are on PyPI only, or not packaged for Ubuntu Noble / Debian Bookworm
# at the versions ehs_ppc needs. Each installs with pip, as rosdistro's own *-pip keys do; the
# versions are pinned in requirements.txt.
#
# Register this file once, then update rosdep (README, "In a ROS 2 workspace"):
#   echo "yaml file://$PWD/rosdep/ehs_ppc.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ehs-ppc.list
#   rosdep update
python3-cma-pip:  # ehs_tune's CMA-ES optimiser
  debian:
    pip:
      packages: [cma]
  ubuntu:
    pip:
      packages: [cma]
python3-distributed-pip:  # ehs_campaign and ehs_tune on a Dask cluster (dask[distributed])
  debian:
    pip:
      packages: ['dask[distributed]']
  ubuntu:
    pip:
      packages: ['dask[distributed]']
python3-foxglove-sdk-pip:  # the live view's WebSocket server (ehs_bringup live_view_node)
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-mcap-pip:  # rosbag2 MCAP bags (the recorder, the bag tools)
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-pyarrow-pip:  # campaign results as Parquet
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
