# Parameters of receiver_grasp_planner (--ros-args --params-file this file).
/**:
  ros__parameters:
    scene: scenes/handoff.yaml
    arm: receiver              # the scene arm whose gripper receives
    gripper: ""                # empty: that arm's gripper from the scene
    n_receiver: 70000          # n_r
    k_receiver: 6              # K_r
    n_chains: 32
    seed: 0
    target_angle: .nan         # G [rad]; NaN: from the arms' placement in the scene
    k_d: 100.0
    k_a: 1.0
    k_c: 15.0
    k_o: 1.0
    k_dg: 2.0
    k_ag: 1.0
    gws_mu: 0.5
    gws_cone_edges: 8
    min_rim_margin: 0.0        # [m]; e.g. 0.005: refuse receivers with a pad on an edge
    sweep_clearance: 0.0       # [m] refuse receivers whose closing (or the hander's opening) comes nearer the other hand; 0: off
    max_tip_fingers: 64        # refuse receivers with more fingers touching by their tips alone (64: off)
    place_clear: true          # refuse receivers whose hand is under the object where it is set down
    hold_weight: true          # refuse receivers the grip force cannot hold the object with
    physics_trial: false       # try each receiver in PyBullet (hand alone, object unpinned) before accepting it
    object_density: 500.0      # kg/m^3, for the object's weight
