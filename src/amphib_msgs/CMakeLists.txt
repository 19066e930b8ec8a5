cmake_minimum_required(VERSION 3.8)
project(amphib_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VehicleState.msg"
  "msg/DriverInput.msg"
  "msg/MotionCue.msg"
  "msg/RollTerm.msg"
  "msg/RollSegment.msg"
  "msg/RollIdResult.msg"
  "msg/SoundCue.msg"
  "msg/CockpitInstruments.msg"
  "srv/SimCommand.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
