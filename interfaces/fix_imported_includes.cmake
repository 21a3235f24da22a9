# Passed as CMAKE_PROJECT_INCLUDE when building these interface packages
# against the PyPI ROS 2 wheels (tools/build_interfaces.sh).
#
# The wheels' exported targets <pkg>::<pkg>__rosidl_generator_py list the
# include directories of the machine that built the wheels
# (/opt/python/cp3xx-.../include/...).  They do not exist here, and CMake's
# generate step stops with "Imported target ... includes non-existent path".
# At the end of the top-level CMakeLists this drops, from every such imported
# target of the directory, the include entries that do not exist (generator
# expressions are kept).  Nothing in the venv is changed.

function(terrasim_drop_missing_includes)
  get_property(targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    if(NOT target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(kept "")
    foreach(dir IN LISTS dirs)
      if(dir MATCHES "^\\$<" OR EXISTS "${dir}")
        list(APPEND kept "${dir}")
      endif()
    endforeach()
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
  endforeach()
endfunction()

if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL terrasim_drop_missing_includes)
endif()
