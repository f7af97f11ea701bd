"""The compiled IK descent (handoff_core.ik_kernel) against Pinocchio, piece by piece and
whole solves against the Pinocchio reference (arm.ArmModel, backend "pinocchio"), and
bit-identical solves in fresh processes with other BLAS thread counts."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handoff_core import ik_kernel
from handoff_core.arm import ArmModel, load_arm
from handoff_core.errors import RobotError
from handoff_core.gripper import load_gripper
from handoff_core.scene import load_scene


def scene_arm(scene: str, role: str, backend: str = "numba") -> ArmModel:
    placement = load_scene(scene).arm(role)
    return load_arm(placement.urdf, load_gripper(placement.gripper).palm_link, backend)


ANGLES = (0.0, 1e-7, 1e-5, 2e-4, 1e-3, 0.05, np.pi - 1e-2, np.pi - 1e-4, np.pi - 1e-6, np.pi)
"""Rotation angles [rad] near the log's special cases (0 and pi) and between."""


def poses(rng: np.random.Generator) -> list[pin.SE3]:
    """Random poses, then one per angle of ANGLES about a random axis."""
    out = [pin.SE3.Random() for _ in range(40)]
    for angle in ANGLES:
        axis = rng.normal(size=3)
        out.append(pin.SE3(pin.exp3(angle * axis / np.linalg.norm(axis)), rng.normal(size=3)))
    return out


def test_log6_inverts_the_exponential_and_equals_pinocchios():
    for M in poses(np.random.default_rng(0)):
        twist = ik_kernel.log6(M.homogeneous)
        assert np.allclose(pin.exp6(pin.Motion(twist)).homogeneous, M.homogeneous, atol=1e-12)
        assert np.allclose(twist, pin.log6(M).vector, atol=1e-10)


def test_jlog6_is_the_derivative_of_log6():
    """Against central differences of log6(X exp(d)), and against Pinocchio's Jlog6 away
    from small angles (where Pinocchio's closed form loses digits: 1.5e-5 at 2e-4 rad)."""
    h = 1e-6
    for M in poses(np.random.default_rng(1)):
        X = M.homogeneous
        J = ik_kernel.jlog6(X)
        numeric = np.zeros((6, 6))
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            plus = ik_kernel.log6((M * pin.exp6(pin.Motion(d))).homogeneous)
            minus = ik_kernel.log6((M * pin.exp6(pin.Motion(-d))).homogeneous)
            numeric[:, k] = (plus - minus) / (2 * h)
        theta = np.linalg.norm(pin.log3(M.rotation))
        if theta < np.pi - 1e-3:  # (the log is not smooth at pi: no difference quotient)
            assert np.allclose(J, numeric, atol=1e-6), theta
        if not 1e-5 < theta < 1e-1:
            assert np.allclose(J, pin.Jlog6(M), atol=1e-9), theta


@pytest.mark.parametrize(
    ("scene", "role"),
    [("scenes/handoff.yaml", "hander"), ("scenes/jaco_to_panda.yaml", "receiver")],
)
def test_forward_kinematics_and_frame_jacobian_equal_pinocchios(scene, role):
    arm = scene_arm(scene, role)
    assert arm.chain is not None and arm.backend == "numba"
    c, model, data = arm.chain, arm.model, arm.data
    rng = np.random.default_rng(1)
    for _ in range(30):
        q = arm.random_configuration(rng)
        p, w, X = ik_kernel.chain_fk(c.X_PJ, c.axes, c.X_JT, q)
        assert np.allclose(X, arm.fk(q), atol=1e-12)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, arm.tip_id)
        J = pin.getFrameJacobian(model, data, arm.tip_id, pin.LOCAL)
        assert np.allclose(ik_kernel.local_jacobian(p, w, X), J, atol=1e-12)


