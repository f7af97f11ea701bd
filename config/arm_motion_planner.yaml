# Parameters of arm_motion_planner (ros2 run ... --ros-args --params-file this file).
# Every parameter is declared by the node with a description and a range.
/**:
  ros__parameters:
    scene: scenes/handoff.yaml      # relative to the config directory
    planner: RRTConnect             # OMPL geometric planner: RRTConnect, RRT, PRM, KPIECE1, ...
    planning_timeout: 1.0           # s, OMPL search limit per plan
    collision_resolution: 0.02      # rad, joint step of OMPL's motion checks
    planner_range: 0.0              # rad, RRT extension length (0: OMPL's default)
    simplify_timeout: 0.1           # s, path simplification (0: none)
    padding: 0.01                   # m, clearance from table, object, other arm in free motion
    self_padding: 0.0               # m, clearance between the arm's own links
    contact_tolerance: 0.003        # m, palm penetration of the target object accepted on approach
    finger_tolerance: 0.005         # m, open-finger penetration of the target accepted on approach
    approach_distance: 0.10         # m, pre-grasp offset of ranked grasps (back along palm -z)
    approach_step: 0.005            # m, Cartesian step of the straight approach
    approach_max_joint_step: 0.1    # rad, largest joint change per approach step
    approach_velocity_scale: 0.5    # approach speed, fraction of the limits
    dense_resolution: 0.01          # rad, joint step of the final trajectory collision check
    trajectory_dt: 0.02             # s, sample period of published trajectories
    velocity_scale: 1.0             # fraction of the JACO's joint velocity limits
    acceleration_scale: 1.0         # fraction of the JACO's joint acceleration limits
    max_goal_candidates: 3          # IK solutions handed to the planner
    ik_attempts: 8                  # IK calls to find them
    seed: 0                         # IK restarts; OMPL's global seed (first plan only)
    use_scene_object: true          # avoid the scene's object at rest until ranked grasps name one
    follow_ranked_grasps: true      # plan + publish the first feasible ranked grasp (the bring-up
                                    # sets false when handoff_executive drives the arms)
