# rosdep keys of hwm_sim's PyPI-only dependencies, for a rosdep that does not define them yet:
#   echo "yaml file://$PWD/rosdep/hwm_sim.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-hwm_sim.list
#   rosdep update && rosdep install --from-paths . --ignore-src -y
python3-rosbags-pip:
  debian: {pip: {packages: [rosbags]}}
  ubuntu: {pip: {packages: [rosbags]}}
python3-mcap-pip:
  debian: {pip: {packages: [mcap]}}
  ubuntu: {pip: {packages: [mcap]}}
python3-mcap-ros2-support-pip:
  debian: {pip: {packages: [mcap-ros2-support]}}
  ubuntu: {pip: {packages: [mcap-ros2-support]}}
python3-pyarrow-pip:
  debian: {pip: {packages: [pyarrow]}}
  ubuntu: {pip: {packages: [pyarrow]}}
python3-threadpoolctl-pip:
  debian: {pip: {packages: [threadpoolctl]}}
  ubuntu: {pip: {packages: [threadpoolctl]}}