@pytest.mark.parametrize(
    ("scene", "role", "rest"),
    [
        ("scenes/handoff.yaml", "hander", False),  # the JACO: 6 joints
        ("scenes/jaco_to_panda.yaml", "receiver", True),  # the Panda: 7, toward a rest posture
    ],
)
def test_solves_take_the_reference_steps(scene, role, rest):
    """Same targets, same random starts: the same outcome, iterations and joints."""
    fast, reference = scene_arm(scene, role), scene_arm(scene, role, "pinocchio")
    rng = np.random.default_rng(2)
    q_rest = 0.5 * (fast.lower + fast.upper) if rest else None
    outcomes = []
    for i in range(24):
        X = fast.fk(fast.random_configuration(rng))
        if i % 3 == 1:  # moved off: often out of reach or of the wrist's range
            X[:3, 3] += rng.normal(0.0, 0.15, 3)
        rng_a, rng_b = np.random.default_rng(i), np.random.default_rng(i)
        a = fast.ik(X, restarts=3, rng=rng_a, rest=q_rest)
        b = reference.ik(X, restarts=3, rng=rng_b, rest=q_rest)
        assert (a.success, a.iterations, a.starts) == (b.success, b.iterations, b.starts), i
        assert rng_a.random() == rng_b.random(), i  # the same draws: the generators agree
        assert np.allclose(a.q, b.q, atol=1e-4), i
        if a.success:
            assert np.allclose(reference.fk(a.q)[:3, 3], X[:3, 3], atol=1e-3)
        outcomes.append(a.success)
    assert 0 < sum(outcomes) < len(outcomes)  # both kinds of target were tried


def solve_digest(arms: list[tuple[str, str]], targets: int = 50) -> str:
    """SHA-256 of the joints, residuals and iterations of `targets` solves per arm (URDF
    path, tip frame), a third of the targets moved off; a redundant arm solves toward a
    rest posture. Self-contained: a fresh process runs its source (below)."""
    import hashlib

    import numpy as np

    from handoff_core.arm import load_arm

    digest = hashlib.sha256()
    for urdf, tip in arms:
        arm = load_arm(urdf, tip, "numba")
        rng = np.random.default_rng(7)
        q_rest = 0.5 * (arm.lower + arm.upper) if arm.nq > 6 else None
        for i in range(targets):
            X = arm.fk(arm.random_configuration(rng))
            if i % 3 == 1:
                X[:3, 3] += rng.normal(0.0, 0.1, 3)
            r = arm.ik(X, restarts=3, rng=np.random.default_rng(i), rest=q_rest)
            digest.update(r.q.tobytes())
            digest.update(np.array([r.position_error, r.rotation_error, r.iterations]).tobytes())
    return digest.hexdigest()


def test_solves_are_bit_identical_in_other_processes_whatever_their_blas_threads():
    """What a node and its client need to plan the same motion: the same descent, bit for
    bit, in two fresh processes with 1 and 2 BLAS/OpenMP threads and in this one (the
    kernel calls no BLAS, `ik_kernel`'s docstring)."""
    arms = []
    for scene, role in (
        ("scenes/handoff.yaml", "hander"),
        ("scenes/jaco_to_panda.yaml", "receiver"),
    ):
        placement = load_scene(scene).arm(role)
        arms.append((str(placement.urdf), load_gripper(placement.gripper).palm_link))
    code = f"{inspect.getsource(solve_digest)}\nprint(solve_digest({arms!r}))"
    here = os.path.dirname(os.path.dirname(ik_kernel.__file__))  # where handoff_core is
    children = []
    for threads in ("1", "2"):
        env = dict(os.environ, OMP_NUM_THREADS=threads, OPENBLAS_NUM_THREADS=threads)
        env["MKL_NUM_THREADS"] = threads
        env["PYTHONPATH"] = os.pathsep.join([here, env.get("PYTHONPATH", "")])
        children.append(
            subprocess.Popen(
                [sys.executable, "-c", code],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    digests = []
    for child in children:
        out, err = child.communicate(timeout=300)
        assert child.returncode == 0, err[-2000:]
        digests.append(out.split()[-1])
    assert digests == [solve_digest(arms)] * 2


def test_a_chain_with_a_prismatic_joint_keeps_the_pinocchio_descent():
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "turn")
    j2 = model.addJoint(j1, pin.JointModelPX(), pin.SE3(np.eye(3), np.array([0, 0, 0.2])), "slide")
    model.addFrame(pin.Frame("tip", j2, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.lowerPositionLimit = np.array([-3.0, 0.0])
    model.upperPositionLimit = np.array([3.0, 0.5])
    arm = ArmModel(model, "tip", Path("inline"), backend="numba")
    assert arm.chain is None and arm.backend == "pinocchio"
    X = arm.fk(np.array([0.4, 0.3]))
    result = arm.ik(X, restarts=5, rng=np.random.default_rng(0), rotation_tolerance=np.inf)
    assert np.allclose(arm.fk(result.q)[:3, 3], X[:3, 3], atol=1e-3)


def test_an_unknown_backend_is_refused():
    placement = load_scene().arm("hander")
    with pytest.raises(RobotError, match="unknown IK backend"):
        load_arm(placement.urdf, load_gripper(placement.gripper).palm_link, "cuda")
