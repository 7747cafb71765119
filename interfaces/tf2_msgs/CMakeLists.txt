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

# Installed with a RUNPATH relative to where each file lands ($ORIGIN), so the libraries and
# the Python extensions load whatever LD_LIBRARY_PATH the process has (a process started from
# another environment's ROS tools keeps that one's): the libraries find their siblings in lib/,
# the extensions in <python dir>/tf2_msgs find lib/ up from there.
file(RELATIVE_PATH _ext2lib "${CMAKE_INSTALL_PREFIX}/${PYTHON_INSTALL_DIR}/${PROJECT_NAME}"
  "${CMAKE_INSTALL_PREFIX}/lib")
get_property(_built DIRECTORY PROPERTY BUILDSYSTEM_TARGETS)
foreach(_target IN LISTS _built)
  get_target_property(_type ${_target} TYPE)
  if(_type STREQUAL "MODULE_LIBRARY")
    set_target_properties(${_target} PROPERTIES INSTALL_RPATH "$ORIGIN/${_ext2lib}")
  elseif(_type STREQUAL "SHARED_LIBRARY")
    set_target_properties(${_target} PROPERTIES INSTALL_RPATH "$ORIGIN")
  endif()
endforeach()

# The rmw loads a message's C type support library by its bare name (dlopen), found on
# LD_LIBRARY_PATH or among the libraries already loaded: the extension rclpy imports
# (<pkg>_s__rosidl_typesupport_c) needs them, so importing it loads them through its RUNPATH.
set(_ext "${PROJECT_NAME}_s__rosidl_typesupport_c")
foreach(_impl rosidl_typesupport_fastrtps_c rosidl_typesupport_introspection_c)
  if(TARGET ${_ext} AND TARGET ${PROJECT_NAME}__${_impl})
    target_link_libraries(${_ext} PRIVATE ${PROJECT_NAME}__${_impl})
  endif()
endforeach()
if(TARGET ${_ext})
  target_link_options(${_ext} PRIVATE "LINKER:--no-as-needed")
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
