# Parameters of jaco_sim_driver (ros2 run ... --ros-args --params-file this file).
# Every parameter is declared by the node with a description and a range.
/**:
  ros__parameters:
    scene: scenes/handoff.yaml    # relative to the config directory
    arms: [hander, receiver]      # one sub-namespace <arm> per simulated arm
    object: ""                    # object at start, resting on the table ("" = the scene's)
    gui: false                    # true: PyBullet GUI; false: headless (DIRECT)
    time_step: 0.0020833333333333333  # 1/480 s physics step (at most 1/240 s)
    real_time: true               # pace the physics with the wall clock
    joint_state_rate: 100.0       # Hz, <arm>/joint_states
    tracking_tolerance: 0.01      # rad, final tracking error of a successful trajectory
    density: 500.0                # kg/m^3, object mass = density x mesh volume (ESTIMATE)
    mu_object: 0.0                # finger pad-object friction; 0 = the gripper yaml's (0.5)
    mu_table: 0.5                 # table-object friction (ESTIMATE)
    finger_force: 0.0             # N per finger; 0 = rated grip force / 3 (gripper yaml)
    gripper_timeout: 4.0          # s, longest closing before the command fails
    object_pose_rate: 50.0        # Hz, /handoff/object_pose (at least 30)
    task_timeout: 60.0            # s, longest service wait beyond 3x its simulated duration
    lockstep: false               # true: physics only while a command runs (as handoff execute)
