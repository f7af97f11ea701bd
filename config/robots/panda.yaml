# Franka Emika Panda, 7 joints, as a classic DH table (handoff_core.robot_description).
# The robot the scenes load is pybullet's own URDF (pybullet_data/franka_panda/panda.urdf,
# Apache-2.0, read from the installed package); this description gives the planners the
# same kinematics and the limits the URDF does not carry. tests/core/test_panda.py checks
# that dh_forward of this table equals that URDF's forward kinematics to panda_link8.
#
# Sources:
#  [F1] Franka Control Interface documentation, "Robot and interface specifications":
#       the modified (Craig) DH parameters a = (0, 0, 0, 0.0825, -0.0825, 0, 0.088) m,
#       d = (0.333, 0, 0.316, 0, 0.384, 0, 0) m, alpha = (0, -pi/2, pi/2, pi/2, -pi/2,
#       pi/2, pi/2), flange d = 0.107 m; rewritten here as classic DH rows (row i takes
#       a and alpha of modified row i + 1). Joint limits [rad], velocity limits
#       (2.175 x 4, 2.61 x 3 rad/s), acceleration limits (15, 7.5, 10, 12.5, 15, 20,
#       20 rad/s^2) and torque limits (87 x 4, 12 x 3 N m).
#  [U]  pybullet_data/franka_panda/panda.urdf: link masses [kg] (the same limits).
# ESTIMATE: the link cylinders below (radius 0.06 m along each link's body) are a coarse
# stand-in used only by a URDF generated from this file; the scenes use [U]'s meshes.
name: panda
dh_convention: classic

joints:
  - {name: panda_joint1, alpha: -1.5707963267948966, a: 0.0, d: 0.333, theta_sign: 1,
     theta_offset: 0.0, lower: -2.9671, upper: 2.9671, velocity: 2.175, acceleration: 15.0,
     effort: 87.0}
  - {name: panda_joint2, alpha: 1.5707963267948966, a: 0.0, d: 0.0, theta_sign: 1,
     theta_offset: 0.0, lower: -1.8326, upper: 1.8326, velocity: 2.175, acceleration: 7.5,
     effort: 87.0}
  - {name: panda_joint3, alpha: 1.5707963267948966, a: 0.0825, d: 0.316, theta_sign: 1,
     theta_offset: 0.0, lower: -2.9671, upper: 2.9671, velocity: 2.175, acceleration: 10.0,
     effort: 87.0}
  - {name: panda_joint4, alpha: -1.5707963267948966, a: -0.0825, d: 0.0, theta_sign: 1,
     theta_offset: 0.0, lower: -3.1416, upper: 0.0, velocity: 2.175, acceleration: 12.5,
     effort: 87.0}
  - {name: panda_joint5, alpha: 1.5707963267948966, a: 0.0, d: 0.384, theta_sign: 1,
     theta_offset: 0.0, lower: -2.9671, upper: 2.9671, velocity: 2.61, acceleration: 15.0,
     effort: 12.0}
  - {name: panda_joint6, alpha: 1.5707963267948966, a: 0.088, d: 0.0, theta_sign: 1,
     theta_offset: 0.0, lower: -0.0873, upper: 3.8223, velocity: 2.61, acceleration: 20.0,
     effort: 12.0}
  - {name: panda_joint7, alpha: 0.0, a: 0.0, d: 0.107, theta_sign: 1,
     theta_offset: 0.0, lower: -2.9671, upper: 2.9671, velocity: 2.61, acceleration: 20.0,
     effort: 12.0}

links:
  - {name: panda_link0, mass: 2.9, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [0, 0, 0.333]}]}
  - {name: panda_link1, mass: 2.7, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [0, -0.06, 0]}]}
  - {name: panda_link2, mass: 2.73, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [0, 0, 0.316]}]}
  - {name: panda_link3, mass: 2.04, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [0.0825, 0, 0]}]}
  - {name: panda_link4, mass: 2.08, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [-0.0825, 0, 0]}]}
  - {name: panda_link5, mass: 3.0, shapes: [{kind: cylinder, radius: 0.06, from: [0, 0, 0], to: [0, 0, 0.384]}]}
  - {name: panda_link6, mass: 1.3, shapes: [{kind: cylinder, radius: 0.05, from: [0, 0, 0], to: [0.088, 0, 0]}]}
  - {name: panda_link7, mass: 0.2, shapes: [{kind: cylinder, radius: 0.05, from: [0, 0, 0], to: [0, 0, 0.107]}]}

# The hand (config/grippers/panda_hand.yaml, G = panda_hand's frame): turned by -pi/4
# about the flange axis [U].
gripper_mount:
  xyz: [0.0, 0.0, 0.0]
  rpy: [0.0, 0.0, -0.7853981633974483]
