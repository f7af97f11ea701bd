"""The frame-id convention of every pose the graph receives, and where config/ is found."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handoff_core.errors import SceneError
from handoff_core.scene import WORLD_FRAME, canonical_frame, load_scene
from handoff_core.transforms import invert_pose, make_pose, rpy_to_matrix

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def scene():
    return load_scene()


def pose(rpy, p) -> np.ndarray:
    return make_pose(rpy_to_matrix(rpy), p)


X_FA = pose([0.3, -0.2, 1.1], [0.1, -0.4, 0.25])


def test_canonical_frame_spelling():
    assert canonical_frame("", "hander_base") == "hander_base"
    assert canonical_frame("", WORLD_FRAME) == "world"
    assert canonical_frame("receiver", "hander_base") == "receiver_base"
    assert canonical_frame("receiver_base", "hander_base") == "receiver_base"
    assert canonical_frame("world", "hander_base") == "world"


def test_world_and_arm_bases(scene):
    X_WB_h, X_WB_r = scene.arm("hander").X_WB, scene.arm("receiver").X_WB
    np.testing.assert_array_equal(scene.frame_pose("world", "hander_base"), np.eye(4))
    np.testing.assert_array_equal(scene.frame_pose("hander", "world"), X_WB_h)
    np.testing.assert_array_equal(scene.frame_pose("", "receiver_base"), X_WB_r)
    # X_WA from the hander base; X_BA from the world; base to base through the world.
    np.testing.assert_array_equal(scene.resolve_pose("hander_base", X_FA, "world"), X_WB_h @ X_FA)
    np.testing.assert_array_equal(
        scene.resolve_pose("world", X_FA, "hander"), invert_pose(X_WB_h) @ X_FA
    )
    X_RA = scene.resolve_pose("hander", X_FA, "receiver_base")
    np.testing.assert_allclose(X_WB_r @ X_RA, X_WB_h @ X_FA, atol=1e-12)


def test_empty_frame_is_the_interfaces_default_and_same_frame_is_exact(scene):
    base = "hander_base"
    assert scene.resolve_pose("", X_FA, base, default=base) is not X_FA
    np.testing.assert_array_equal(scene.resolve_pose("", X_FA, base, default=base), X_FA)
    np.testing.assert_array_equal(scene.resolve_pose("hander", X_FA, base, default=base), X_FA)
    X_WA = scene.resolve_pose("", X_FA, "world", default="receiver_base")
    np.testing.assert_array_equal(X_WA, scene.arm("receiver").X_WB @ X_FA)


@pytest.mark.parametrize("frame", ["camera", "base", "hander_tool", "World"])
def test_other_frame_ids_are_refused_with_the_accepted_names(scene, frame):
    with pytest.raises(SceneError) as info:
        scene.resolve_pose(frame, X_FA, "hander_base", what="object.pose.header.frame_id")
    text = str(info.value)
    assert f"object.pose.header.frame_id {frame!r}" in text
    for accepted in ("'world'", "'hander' / 'hander_base'", "'receiver' / 'receiver_base'"):
        assert accepted in text


def test_installed_package_finds_its_config_without_ros_environment(tmp_path: Path):
    """An install prefix (<prefix>/lib/.../handoff_core, <prefix>/share/handoff_core/config)."""
    prefix = tmp_path / "prefix"
    site = prefix / "lib" / "python3" / "site-packages"
    shutil.copytree(REPO / "src" / "handoff_core" / "handoff_core", site / "handoff_core")
    config = prefix / "share" / "handoff_core" / "config"
    (config / "scenes").mkdir(parents=True)
    shutil.copy(REPO / "config" / "scenes" / "handoff.yaml", config / "scenes")
    code = "from handoff_core.paths import config_dir; print(config_dir())"
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(site)}  # no AMENT_PREFIX_PATH
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert Path(out.stdout.strip()) == config


def test_a_scene_is_found_by_its_bare_file_name_in_the_config_scenes():
    from handoff_core.paths import config_path

    by_name = load_scene("jaco_to_panda.yaml")  # issue 11's `--scene jaco_to_panda.yaml`
    assert by_name.path == config_path("scenes/jaco_to_panda.yaml")
    assert set(by_name.arms) == set(load_scene("scenes/jaco_to_panda.yaml").arms)
    with pytest.raises(SceneError, match=r"no_such_scene\.yaml nor .*scenes/no_such_scene\.yaml"):
        load_scene("no_such_scene.yaml")
    with pytest.raises(SceneError, match="scene file not found") as refused:
        load_scene("robots/no_such_scene.yaml")  # a path with a directory is taken as given
    assert " nor " not in str(refused.value)
