# JACO + KG-3 hands over to a Franka Emika Panda with its parallel hand (issue 11): two
# different robots. The Panda is pybullet's own URDF and meshes, read from the installed
# pybullet package at run time (package://pybullet_data/...), its kinematics and limits
# in robots/panda.yaml, its hand in grippers/panda_hand.yaml. World frame W: on the floor,
# z up, x from the hander's base towards the receiver's.
# Poses: position [m], rpy [rad] (fixed-axis roll-pitch-yaw).
name: jaco_to_panda

table:
  # A support table between the two arms; the object rests on its top face.
  size: [0.80, 0.80, 0.70]              # x, y, z [m]
  X_WT: {position: [0.55, 0.0, 0.35], rpy: [0.0, 0.0, 0.0]}   # table box centre

arms:
  # Independent manipulators: each on its own base (no shared structure).
  hander:
    robot: robots/jaco.yaml
    gripper: grippers/kg3.yaml
    urdf: robots/jaco_kg3.urdf
    X_WB: {position: [0.0, 0.0, 0.70], rpy: [0.0, 0.0, 0.0]}
    home: [0.0, 3.40, 1.40, 0.0, 2.0, 0.0]   # jaco_joint_1..6 [rad]
  receiver:
    robot: robots/panda.yaml
    gripper: grippers/panda_hand.yaml
    urdf: package://pybullet_data/franka_panda/panda.urdf
    X_WB: {position: [1.10, 0.0, 0.70], rpy: [0.0, 0.0, 3.141592653589793]}
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # panda_joint1..7: Franka's "ready"

object:
  id: cube                               # default object (Table 5.1 id or a mesh path)
  # The object rests on the table top at this xy and yaw; z follows from its lowest point.
  rest_on_table: {xy: [0.40, 0.0], yaw: 0.0}

handoff:
  # Where the hander presents the object to the receiver (object frame origin, in W).
  X_WO: {position: [0.55, 0.0, 1.05], rpy: [0.0, 0.0, 0.0]}

final:
  # Where the receiver places the object (thesis §1 step 5): resting on the table on the
  # receiver's side. z is the object frame's height for the default object (the cube,
  # 73 mm: table top + 36.5 mm); the executive keeps xy and orientation and sets z so that
  # the lowest point of any other object touches the table top.
  X_WO: {position: [0.70, 0.0, 0.7365], rpy: [0.0, 0.0, 0.0]}
