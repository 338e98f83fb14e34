<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bench_pkg</name>
  <version>0.1.0</version>
  <description>The benchmarks of the project: every figure beside a floor measured in the same run, one table and one JSON file (launch_scripts/run_bench).</description>
  <maintainer email="maintainers@example.com">Instrument tracking maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>common_pkg</exec_depend>
  <exec_depend>bag_pkg</exec_depend>
  <exec_depend>sim_pkg</exec_depend>
  <exec_depend>tracker_pkg</exec_depend>
  <exec_depend>validation_pkg</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-opengl</exec_depend>
  <!-- mcap and pyinstrument have no rosdep key: they come from PyPI, pinned in the
       workspace's requirements. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
