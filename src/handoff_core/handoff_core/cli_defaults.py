"""The option defaults of the `handoff` parsers, importable without numpy (issue 14).

Building a parser (`handoff --help`, `handoff plan --help`, ...) imports only this module
and argparse: the dataclasses the defaults come from (`HanderParams`, `ExecutionParams`,
`SimParams`, ...) import numpy, trimesh or PyBullet, so the values the parsers show are
repeated here, one namespace per dataclass with its field names. The command functions
build the real dataclasses from the parsed options. `tests/core/test_cli_startup.py`
checks that every value here equals the default of its source, so a changed default
fails that test until it is changed here too. The plain constants with no heavier home
(the default scene, the known object ids) live here only, and `scene` and `objects`
import them.
"""

from __future__ import annotations

from types import SimpleNamespace

DEFAULT_SCENE = "scenes/handoff.yaml"
"""The default scene file (config-relative); `handoff_core.scene` imports it from here."""

KNOWN_OBJECT_IDS = (
    "small_box",
    "large_box",
    "small_cylinder",
    "large_cylinder",
    "cube",
    "sphere",
)
"""The Table 5.1 object ids, in order; `handoff_core.objects` imports them from here."""

METHOD_NAMES = (
    "thesis",
    "baseline",
    "no-receiver-ranking",
    "no-hull-penalty",
    "no-pair-heuristics",
    "no-weight-hold",
    "tip-grip",
    "physics-trial",
    "receiver-trial",
)
"""The keys of `handoff_core.evaluation.methods.METHODS`, in its order."""

HANDER = SimpleNamespace(
    n_iterations=70_000,
    k=6,
    n_chains=32,
    seed=0,
    handoff_ik=True,
    physics_trial=False,
    max_tip_fingers=64,
)
"""Defaults of `handoff_core.params.HanderParams` (n_h, K_h, chains, seed, IK at the
handoff pose, the grasp trial in the simulator, the tip-grip check off)."""

RECEIVER = SimpleNamespace(n_iterations=70_000, k=6, max_tip_fingers=64)
"""Defaults of `handoff_core.params.ReceiverParams` (n_r, K_r, the tip-grip check off)."""

WEIGHTS = SimpleNamespace(k_d=100.0, k_a=1.0, k_c=15.0, k_o=1.0)
"""Defaults of `handoff_core.heuristics.HeuristicWeights`, the eq 3.1 weights the CLI
sets ([1/m], [1/rad], [1/m], [1/rad])."""

SIM = SimpleNamespace(density=500.0, mu_table=0.5)
"""Defaults of `handoff_core.sim.world.SimParams` (object density [kg/m^3], table-object
friction [-])."""

TRIAL = SimpleNamespace(rank=1, seed=0, arm="hander")
"""Defaults of `handoff_core.sim.trial.TrialParams`."""

EXECUTION = SimpleNamespace(
    seed=0,
    n_hander=HANDER.n_iterations,
    k_hander=HANDER.k,
    n_receiver=RECEIVER.n_iterations,
    k_receiver=RECEIVER.k,
    workers=2,
    rank=1,
    placement="fixed",
    scene=DEFAULT_SCENE,
)
"""Defaults of `handoff_core.execution.params.ExecutionParams` (the evaluation's baseline:
a cold re-plan of the receivers at the scene's fixed handoff pose)."""

REPLAN_MODES = ("on", "cold", "off")
"""How the receivers are found for the grasp as held (`handoff execute --replan`,
`execution.params.replan_fields`)."""

EXECUTE = SimpleNamespace(replan="on", placement="optimize")
"""The defaults of `handoff execute` that differ from `EXECUTION`: those of the
handoff_executive node (config/handoff_executive.yaml: `replan_warm`, `replan_ik`,
`placement`), so the command and the graph execute a handoff the same way: the receivers
re-planned warm on the held object with their IK in the search, and the handoff pose
chosen (thesis §6.3). `--replan cold --placement fixed` gives the baseline."""

PLANNING_FIGURES = SimpleNamespace(
    DEFAULT_TRACE_ITERATIONS=140_000,
    TRACE_STEP=500,
    DEFAULT_N_GRID=(10_000, 20_000, 30_000, 40_000, 50_000, 60_000, 70_000),
    DEFAULT_K_FIXED=3,
    DEFAULT_N_FIXED=20_000,
)
"""Constants of `handoff_core.evaluation.planning_figures` (thesis Figs 5.1-5.3), by name."""
