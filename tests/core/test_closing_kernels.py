"""The closing's compiled contact test (handoff_core.closing_kernels) against numpy.

`FingerCloser._blocked_at` answers in one compiled call for an object (primitive or
mesh) and for an object with a hander gripper of primitives; its verdicts are those of
the numpy path (`_blocked_at_reference`, the body's `closest_points_near`), and whole
closings through it end where the numpy path's do.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from handoff_core.closing import FingerCloser, _blocking_args
from handoff_core.gripper import load_gripper
from handoff_core.objects import load_object, object_from_mesh
from handoff_core.obstacles import HanderObstacle, ObjectWithObstacle, ReceiverCloser
from handoff_core.paths import config_path
from handoff_core.transforms import make_pose


@pytest.fixture(scope="module")
def gripper():
    return load_gripper(config_path("grippers/kg3.yaml"))


def _object(name):
    if name != "ellipsoid":
        return load_object(name)
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.vertices *= [1.0, 0.8, 0.6]
    return object_from_mesh(mesh.vertices, mesh.faces, "ellipsoid")


def _hander_over(gripper, obj):
    """The hander's open hand 6 cm above the object's top, palm down."""
    top = float(obj.half_extents[2]) + 0.06
    return HanderObstacle(
        gripper, make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, top])), gripper.q_open
    )


class _NumpyOnly:
    """A body answering as `body` does, but not a type the compiled test covers."""

    def __init__(self, body):
        self.body = body

    def closest_points_near(self, p, within):
        return self.body.closest_points_near(p, within)

    def __getattr__(self, name):
        return getattr(self.body, name)


def _random_grasp(rng, gripper):
    """A palm pose 2-12 cm from O's origin in a random direction and orientation."""
    d = rng.normal(size=3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R[:, 0] *= np.sign(np.linalg.det(R))
    return make_pose(R, d / np.linalg.norm(d) * rng.uniform(0.02, 0.12))


@pytest.mark.parametrize("name", ["cube", "large_cylinder", "sphere", "ellipsoid"])
def test_compiled_blocking_test_is_the_numpy_one(gripper, name):
    """Random palm poses, finger postures and links, with and without a table plane
    cutting the object, for the hander's closer on the object and the receiver's on the
    object with the hander's hand over it: the same verdicts, both often."""
    obj = _object(name)
    rng = np.random.default_rng(8)
    bodies = [
        (FingerCloser(gripper), obj),
        (ReceiverCloser(gripper), ObjectWithObstacle(obj, _hander_over(gripper, obj))),
    ]
    for closer, body in bodies:
        assert _blocking_args(body) is not None
        verdicts = []
        for trial in range(60):
            X_OG = _random_grasp(rng, gripper)
            span = rng.uniform(-1.0, 1.0, (3, len(gripper.q_open)))
            postures = list(
                np.clip(gripper.q_open + span, gripper.joint_lower, gripper.joint_upper)
            )
            links = list(rng.choice(len(gripper.link_names), 3, replace=False))
            top = float(obj.half_extents[2])
            table = (np.array([0.0, 0.0, 1.0]), rng.uniform(-top, 0.0)) if trial % 2 else None
            got = closer._blocked_at(body, X_OG, postures, links, table)
            ref = closer._blocked_at_reference(body, X_OG, postures, links, table)
            np.testing.assert_array_equal(got, ref)
            verdicts.append(ref.ravel())
        assert 0.1 < np.concatenate(verdicts).mean() < 0.9


def test_closings_through_the_compiled_test_are_the_numpy_ones(gripper):
    """The receiver's closings on the cube with the hander's hand over it, from random
    pre-grasps around the object: the same closed postures, contacts and penetrations
    as through a body only the numpy path answers."""
    obj = load_object("cube")
    body = ObjectWithObstacle(obj, _hander_over(gripper, obj))
    numpy_only = _NumpyOnly(body)
    assert _blocking_args(numpy_only) is None
    rng = np.random.default_rng(1)
    closer = ReceiverCloser(gripper)
    every_link = list(range(len(gripper.link_names)))
    X_OG = []
    while len(X_OG) < 25:  # palms facing the cube from 7-10 cm, the open hand clear of both
        z = -rng.normal(size=3)
        z /= np.linalg.norm(z)
        x = np.cross(z, rng.normal(size=3))
        x /= np.linalg.norm(x)
        X = make_pose(np.c_[x, np.cross(z, x), z], -z * rng.uniform(0.07, 0.10))
        if not closer._blocked_at(body, X, [gripper.q_open], every_link, None).any():
            X_OG.append(X)
    q0 = np.tile(gripper.q_open, (len(X_OG), 1))
    fast, ref = closer.close(body, np.array(X_OG), q0), closer.close(numpy_only, np.array(X_OG), q0)
    np.testing.assert_array_equal(fast.q, ref.q)
    np.testing.assert_array_equal(fast.penetration, ref.penetration)
    assert sum(len(c) for c in ref.contacts) >= 10
    for c_fast, c_ref in zip(fast.contacts, ref.contacts, strict=True):
        assert [c.link for c in c_fast] == [c.link for c in c_ref]


@pytest.mark.parametrize("name", ["cube", "sphere", "ellipsoid"])
def test_compiled_retreat_test_is_the_numpy_one(gripper, name):
    """Palm poses pushed into the object along their approach axis, fingers open or
    half closed: deeper than the tolerance exactly where `_penetrations` says so, and
    the retreats end at the same millimetre."""
    obj = _object(name)
    closer = FingerCloser(gripper)
    rng = np.random.default_rng(6)
    deep, retreats = [], 0
    for _ in range(40):
        z = -rng.normal(size=3)
        z /= np.linalg.norm(z)
        x = np.cross(z, rng.normal(size=3))
        x /= np.linalg.norm(x)
        reach = float(np.linalg.norm(obj.half_extents)) + 0.04
        poses = [
            make_pose(np.c_[x, np.cross(z, x), z], -z * (reach - d))
            for d in np.linspace(0.0, 0.025, 9)
        ]
        q = gripper.q_open + rng.uniform(0.0, 0.6) * (gripper.joint_upper - gripper.q_open)
        got = closer._deeper_than_tolerance(obj, poses, q)
        ref = closer._penetrations(obj, poses, q) > closer.params.tolerance
        np.testing.assert_array_equal(got, ref)
        deep.append(ref)
        _, moved = closer.retreat(obj, poses[4], q)
        ref_clear = np.flatnonzero(closer._penetrations(obj, [
            poses[4] @ make_pose(np.eye(3), [0.0, 0.0, -0.001 * i]) for i in range(21)
        ], q) <= closer.params.tolerance)  # fmt: skip
        assert moved == (0.001 * ref_clear[0] if ref_clear.size else np.inf)
        retreats += bool(ref_clear.size and ref_clear[0] > 0)
    assert 0.1 < np.concatenate(deep).mean() < 0.9
    assert retreats >= 3
