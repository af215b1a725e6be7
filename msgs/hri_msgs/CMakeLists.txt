cmake_minimum_required(VERSION 3.8)
project(hri_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/pypi_wheels.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/c_generators.cmake)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/EngagementLevel.msg"
  "msg/IdsList.msg"
  "msg/NormalizedPointOfInterest2D.msg"
  "msg/Skeleton2D.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
