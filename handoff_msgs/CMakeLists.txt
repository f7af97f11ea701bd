cmake_minimum_required(VERSION 3.16)
project(handoff_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ObjectDescription.msg"
  "msg/Contact.msg"
  "msg/GraspCandidate.msg"
  "msg/GraspPair.msg"
  "msg/RankedGrasp.msg"
  "msg/RankedGrasps.msg"
  "msg/ExecutionResult.msg"
  "msg/RejectionCode.msg"
  "msg/GraspAttempt.msg"
  "msg/GraspAttempts.msg"
  "msg/HandoffFailure.msg"
  "msg/HandoffPhase.msg"
  "msg/ArmSnapshot.msg"
  "msg/PhaseStats.msg"
  "msg/ContactEvent.msg"
  "msg/HandState.msg"
  "srv/PlanHandoff.srv"
  "srv/EvaluateReceiverGrasps.srv"
  "srv/PlanArmTrajectory.srv"
  "srv/GripperCommand.srv"
  "srv/ResetScene.srv"
  "srv/ExecuteTrajectory.srv"
  "srv/SimMonitor.srv"
  "action/ExecuteHandoff.action"
  DEPENDENCIES std_msgs geometry_msgs shape_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The ROS 2 wheels from PyPI export targets whose include directories point at
# the machine that built them (/opt/python/...). Point them at this machine's
# Python and NumPy headers. On a ROS install from apt every path exists and
# this loop changes nothing.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported_targets)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _includes)
    continue()
  endif()
  set(_fixed "")
  set(_changed FALSE)
  foreach(_dir IN LISTS _includes)
    if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
      set(_changed TRUE)
      if(_dir MATCHES "numpy")
        list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
      else()
        list(APPEND _fixed ${Python3_INCLUDE_DIRS})
      endif()
    else()
      list(APPEND _fixed "${_dir}")
    endif()
  endforeach()
  if(_changed)
    list(REMOVE_DUPLICATES _fixed)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()
