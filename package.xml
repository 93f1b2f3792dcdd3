<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uuvctl</name>
  <version>0.1.0</version>
  <description>Quaternion-based nonlinear PD control of 6-DOF underwater vehicles, with a Fossen-model simulator.</description>
  <maintainer email="maintainers@uuvctl.invalid">uuvctl maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>joy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-openpyxl</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- optuna (robust tuning, its TPE search) has no rosdep key known here: pip install optuna;
       Dask and bokeh, its dashboard (robust tuning on a cluster, optional), neither:
       pip install 'dask[distributed,diagnostics]' -->
  <!-- pymavlink (uuvctl ardusub, the MAVLink bridge) has no rosdep key known here: pip install pymavlink -->
  <!-- PySDL2 + pysdl2-dll (uuvctl joy) and foxglove-sdk (uuvctl view) are taken from pip, which
       ships the SDL2 library with them: pip install PySDL2 pysdl2-dll foxglove-sdk -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
