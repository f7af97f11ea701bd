# Parameters of hander_grasp_planner (ros2 run ... --ros-args --params-file this file).
# Every parameter is declared by the node with a description and a range.
/**:
  ros__parameters:
    scene: scenes/handoff.yaml    # relative to the config directory
    arm: hander                   # the scene arm that executes the hander grasp
    n_hander: 70000               # n_h: annealing iterations (thesis §5.3.3)
    k_hander: 6                   # K_h: grasps kept and re-ranked by GWS
    n_chains: 32                  # annealing chains evaluated together as one batch
    seed: 0
    k_d: 100.0                    # weights of eq 3.1 (see heuristics.HeuristicWeights)
    k_a: 1.0
    k_c: 15.0
    k_o: 1.0
    vertex_k: 8                   # c_v over the k nearest vertices (eq 3.4)
    ik_check_interval: 500        # §3.2.2
    gws_mu: 0.5                   # Coulomb friction of the GWS cones
    gws_cone_edges: 8
    max_tip_fingers: 64           # refuse grasps with more fingers touching by their tips alone (64: off)
    hold_weight: true             # refuse grasps the grip force cannot lift the object with
    physics_trial: false          # try each grasp in PyBullet (hand alone, lift) before accepting it
    object_density: 500.0         # kg/m^3, for the object's weight
    progress_period: 1.0          # s between progress log lines
    # Algorithm 1 steps 3-7 (PlanHandoff.evaluate_pairs): receiver services, round-robin;
    # relative names resolve in the hander's namespace (receiver_1/evaluate_receiver_grasps)
    receiver_services: ["evaluate_receiver_grasps"]
    receiver_timeout: 120.0       # s for all receiver evaluations of one plan
