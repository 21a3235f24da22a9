cmake_minimum_required(VERSION 3.5)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
# TERRASIM_PYTHON_ONLY (tools/build_interfaces.sh sets it): generate the C and
# Python code only, which is all rclpy needs, and skip the C++ generators and
# type supports (about half the build time).  The definitions, and so the type
# hashes, are the same either way.
option(TERRASIM_PYTHON_ONLY "Generate only the C and Python interface code" OFF)
if(TERRASIM_PYTHON_ONLY)
  foreach(_pkg rosidl_cmake rosidl_generator_type_description rosidl_generator_c
      rosidl_typesupport_introspection_c rosidl_typesupport_fastrtps_c
      rosidl_typesupport_c rosidl_generator_py)
    find_package(${_pkg} REQUIRED)
  endforeach()
  # The fastrtps C type support finds its C++ sibling, which registers the C++
  # generators: find them now (their configs are included once) and drop
  # their extensions, so that only C and Python code is generated and built.
  foreach(_pkg rosidl_generator_cpp rosidl_typesupport_cpp
      rosidl_typesupport_introspection_cpp rosidl_typesupport_fastrtps_cpp)
    find_package(${_pkg} QUIET)
  endforeach()
  set(_kept "")
  foreach(_ext IN LISTS AMENT_EXTENSIONS_rosidl_generate_idl_interfaces)
    if(NOT _ext MATCHES "_cpp:")
      list(APPEND _kept "${_ext}")
    endif()
  endforeach()
  set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces "${_kept}")
else()
  find_package(rosidl_default_generators REQUIRED)
endif()
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "action/LookupTransform.action"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
