"""handoff_core.execution: the whole handoff executed in PyBullet, its failure codes and
monitors, planning with a held object, the final pose and the `handoff execute` CLI.

The physical tests share one plan (Algorithm 1 for the cube at a small n, made by the
full handoff of `cube_handoff` for the object as it settled; two use it made with the
hander's IK at the pick only, `pick_only_plan`) and run one handoff each.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from stopping_world import StopsAtPhase

from handoff_core.algorithm1 import plan_handoff
from handoff_core.errors import HandoffError, PlanningError
from handoff_core.execution import (
    PHASES,
    ExecutionParams,
    HandoffExecutive,
    HandoffFailure,
    Phase,
)
from handoff_core.execution.attached import HandModels, HandState
from handoff_core.execution.cli import register
from handoff_core.execution.executive import lift_heights
from handoff_core.execution.final_pose import (
    axis_rotations,
    equivalent_poses,
    final_pose_on_table,
    pose_error,
    symmetries,
)
from handoff_core.hander_planner import HanderPlanner
from handoff_core.motion import CheckMode, MotionPlanner
from handoff_core.motion.types import WorldState
from handoff_core.objects import load_object
from handoff_core.params import HanderParams, ReceiverParams
from handoff_core.paths import config_path
from handoff_core.receiver_planner import ReceiverPlanner
from handoff_core.results import ReceiverPair
from handoff_core.scene import load_scene
from handoff_core.sim.world import SimParams
from handoff_core.transforms import invert_pose, make_pose, rpy_to_matrix

N = 20_000  # n_h = n_r: small enough to plan in seconds; this seed then hands the cube over
SEED = 1
TOP = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0365 + 0.025])  # palm 25 mm above


def params(**overrides) -> ExecutionParams:
    return ExecutionParams(seed=SEED, n_hander=N, n_receiver=N, **overrides)


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def cube_handoff():
    """The full cube handoff of the default scene (plans Algorithm 1 itself), as the
    executive node and `make demo` run it: the receivers re-planned warm with their IK,
    the handoff pose chosen (thesis §6.3; with IK at the handoff pose in the plan, the
    fixed pose and a cold re-plan drop the cube at the hander's retreat)."""
    executive = HandoffExecutive(
        "cube", params(replan_warm=True, replan_ik=True, placement="optimize")
    )
    return executive, executive.run()


@pytest.fixture(scope="module")
def cube_plan(cube_handoff):
    return cube_handoff[0].plan


@pytest.fixture(scope="module")
def pick_only_plan(cube_handoff, scene):
    """`cube_plan` with the hander's IK checked at the pick only (issue 13's handoff IK
    off, the thesis' planner): the plan these tests were written for. Its first grasps
    reach the moved handoff pose below, and the receiver arm reaches their palm poses."""
    ex = cube_handoff[0]
    p = ex.params
    return plan_handoff(
        HanderPlanner.from_scene(scene, "hander"),
        ReceiverPlanner.from_scene(scene, "receiver"),
        ex.obj,
        invert_pose(scene.arm("hander").X_WB) @ ex.X_WO_rest,
        HanderParams(n_iterations=p.n_hander, k=p.k_hander, seed=p.seed, handoff_ik=False),
        ReceiverParams(
            n_iterations=p.n_receiver,
            k=p.k_receiver,
            seed=p.seed,
            target_angle=scene.target_angle(),
        ),
    )


def scene_with_handoff_at(tmp_path, position: list[float]) -> str:
    """A copy of the default scene whose handoff pose is at `position` [m]."""
    text = config_path("scenes/handoff.yaml").read_text()
    moved, n = re.subn(
        r"(handoff:\n(?:  #.*\n)*  X_WO: \{position: )\[[^\]]*\]", rf"\g<1>{position}", text
    )
    assert n == 1
    path = tmp_path / "scene.yaml"
    path.write_text(moved)
    return str(path)


# ---------------------------------------------------------------------- the whole handoff


def test_cube_handoff_ends_at_the_final_pose(cube_handoff, scene):
    _, r = cube_handoff
    assert r.success, r.message
    assert r.failure is HandoffFailure.NONE and r.failed_phase is None
    assert [rec.phase for rec in r.phases] == list(PHASES)
    assert all(rec.success for rec in r.phases)
    # where the object physically ended: on the table at the scene's final pose
    cube = load_object("cube")
    target = final_pose_on_table(scene, scene.X_WO_final, cube.vertices)
    assert np.linalg.norm(r.X_WO_final[:2, 3] - scene.X_WO_final[:2, 3]) < 0.02
    assert abs(r.X_WO_final[2, 3] - target[2, 3]) < 0.003  # resting, not held above
    assert pose_error(r.X_WO_final, target, symmetries(cube))[1] < math.radians(15)
    # the robots never touched, the object never touched the table or the floor in the air
    assert sum(rec.robot_contact_steps for rec in r.phases) == 0
    assert sum(rec.support_contact_steps for rec in r.phases) == 0
    assert all(rec.min_robot_distance > 0 for rec in r.phases)
    assert r.phase(Phase.RECEIVER_GRASP).min_robot_distance < 0.1  # two hands on one cube
    # the hander held it up at the handoff pose; the receiver's hand was empty at the end
    carry = r.phase(Phase.CARRY)
    assert carry.numbers["handoff_position_error"] < 0.01
    assert carry.hand_contacts["hander"] and not carry.hand_contacts["receiver"]
    assert not r.phase(Phase.PLACE).hand_contacts["receiver"]
    assert r.hander_rank >= 1 and r.receiver_index >= 0
    assert all(rec.wall_time > 0 and rec.sim_time > 0 for rec in r.phases)
    doc = json.loads(json.dumps(r.to_dict()))
    assert doc["success"] and doc["failure"] == "NONE" and len(doc["phases"]) == 5


def test_fingers_too_weak_fail_the_hander_grasp(cube_plan):
    """0.2 N per finger cannot hold a 0.19 kg cube by friction (mu 0.5): it stays down."""
    ex = HandoffExecutive("cube", params(sim=SimParams(finger_force=0.2)))
    r = ex.run(cube_plan)
    assert r.failure is HandoffFailure.HANDER_GRASP_FAILED
    assert r.failed_phase is Phase.HANDER_GRASP
    assert [rec.phase for rec in r.phases] == [Phase.HANDER_GRASP]
    assert r.phases[0].numbers["lift"] < 0.05
    assert r.X_WO_final[2, 3] - ex.X_WO_rest[2, 3] < 0.05
    assert not r.success and r.message


class LiftCeiling:
    """The executive's motion port, refusing the hander every palm target between
    `ceiling` [m] and `lift_height` above where it first asked to lift from, as an arm
    whose reach (or a wrist singularity) ends just below the full lift would."""

    def __init__(self, inner, lift_height: float, ceiling: float) -> None:
        self.inner, self.lift_height, self.ceiling = inner, lift_height, ceiling
        self.start_z: float | None = None
        self.refused: list[float] = []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def plan(self, request):
        from handoff_core.motion.types import MotionResult
        from handoff_core.results import RejectionCode

        if request.segment == "lift" and self.start_z is None:
            self.start_z = float(request.target[2, 3]) - self.lift_height
        if request.arm == "hander" and request.goal != "joints" and self.start_z is not None:
            rise = float(request.target[2, 3]) - self.start_z
            if self.ceiling < rise < self.lift_height + 1e-6:
                self.refused.append(round(rise, 3))
                return MotionResult(False, RejectionCode.NO_IK, "out of reach (test)")
        return self.inner.plan(request)


def test_lift_heights_step_down_to_just_above_the_lifted_check():
    assert lift_heights(0.10, 0.5) == [0.10, 0.09, 0.08, 0.07, 0.06]
    assert lift_heights(0.10, 0.95) == [0.10]  # nothing lower could pass the check
    assert lift_heights(0.02, 0.5, step=0.005) == [0.02, 0.015]


def test_a_lift_out_of_reach_lifts_as_high_as_the_arm_reaches(cube_plan):
    """The full 10 cm lift (and 9, 8 cm) has no motion: the hander lifts the cube 7 cm
    instead, and the cube is up, off the table, in its hand."""
    from handoff_core.execution.ports import SimWorldPort

    ex = HandoffExecutive("cube", params())
    ex.planner = ceiling = LiftCeiling(ex.planner, ex.params.lift_height, 0.075)
    world = SimWorldPort(ex.scene, ("hander", "receiver"), ex.params.sim, ex.obj)
    try:
        with pytest.raises(HandoffError, match="stopped at the carry"):
            ex.run(cube_plan, StopsAtPhase(world, "carry", "stopped at the carry (test)"))
        risen = float(world.object_pose()[2, 3] - ex.X_WO_rest[2, 3])
        on_table = world.object_on_table()
    finally:
        world.close()
    assert ceiling.refused == [0.10, 0.09, 0.08]
    grasp = ex.result.phases[0]
    assert grasp.phase is Phase.HANDER_GRASP and grasp.success, grasp.message
    assert grasp.numbers["lift_height"] == pytest.approx(0.07)
    assert 0.06 < risen < 0.075 and not on_table


def test_handoff_pose_out_of_the_receivers_reach(pick_only_plan, tmp_path):
    """The hander presents the cube 0.95 m from the receiver's shoulder (reach 0.86 m)."""
    scene_file = scene_with_handoff_at(tmp_path, [0.2, 0.3, 0.95])
    ex = HandoffExecutive("cube", params(scene=scene_file))
    r = ex.run(pick_only_plan)
    assert r.failure is HandoffFailure.NO_RECEIVER_MOTION, r.message
    assert r.failed_phase is Phase.RECEIVER_GRASP
    assert [rec.success for rec in r.phases] == [True, True, False]
    # nothing moved the receiver: the hander still holds the cube at the handoff pose
    assert np.linalg.norm(r.X_WO_final[:3, 3] - ex.scene.X_WO_handoff[:3, 3]) < 0.02
    assert r.phases[-1].hand_contacts["hander"]


@pytest.mark.parametrize("avoids", [False, True], ids=["blind", "planned"])
def test_receiver_forced_through_the_hander_fingers(pick_only_plan, avoids):
    """The receiver is given the hander's own grasp. Planned blind, its approach runs into
    the hander's hand (PyBullet contact); planned with the hander as an obstacle, it is
    refused before moving. Either way: RECEIVER_APPROACH_COLLISION."""
    forced = copy.deepcopy(pick_only_plan)
    for g in forced.grasps:
        g.receivers = [ReceiverPair(copy.deepcopy(g.hander), True, 0.0, -1.0)]
    p = params(replan_receivers=False, lookahead=False, receiver_avoids_hander=avoids)
    r = HandoffExecutive("cube", p).run(forced)
    assert r.failure is HandoffFailure.RECEIVER_APPROACH_COLLISION, r.message
    assert r.failed_phase is Phase.RECEIVER_GRASP
    record = r.phase(Phase.RECEIVER_GRASP)
    if avoids:
        assert record.robot_contact_steps == 0 and record.sim_time == 0.0
    else:
        assert record.robot_contact_steps > 0 and record.min_robot_distance <= 0.0
        assert any("hander/" in c and "receiver/" in c for c in record.robot_contacts)
    assert sum(rec.robot_contact_steps for rec in r.phases[:2]) == 0


# ---------------------------------------------------------------------- the CLI


def _execute(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="handoff")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["execute", *argv])
    return args.func(args)


