<?xml version="1.0"?>
<package format="3">
  <name>zed_msgs</name>
  <version>4.2.5</version>
  <description>The ZED wrapper's body-tracking messages (ObjectsStamped and what it holds), in the layout of Stereolabs' zed-ros2-interfaces 4.2.5, for subscribing to ZED skeletons.</description>
  <maintainer email="readtheroom@example.org">readtheroom</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
