<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lirl_ros</name>
  <version>0.1.0</version>
  <description>
    Online inverse reinforcement learning with leveraged Gaussian processes (LIRL) on ROS 2:
    an objectworld simulator, demonstrators of any proficiency in [-1, 1], an online learner
    publishing the learned reward and its EVD, MCAP recording and replay.
  </description>
  <maintainer email="lirl_ros@example.com">lirl_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>lirl_interfaces</exec_depend>
  <!-- a colcon build of lirl_ros checks that lirl_interfaces is there (setup.py,
       docs/colcon.md): built first, or installed by rosdep, before lirl_ros -->
  <build_depend>lirl_interfaces</build_depend>

  <!-- Python libraries (rosdep keys; test/test_package_deps.py checks them against the
       imports). rosbags brings its own decompressors (lz4, zstd). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- pip-only (no rosdep keys; scripts/bootstrap.sh installs them from requirements.lock):
       foxglove-sdk (nodes/foxglove_bridge.py), dask and distributed (cluster sweeps of lirl bench) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_index_python</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
