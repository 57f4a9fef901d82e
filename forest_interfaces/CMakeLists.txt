# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
cmake_minimum_required(VERSION 3.16)
project(forest_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

set(msg_files
  "msg/StowIntent.msg"
  "msg/ItemProperties.msg"
  "msg/StowContext.msg"
  "msg/StowOutcome.msg"
  "msg/StowGroundTruth.msg"
  "msg/ForesightResult.msg"
  "msg/ForesightScore.msg"
  "msg/DloEstimate.msg"
  "msg/PlannerChoice.msg"
  "msg/BinState.msg"
  "msg/PodStow.msg"
  "msg/StowBranch.msg"
  "msg/ItemDimensions.msg"
)
set(srv_files
  "srv/PredictStow.srv"
  "srv/PredictPod.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  DEPENDENCIES std_msgs sensor_msgs
)

# ROS 2 from pip wheels: imported targets carry include paths of the wheel build machine.
# A no-op on a regular /opt/ros install, where those paths exist.
include(cmake/pip_ros_include_fix.cmake)
forest_fix_pip_ros_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
