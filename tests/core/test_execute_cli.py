"""`handoff execute --mesh-scale`: a mesh file in other units than the metre, executed.

The scaled run is cut short on purpose (fingers too weak to lift, a small n): what is
tested is that the mesh arrives in metres, not the handoff.
"""

from __future__ import annotations

import argparse
import json

import pytest
import trimesh

from handoff_core.execution.cli import register
from handoff_core.sim.bodies import DEFAULT_DENSITY


def _execute(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="handoff")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["execute", *argv])
    return args.func(args)


@pytest.fixture(scope="module")
def box_in_mm(tmp_path_factory):
    """A 60 x 50 x 70 mm box written in millimetres."""
    path = tmp_path_factory.mktemp("mesh") / "box_mm.stl"
    trimesh.creation.box(extents=[60.0, 50.0, 70.0]).export(path)
    return str(path)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--mesh-scale", "-1"], ["--mesh-scale", "positive"]),
        (["--mesh-scale", "nan"], ["--mesh-scale", "positive"]),
        (["--mesh-scale", "0.001"], ["known object", "scale must be 1"]),  # the cube's id
    ],
)
def test_a_bad_mesh_scale_exits_2_with_a_message(capfd, argv, words):
    assert _execute(["--object", "cube", *argv, "--json"]) == 2
    out, err = capfd.readouterr()
    assert out == ""
    assert all(w in err for w in words), err


def test_a_mesh_in_millimetres_unscaled_is_refused_naming_the_scale(capfd, box_in_mm):
    assert _execute(["--object", box_in_mm, "--json"]) == 2
    out, err = capfd.readouterr()
    assert out == "" and "cannot be grasped" in err and "--mesh-scale" in err


def test_a_mesh_in_millimetres_scaled_runs_in_metres(capfd, box_in_mm):
    small = ["--n-hander", "1000", "--n-receiver", "1000", "--k-hander", "1", "--workers", "1"]
    argv = ["--object", box_in_mm, "--mesh-scale", "0.001", *small, "--finger-force", "0.2"]
    status = _execute([*argv, "--json"])
    out, err = capfd.readouterr()
    doc = json.loads(out)  # exactly one JSON object
    assert status == 1 and doc["failure"] != "NONE"  # 0.2 N fingers lift nothing
    assert doc["object_mesh"] == {"repair": None, "warnings": []}  # metres now: no warning
    # the simulated body is the 60 x 50 x 70 mm box: 210 cm^3 of 500 kg/m^3 (not 210 m^3)
    assert doc["object_mass"] == pytest.approx(0.060 * 0.050 * 0.070 * DEFAULT_DENSITY)
    # it rests on the table (top at 0.70 m): its frame 35 mm above the top
    assert doc["final_pose"]["position"][2] == pytest.approx(0.70 + 0.035, abs=0.01)
    assert "[hander_grasp] started" in err
