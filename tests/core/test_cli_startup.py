"""`handoff` start-up (issue 14): building the parsers imports no heavy module, `--help`
prints no PyBullet banner, and the light option defaults equal those of their sources.

The imports are checked in a new interpreter (`python -c`), as a user's `handoff ...
--help` starts one: what this test process has imported already says nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import handoff_core
from handoff_core import cli_defaults

HEAVY = (
    "numpy",
    "scipy",
    "trimesh",
    "pinocchio",
    "coal",
    "numba",
    "pybullet",
    "pybullet_utils",
    "ompl",
    "matplotlib",
    "toppra",
    "tqdm",
    "yaml",
)
"""Top-level packages a parser must not import: each is for the command functions."""

BANNERS = ("pybullet build time", "argv[0]=")
"""What PyBullet's C library prints on import and on connecting."""

PARSE_EVERY_HELP = """
import contextlib, io, json, sys
from handoff_core import cli

helps = {}
for argv in (["--help"], *([c, "--help"] for c in ["plan", "demo", *cli.SUBCOMMANDS])):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            cli.build_parser(argv).parse_args(argv)
            status = None
        except SystemExit as exc:
            status = exc.code
    helps[" ".join(argv)] = [status, out.getvalue()]
cli.build_parser(())  # plan's and demo's options together
print(json.dumps({"helps": helps, "modules": sorted(sys.modules)}))
"""


def _python(*argv: str) -> subprocess.CompletedProcess:
    """A new interpreter that imports the handoff_core this test imported."""
    path = [str(Path(handoff_core.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in path if p)}
    return subprocess.run(
        [sys.executable, *argv], capture_output=True, text=True, env=env, timeout=60
    )


def test_building_and_asking_every_parser_for_help_imports_no_heavy_module():
    proc = _python("-c", PARSE_EVERY_HELP)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    commands = {"plan", "demo", "trial", "execute", "evaluate", "evaluate-planning"}
    assert {f"{c} --help" for c in commands} <= set(doc["helps"])
    for argv, (status, text) in doc["helps"].items():
        assert status == 0, (argv, text)
        assert text.startswith(f"usage: handoff {argv.removesuffix('--help')}".rstrip()), text
        assert not any(b in text for b in BANNERS), argv
    heavy = [m for m in doc["modules"] if m.split(".")[0] in HEAVY]
    assert heavy == []
    assert "handoff_core.execution.executive" not in doc["modules"]


def test_plan_help_prints_no_pybullet_banner():
    proc = _python("-m", "handoff_core.cli", "plan", "--help")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: handoff plan") and "--n-hander" in proc.stdout
    assert "pybullet" not in (proc.stdout + proc.stderr).lower()


def _sources() -> list[tuple[str, object, object]]:
    from handoff_core.evaluation import planning_figures
    from handoff_core.execution.params import ExecutionParams
    from handoff_core.heuristics import HeuristicWeights
    from handoff_core.params import HanderParams, ReceiverParams
    from handoff_core.sim.trial import TrialParams
    from handoff_core.sim.world import SimParams

    return [
        ("HANDER", cli_defaults.HANDER, HanderParams()),
        ("RECEIVER", cli_defaults.RECEIVER, ReceiverParams()),
        ("WEIGHTS", cli_defaults.WEIGHTS, HeuristicWeights()),
        ("SIM", cli_defaults.SIM, SimParams()),
        ("TRIAL", cli_defaults.TRIAL, TrialParams()),
        ("EXECUTION", cli_defaults.EXECUTION, ExecutionParams()),
        ("PLANNING_FIGURES", cli_defaults.PLANNING_FIGURES, planning_figures),
    ]


def test_light_defaults_equal_those_of_their_sources():
    from handoff_core.evaluation.methods import METHODS
    from handoff_core.objects import KNOWN_OBJECT_IDS
    from handoff_core.scene import DEFAULT_SCENE

    assert DEFAULT_SCENE == cli_defaults.DEFAULT_SCENE
    assert KNOWN_OBJECT_IDS == cli_defaults.KNOWN_OBJECT_IDS
    assert tuple(METHODS) == cli_defaults.METHOD_NAMES
    for name, light, source in _sources():
        for field, value in vars(light).items():
            assert getattr(source, field) == value, f"cli_defaults.{name}.{field}"


def test_parsed_defaults_build_the_default_parameters():
    """What a command builds from its parsed defaults is what its dataclass defaults to
    (for `execute`: with the handoff_executive node's re-plan and placement, and
    `--replan cold --placement fixed` is `ExecutionParams()`, the evaluation's baseline)."""
    from dataclasses import replace

    from handoff_core import cli
    from handoff_core.execution.cli import execution_params
    from handoff_core.execution.params import ExecutionParams
    from handoff_core.params import HanderParams
    from handoff_core.sim.trial import TrialParams
    from handoff_core.trial_cli import trial_params

    def parsed(*argv: str):
        return cli.build_parser(argv).parse_args(argv)

    assert cli.hander_params(parsed("plan")) == HanderParams()
    assert trial_params(parsed("trial", "--object", "cube")) == TrialParams()
    executive = replace(ExecutionParams(), replan_warm=True, replan_ik=True, placement="optimize")
    assert execution_params(parsed("execute", "--object", "cube")) == executive
    baseline = parsed("execute", "--object", "cube", "--replan", "cold", "--placement", "fixed")
    assert execution_params(baseline) == ExecutionParams()
    off = execution_params(parsed("execute", "--object", "cube", "--plan-receivers"))
    assert (off.replan_receivers, off.replan_warm, off.placement) == (False, False, "optimize")


def test_execute_defaults_are_the_executive_nodes():
    """`handoff execute` re-plans and places as config/handoff_executive.yaml does."""
    import yaml

    from handoff_core import cli
    from handoff_core.execution.params import REPLAN_MODES
    from handoff_core.paths import config_path

    for mode in REPLAN_MODES:  # the light parser offers the modes the executive knows
        args = cli.build_parser(["execute"]).parse_args(
            ["execute", "--object", "cube", "--replan", mode]
        )
        assert args.replan == mode
    doc = yaml.safe_load(config_path("handoff_executive.yaml").read_text())
    node = doc["/**"]["ros__parameters"]
    replan = "on" if node["replan_warm"] and node["replan_ik"] else "cold"
    assert (cli_defaults.EXECUTE.replan, cli_defaults.EXECUTE.placement) == (
        replan,
        node["placement"],
    )