def test_cli_json_is_the_only_thing_on_stdout(capfd):
    argv = ["--object", "cube", "--n-hander", "2000", "--n-receiver", "2000", "--k-hander", "2"]
    status = _execute([*argv, "--finger-force", "0.2", "--json"])
    out, err = capfd.readouterr()
    doc = json.loads(out)  # exactly one JSON object: nothing PyBullet printed is on fd 1
    assert status == 1  # a failed handoff (fingers too weak, or no motion at this small n)
    assert doc["success"] is False and doc["failure"] != "NONE"
    assert doc["failure_code"] == HandoffFailure[doc["failure"]].value
    assert doc["phases"][0]["phase"] == "hander_grasp" and doc["message"]
    assert "[hander_grasp] started" in err  # progress goes to stderr


def test_cli_bad_input_exits_2(capfd):
    assert _execute(["--object", "no_such_object", "--json"]) == 2
    out, err = capfd.readouterr()
    assert out == "" and "no_such_object" in err


# ---------------------------------------------------------------------- units


def test_failure_codes_are_the_issue_s_nine():
    names = [c.name for c in HandoffFailure]
    assert names == [
        "NONE",
        "HANDER_GRASP_FAILED",
        "RECEIVER_GRASP_FAILED",
        "RECEIVER_APPROACH_COLLISION",
        "HANDER_RETREAT_COLLISION",
        "NO_HANDER_MOTION",
        "NO_RECEIVER_MOTION",
        "OBJECT_DROPPED",
        "PLACE_FAILED",
    ]
    assert [int(c) for c in HandoffFailure] == list(range(9))
    assert [p.value for p in PHASES] == [
        "hander_grasp",
        "carry",
        "receiver_grasp",
        "release_retreat",
        "place",
    ]


