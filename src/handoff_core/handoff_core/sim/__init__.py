"""PyBullet simulation of the handoff scene: world, arm and gripper control, grasp trial.

ROS-free (the jaco_sim_driver node is a thin shell around `SimDriver`). Trajectories are
`handoff_core.motion.trajectory.Trajectory`, executed along the same interpolation the
motion planner checks. Modules: `bodies` (table, object from its mesh), `robot`
(SimArm), `gripper` (under-actuated close until stall), `executor` (trajectory
tracking), `world` (SimWorld), `driver` (real-time SimDriver), `trial` (the grasp trial,
every arm motion planned by `handoff_core.motion`).
"""
