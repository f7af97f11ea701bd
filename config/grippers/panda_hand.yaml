# The Franka Emika Panda's parallel hand, from the URDF and meshes that ship inside the
# pybullet package (pybullet_data/franka_panda/panda.urdf, Apache-2.0; read from the
# installed package at run time, not copied here). Everything geometric comes from that
# URDF (handoff_core.gripper_urdf): the hand and finger collision meshes, the two
# prismatic finger joints (0 .. 0.04 m each, 0: closed), masses. Units: m, kg, N.
name: panda_hand
urdf: package://pybullet_data/franka_panda/panda.urdf

# G is panda_hand's own frame (+z along the fingers; the fingers slide along +-y), on the
# flange 58.4 mm behind the fingers' base: the simulator, the motion stack and the
# executive take a palm link's frame as G, so a gripper whose URDF is used as it is keeps
# X_LG = identity (kg3.urdf, written from kg3.yaml, has G as its palm link frame).
palm: {link: panda_hand, X_LG: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}}

finger_joints: [panda_finger_joint1, panda_finger_joint2]
surface_sample_spacing: 0.015

# One virtual contact on each finger's inner face (generated from the finger mesh).
pads:
  - {link: panda_leftfinger}
  - {link: panda_rightfinger}

q_open: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
eigengrasps:
  close: {panda_finger_joint1: -0.04, panda_finger_joint2: -0.04}

closing: {kind: parallel_jaw, step: 0.002}

physical:
  friction: 0.5
  # Franka's published figures for the Hand: 70 N continuous grasping force (140 N
  # maximum), 3 kg payload of the arm.
  grip_force: 70.0
  payload: 3.0
