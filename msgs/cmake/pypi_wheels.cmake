# The ROS 2 wheels on PyPI were built in a manylinux container: their exported
# *__rosidl_generator_py targets name that container's Python and numpy headers
# (/opt/python/cp311-cp311/...), which do not exist here, and CMake refuses a target
# whose include directory is missing. Point them at this interpreter's headers instead.
# Include after the find_package() calls of the message dependencies.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
  OUTPUT_VARIABLE _rtr_numpy_include OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
get_property(_rtr_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _rtr_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs MATCHES "/opt/python/")
    set(_fixed "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "numpy")
        list(APPEND _fixed "${_rtr_numpy_include}")
      elseif(_dir MATCHES "^/opt/python/")
        list(APPEND _fixed "${Python3_INCLUDE_DIRS}")
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()
