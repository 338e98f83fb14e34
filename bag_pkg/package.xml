<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bag_pkg</name>
  <version>0.1.0</version>
  <description>rosbag2-compatible MCAP bag reading, writing and recovery in pure Python (no rosbag2 needed).</description>
  <maintainer email="maintainers@example.com">Instrument tracking maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>common_pkg</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <!-- lz4 is optional: only bags whose chunks another writer compressed with lz4 need it. -->
  <exec_depend>python3-lz4</exec_depend>
  <!-- mcap (the Python MCAP library) and rosbags (its rosbag2 reader reads sqlite3 .db3
       bags) have no rosdep key: they come from PyPI, pinned in the workspace's
       requirements.txt and docker/requirements-docker.txt. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
