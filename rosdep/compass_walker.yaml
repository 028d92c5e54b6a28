# rosdep keys of compass_walker's pip-only runtime dependencies: rosdistro's rosdep/python.yaml has
# no key for these (checked against ros/rosdistro at 8468e88, 2026-08-22). Named as rosdistro names
# its pip keys (python3-<name>-pip, '*': pip). Add this file as a rosdep source before
# `rosdep install` (README, "Installing as a ROS 2 package"):
#   echo "yaml file://$PWD/rosdep/compass_walker.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-compass-walker.list
#   rosdep update
python3-mcap-pip:
  '*':
    pip:
      packages: [mcap]
python3-foxglove-sdk-pip:
  '*':
    pip:
      packages: [foxglove-sdk]
python3-imageio-ffmpeg-pip:
  '*':
    pip:
      packages: [imageio-ffmpeg]
python3-dask-pip:
  '*':
    pip:
      packages: [dask]
python3-distributed-pip:
  '*':
    pip:
      packages: [distributed]
