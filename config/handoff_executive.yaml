# Parameters of handoff_executive (ros2 run ... --ros-args --params-file this file).
# Every parameter is declared by the node with a description and a range.
/**:
  ros__parameters:
    scene: scenes/handoff.yaml    # relative to the config directory
    # The demo's defaults: the cube handoff that the bag-recorded test executes (n = 20,000,
    # seed 1, the receivers re-planned warm with their IK, the handoff pose chosen: thesis
    # §6.3). It succeeds; most seeds and objects do not yet (README, "Measured"). A goal's
    # non-zero values win.
    n_hander: 20000               # n_h for /plan_handoff (thesis: 70,000)
    k_hander: 6                   # K_h
    n_receiver: 20000             # n_r, also of the receiver re-plan on the held object
    k_receiver: 6                 # K_r
    seed: 1                       # a goal's seed >= 0 wins
    replan_warm: true             # seed the re-plan with the planned receivers (§6.3)
    replan_ik: true               # receiver IK inside the re-plan's search
    placement: optimize           # fixed: the scene's handoff.X_WO; optimize: chosen (§6.3)
    plan_timeout: 600.0           # s, longest wait for /plan_handoff
    service_timeout: 120.0        # s, longest wait for one driver or motion-planner call
