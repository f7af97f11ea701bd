"""Mesh paths a node opens for a requester (handoff_core.mesh_policy): only under its roots."""

from __future__ import annotations

import os

import pytest
import trimesh

from handoff_core.errors import ObjectError
from handoff_core.mesh_policy import MeshPolicy, default_roots
from handoff_core.objects import load_object


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "root"
    (root / "parts").mkdir(parents=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    box.export(root / "parts" / "box.stl")
    box.export(outside / "secret.stl")
    os.symlink(outside / "secret.stl", root / "parts" / "link.stl")
    os.symlink(outside, root / "escape")
    return root, outside


def test_files_under_the_roots_are_read_absolute_or_relative(tree):
    root, _ = tree
    policy = MeshPolicy.of([str(root)])
    assert policy.resolve(str(root / "parts" / "box.stl")) == (root / "parts" / "box.stl")
    path = policy.resolve("parts/box.stl")
    assert load_object(path).mesh.is_watertight


@pytest.mark.parametrize(
    "path, why",
    [
        ("../outside/secret.stl", "through '..'"),
        ("parts/../../outside/secret.stl", "through '..'"),
        ("parts/link.stl", "through a symlink"),
        ("escape/secret.stl", "through a symlink"),
        ("/etc/passwd", "outside the node's mesh_roots"),
    ],
)
def test_escapes_are_refused_with_the_reason(tree, path, why):
    root, _ = tree
    with pytest.raises(ObjectError, match="outside the node's mesh_roots") as info:
        MeshPolicy.of([str(root)]).resolve(path)
    assert why in str(info.value)


def test_missing_non_regular_and_too_large_files(tree):
    root, _ = tree
    policy = MeshPolicy.of([str(root)], max_file_bytes=100)
    with pytest.raises(ObjectError, match="not found"):
        policy.resolve("parts/none.stl")
    with pytest.raises(ObjectError, match="not a regular file"):
        policy.resolve("parts")
    with pytest.raises(ObjectError, match="max_mesh_file_bytes = 100"):
        policy.resolve("parts/box.stl")
    with pytest.raises(ObjectError, match="empty"):
        policy.resolve("")


def test_inline_limits_and_default_roots():
    policy = MeshPolicy.of([], max_faces=10, max_vertices=8)
    policy.check_inline(8, 10)
    with pytest.raises(ObjectError, match="max_mesh_faces = 10"):
        policy.check_inline(8, 11)
    with pytest.raises(ObjectError, match="max_mesh_vertices = 8"):
        policy.check_inline(9, 10)
    roots = default_roots()
    assert policy.roots == tuple(roots) and roots[-1].endswith("handoff")


def test_bringup_discovery_defaults_to_localhost():
    from handoff_bringup.bringup import discovery_scope

    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert "was SUBNET" in discovery_scope(False, env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert (
        "SUBNET" in discovery_scope(True, env) and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    )
    env = {}
    discovery_scope(False, env)
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
