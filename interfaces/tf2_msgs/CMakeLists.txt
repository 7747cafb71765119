cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs/msg/TFMessage as ROS 2 Jazzy's geometry2 defines it (same text, same type hash).
find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

# The pip wheels' exported targets name the include dirs of the interpreter they were built
# with (/opt/python/cp311-cp311/...); point them at this interpreter's (PIP_PYTHON_INCLUDES).
if(PIP_PYTHON_INCLUDES)
  get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _imported)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs MATCHES "^/opt/python/")
      set_target_properties(${_target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${PIP_PYTHON_INCLUDES}")
    endif()
  endforeach()
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
