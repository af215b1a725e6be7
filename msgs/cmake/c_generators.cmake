# Run only the rosidl generators rclpy needs. rosidl_generate_interfaces() runs every
# generator registered by a package found before it, and rosidl_default_generators (and
# std_msgs' own exports) find the C++ ones too. rclpy reaches a message through its C type
# support (rosidl_typesupport_c dispatching to fastrtps_c or introspection_c) and its
# rosidl_generator_py extension, never through the C++ headers and type supports, which
# are most of the compile time. Consequence: these packages cannot be used from C++ code.
# Include after every find_package() and before rosidl_generate_interfaces().
set(_rtr_cpp_generators
  rosidl_generator_cpp rosidl_typesupport_cpp
  rosidl_typesupport_fastrtps_cpp rosidl_typesupport_introspection_cpp)
set(_rtr_kept "")
foreach(_extension IN LISTS AMENT_EXTENSIONS_rosidl_generate_idl_interfaces)
  string(REPLACE ":" ";" _parts "${_extension}")
  list(GET _parts 0 _package)
  if(NOT _package IN_LIST _rtr_cpp_generators)
    list(APPEND _rtr_kept "${_extension}")
  endif()
endforeach()
set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces "${_rtr_kept}")
message(STATUS "msgs: rosidl generators run: ${_rtr_kept}")
