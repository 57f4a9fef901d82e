# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# The ros-jazzy-* wheels on PyPI export `<pkg>::<pkg>__rosidl_generator_py` targets whose
# INTERFACE_INCLUDE_DIRECTORIES name the Python and NumPy include folders of the machine the
# wheels were built on (/opt/python/cp311-cp311/...). CMake rejects non-existent include
# paths of imported targets at generate time. This drops the missing entries and adds this
# interpreter's Python and NumPy include folders instead. Where the paths exist (a regular
# /opt/ros install) nothing changes.
function(forest_fix_pip_ros_include_dirs)
  if(CMAKE_VERSION VERSION_LESS 3.21)
    return()
  endif()
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    if(NOT _target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped FALSE)
    foreach(_dir IN LISTS _dirs)
      if(EXISTS "${_dir}" OR _dir MATCHES "^\\$<")
        list(APPEND _kept "${_dir}")
      else()
        set(_dropped TRUE)
      endif()
    endforeach()
    if(_dropped)
      list(APPEND _kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      list(REMOVE_DUPLICATES _kept)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
      message(STATUS "forest_interfaces: fixed include dirs of ${_target}")
    endif()
  endforeach()
endfunction()