def test_failure_message_constants_are_the_enum_one_to_one():
    text = (Path(__file__).resolve().parents[2] / "handoff_msgs/msg/HandoffFailure.msg").read_text()
    pattern = re.compile(r"^uint8\s+([A-Z_][A-Z0-9_]*)\s*=\s*(\d+)", re.MULTILINE)
    constants = {name: int(value) for name, value in pattern.findall(text)}
    assert constants == {code.name: int(code) for code in HandoffFailure}
    msg = pytest.importorskip("handoff_msgs.msg")
    for code in HandoffFailure:
        assert getattr(msg.HandoffFailure, code.name) == int(code)


def test_params_out_of_range_are_refused():
    for bad in (
        {"lift_height": 0.0},
        {"rank": 0},
        {"carry_velocity_scale": 1.5},
        {"max_release_height": 0.001},
    ):
        with pytest.raises(PlanningError):
            ExecutionParams(**bad).validate()
    ExecutionParams().validate()


def test_held_object_moves_with_the_hand(scene):
    """A cube attached to the closed hand collides with the table when the hand lowers it
    into the table, not when it is held above; the bare hand collides with neither."""
    planner = MotionPlanner.from_scene(scene)
    hands = HandModels(planner)
    cube = load_object("cube")
    X_WO = scene.object_pose_on_table(cube.vertices)
    X_WB = scene.arm("hander").X_WB
    kin = planner.arm("hander").kinematics
    ik = kin.ik(invert_pose(X_WB) @ X_WO @ TOP, restarts=20, rng=np.random.default_rng(0))
    assert ik.success
    q_open = hands.grippers["hander"].q_open
    world = planner.home_world()
    world.arm_positions["hander"] = ik.q
    X_WG = X_WO @ TOP
    for dz, valid in ((-0.01, False), (0.01, True)):
        X_WO_held = X_WO.copy()
        X_WO_held[2, 3] += dz  # the cube 1 cm into the table, or 1 cm above it
        X_GO = invert_pose(X_WG) @ X_WO_held
        held = hands.with_hands({"hander": HandState(q_open, cube.mesh, X_GO, "cube")})
        checker = held.checker("hander", world)
        assert checker.is_valid(ik.q, CheckMode.EXACT) is valid
        if not valid:
            assert ("cube", "table") in checker.collisions(ik.q)
    bare = hands.with_hands({"hander": HandState(q_open)}).checker("hander", world)
    assert bare.is_valid(ik.q, CheckMode.EXACT)
    # seen from the receiver, the held cube is an obstacle of the hander arm
    held = hands.with_hands({"hander": HandState(q_open, cube.mesh, invert_pose(TOP), "cube")})
    names = [ob.name for ob in held.obstacles("receiver", WorldState(world.arm_positions))]
    assert "hander/cube" in names


def test_symmetries_of_the_table_5_1_objects():
    counts = {o: len(symmetries(load_object(o))) for o in ("cube", "small_box", "large_box")}
    assert counts == {"cube": 24, "small_box": 4, "large_box": 4}
    assert len(axis_rotations()) == 24 and np.allclose(axis_rotations()[0], np.eye(3))


def test_pose_error_is_taken_modulo_the_symmetries(scene):
    cube = load_object("cube")
    X = final_pose_on_table(scene, scene.X_WO_final, cube.vertices)
    turned = X.copy()
    turned[:3, :3] = X[:3, :3] @ rpy_to_matrix([math.pi / 2, 0.0, 0.1])
    assert pose_error(turned, X)[1] > 1.5
    assert pose_error(turned, X, symmetries(cube))[1] == pytest.approx(0.1, abs=1e-9)
    assert len(equivalent_poses(X, symmetries(cube))) == 24
    # the final pose rests the object on the table whatever it is
    box = load_object("large_box")
    X_box = final_pose_on_table(scene, scene.X_WO_final, box.vertices)
    assert X_box[2, 3] - scene.table.top_height == pytest.approx(box.half_extents[2])
    assert np.allclose(X_box[:2, 3], scene.X_WO_final[:2, 3])
