"""GripperModel from config/grippers/kg3.yaml: parsing, batched FK, contacts, SDF, URDF match."""

import math
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from scipy.spatial import ConvexHull

from handoff_core.errors import GripperError
from handoff_core.gripper import load_gripper
from handoff_core.paths import config_path
from handoff_core.transforms import rpy_to_matrix

ROOT = Path(__file__).resolve().parents[2]
KG3 = ROOT / "config" / "grippers" / "kg3.yaml"
URDF = ROOT / "config" / "robots" / "jaco_kg3.urdf"
OPEN_ANGLE = math.radians(52.8)  # kinova-ros kinova_finger_set.xacro: open fingers vs hand axis
CONVERGE = math.radians(10.58)  # same source: index/pinkie closing planes turned by this


@pytest.fixture(scope="module")
def g():
    return load_gripper(KG3)


@pytest.fixture(scope="module")
def doc():
    return yaml.safe_load(KG3.read_text())


def test_kg3_loads_with_the_expected_structure(g):
    assert g.name == "kg3"
    assert g.palm_link == "kg3_palm"
    assert [f.name for f in g.fingers] == ["thumb", "index", "pinkie"]
    assert g.n_joints == 6 and g.n_contacts == 6
    assert g.eigengrasp_names == ["pinch", "full_close"]
    assert g.eigengrasps.shape == (2, 6)
    assert g.opposition_pairs.shape == (4, 2)
    thumb = {g.contact_names.index(n) for n in ("thumb_proximal_pad", "thumb_distal_pad")}
    assert all(int(p[0]) in thumb and int(p[1]) not in thumb for p in g.opposition_pairs)
    for f in g.fingers:
        assert [g.joint_names[j] for j in f.joint_indices] == [
            f"kg3_{f.name}_proximal_joint",
            f"kg3_{f.name}_distal_joint",
        ]
    assert {s.kind for s in g.shapes} <= {"box", "cylinder"}
    assert len(g.shapes) == 7
    assert np.all(g.joint_lower < g.joint_upper)
    np.testing.assert_allclose(g.underactuation.free_coupling, 0.5)
    assert g.friction > 0 and g.grip_force > 0 and g.payload > 0


def _expected_tip(doc, finger, q_prox, q_dist):
    """Fingertip in G by hand: planar 2R chain in the finger's closing plane.

    Proximal length = the distal joint's offset, distal length = the distal box's length.
    The phalanx leaves the hand axis (+z) at OPEN_ANGLE - q, outwards (thumb towards -x,
    the others towards +x), and the closing plane of index/pinkie is turned by +-CONVERGE.
    """
    f = next(f for f in doc["fingers"] if f["name"] == finger)
    base = np.array(f["base"]["xyz"])
    l1 = f["links"][1]["origin"]["xyz"][0]
    l2 = f["links"][1]["shapes"][0]["size"][0]
    out = -1.0 if finger == "thumb" else 1.0
    yaw = {"thumb": 0.0, "index": CONVERGE, "pinkie": -CONVERGE}[finger]

    def direction(angle):
        d = np.array([out * math.sin(angle), 0.0, math.cos(angle)])
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])

    return base + l1 * direction(OPEN_ANGLE - q_prox) + l2 * direction(OPEN_ANGLE - q_prox - q_dist)


def _tips(g, q):
    """Fingertips from link_poses: the far end of each distal box along its link's +x."""
    X = g.link_poses(q)
    tips = {}
    for f in g.fingers:
        i = g.link_names.index(f.link_names[-1])
        box = next(s for s in g.shapes if s.link == f.link_names[-1])
        tips[f.name] = X[i, :3, :3] @ [box.size[0], 0, 0] + X[i, :3, 3]
    return tips


def test_fingertips_at_q_open_match_hand_computation(g, doc):
    tips = _tips(g, g.q_open)
    for name in ("thumb", "index", "pinkie"):
        np.testing.assert_allclose(tips[name], _expected_tip(doc, name, 0.0, 0.0), atol=1e-6)
    # Numbers: thumb tip at base + (0.044 + 0.040) m along 52.8 deg from +z towards -x.
    np.testing.assert_allclose(
        tips["thumb"],
        [-0.03126 - 0.084 * math.sin(OPEN_ANGLE), 0.0, 0.0047 + 0.084 * math.cos(OPEN_ANGLE)],
        atol=1e-6,
    )


def test_fingertips_at_full_close_match_hand_computation(g, doc):
    q = g.joint_positions(np.array([0.0, 1.0]))
    tips = _tips(g, q)
    for f in g.fingers:
        qp, qd = q[f.joint_indices[0]], q[f.joint_indices[1]]
        assert qp == pytest.approx(0.95) and qd == pytest.approx(0.475)
        np.testing.assert_allclose(tips[f.name], _expected_tip(doc, f.name, qp, qd), atol=1e-6)
    # Closing brings the tips together: thumb and index tips end up within 2 cm in x.
    assert abs(tips["thumb"][0] - tips["index"][0]) < 0.02


def test_eigengrasp_amplitudes_zero_give_q_open_and_results_stay_in_limits(g):
    np.testing.assert_array_equal(g.joint_positions(np.zeros(2)), g.q_open)
    a = np.random.default_rng(0).uniform(0, 1, (200, 2))
    a[0] = [1, 1]
    q = g.joint_positions(a)
    assert q.shape == (200, 6)
    assert np.all(q >= g.joint_lower) and np.all(q <= g.joint_upper)
    pinch = g.joint_positions(np.array([1.0, 0.0]))
    pinkie = g.fingers[2].joint_indices
    np.testing.assert_array_equal(pinch[pinkie], g.q_open[pinkie])  # pinch leaves the pinkie
    assert np.all(pinch[g.fingers[0].joint_indices] > 0)


def test_contact_normals_are_unit_and_point_inwards_at_full_close(g):
    q = g.joint_positions(np.array([0.0, 1.0]))
    p, n = g.virtual_contacts(q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    centre = p.mean(axis=0)
    assert np.all(np.einsum("ij,ij->i", n, centre - p) > 0)
    # pinch: the thumb's and the index's pads face each other
    p2, n2 = g.virtual_contacts(g.joint_positions(np.array([1.0, 0.0])))
    ti, ii = g.contact_names.index("thumb_distal_pad"), g.contact_names.index("index_distal_pad")
    assert n2[ti] @ n2[ii] < -0.5
    assert n2[ti] @ (p2[ii] - p2[ti]) > 0


def test_virtual_contacts_batch_matches_single_and_link_frames(g):
    rng = np.random.default_rng(1)
    q = rng.uniform(g.joint_lower, g.joint_upper, (64, 6))
    p, n = g.virtual_contacts(q)
    assert p.shape == (64, 6, 3) and n.shape == (64, 6, 3)
    X = g.link_poses(q)
    for i in (0, 17, 63):
        p1, n1 = g.virtual_contacts(q[i])
        np.testing.assert_allclose(p1, p[i], atol=1e-14)
        np.testing.assert_allclose(n1, n[i], atol=1e-14)
        for c, link in enumerate(g.contact_links):
            Xl = X[i, g.link_names.index(link)]
            np.testing.assert_allclose(Xl[:3, :3] @ g.p_LC[c] + Xl[:3, 3], p[i, c], atol=1e-12)
            np.testing.assert_allclose(Xl[:3, :3] @ g.n_LC[c], n[i, c], atol=1e-12)


def test_link_poses_are_rigid_transforms_and_palm_is_identity(g):
    q = np.random.default_rng(2).uniform(g.joint_lower, g.joint_upper, (32, 6))
    X = g.link_poses(q)
    R = X[..., :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(X[:, 0], np.broadcast_to(np.eye(4), (32, 4, 4)), atol=1e-15)


def test_surface_points_cover_all_links_and_lie_on_the_surface(g):
    q = g.q_open
    s = g.surface_points(q)
    assert 24 <= len(s) <= 150
    assert set(g.surface_point_links.tolist()) == set(range(len(g.link_names)))
    d = g.signed_distance(q, s)
    assert np.all(d <= 1e-9)  # on the union's surface or inside another primitive
    assert np.mean(np.abs(d) < 1e-9) > 0.8
    thumb = g.link_surface_points(q, "kg3_thumb_distal")
    np.testing.assert_allclose(
        thumb, s[g.surface_point_links == g.link_names.index("kg3_thumb_distal")]
    )
    batch = g.surface_points(np.stack([q, q + 0.3]))
    np.testing.assert_allclose(batch[0], s, atol=1e-14)
    with pytest.raises(GripperError, match="unknown link"):
        g.link_surface_points(q, "kg3_sixth_finger")


def test_signed_distance_inside_outside_and_exact_values(g):
    q = g.joint_positions(np.array([0.3, 0.2]))
    X = g.link_poses(q)
    prox = X[g.link_names.index("kg3_thumb_proximal")]
    dist = X[g.link_names.index("kg3_thumb_distal")]
    centre = prox[:3, :3] @ [0.022, 0, 0] + prox[:3, 3]  # centre of the 0.044x0.020x0.012 box
    beyond = dist[:3, :3] @ [0.040 + 0.05, 0, 0] + dist[:3, 3]  # 5 cm past the fingertip face
    palm_inside = np.array([0.0, 0.0, -0.035])
    palm_front = np.array([0.0, 0.0, 0.002])  # 2 mm in front of the palm surface, mid-palm
    d = g.signed_distance(q, np.array([centre, beyond, palm_inside, palm_front]))
    np.testing.assert_allclose(d, [-0.006, 0.05, -0.035, 0.002], atol=1e-9)
    far = g.signed_distance(q, np.array([[0.0, 0.0, 1.0]]))
    assert far[0] > 0.8


def test_convex_hull_points_enclose_the_surface_samples(g):
    q = g.joint_positions(np.array([0.5, 0.5]))
    v = g.convex_hull_points(q)
    assert v.ndim == 2 and v.shape[1] == 3 and len(v) == 6 * 8 + 32
    hull = ConvexHull(v)
    s = g.surface_points(q)
    # cylinders are 16-gons in the hull: rim points lie at most r (1 - cos(pi/16)) outside
    assert np.max(s @ hull.equations[:, :3].T + hull.equations[:, 3]) < 1e-3


def test_shapes_describe_every_link(g):
    links = {s.link for s in g.shapes}
    assert links == set(g.link_names)
    for s in g.shapes:
        assert s.size.shape == ((3,) if s.kind == "box" else (2,))
        np.testing.assert_allclose(s.X_LS[:3, :3] @ s.X_LS[:3, :3].T, np.eye(3), atol=1e-12)


def test_urdf_finger_link_poses_agree_with_link_poses(g):
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    rng = np.random.default_rng(3)
    palm = model.getFrameId(g.palm_link)
    for _ in range(10):
        q_f = rng.uniform(g.joint_lower, g.joint_upper)
        q = pin.randomConfiguration(model)
        for name, val in zip(g.joint_names, q_f, strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = val
        pin.framesForwardKinematics(model, data, q)
        oMg = data.oMf[palm]
        X = g.link_poses(q_f)
        for i, link in enumerate(g.link_names):
            X_urdf = (oMg.inverse() * data.oMf[model.getFrameId(link)]).homogeneous
            np.testing.assert_allclose(X_urdf, X[i], atol=1e-9)


def _write(tmp_path, doc):
    p = tmp_path / "bad_gripper.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_malformed_yaml_raises_gripper_error_naming_file_and_field(tmp_path, doc):
    bad = yaml.safe_load(yaml.safe_dump(doc))
    del bad["eigengrasps"]
    with pytest.raises(GripperError, match=r"bad_gripper\.yaml.*'eigengrasps'"):
        load_gripper(_write(tmp_path, bad))

    bad = yaml.safe_load(yaml.safe_dump(doc))
    bad["fingers"][1]["links"][0]["joint"]["lower"] = "zero"
    with pytest.raises(GripperError, match=r"fingers\[1\]\.links\[0\]\.joint\.lower"):
        load_gripper(_write(tmp_path, bad))

    bad = yaml.safe_load(yaml.safe_dump(doc))
    bad["virtual_contacts"][0]["link"] = "kg3_nowhere"
    with pytest.raises(GripperError, match=r"virtual_contacts\[0\]\.link"):
        load_gripper(_write(tmp_path, bad))

    bad = yaml.safe_load(yaml.safe_dump(doc))
    bad["palm"]["shapes"][0]["kind"] = "sphere"
    with pytest.raises(GripperError, match=r"palm\.shapes\[0\]\.kind"):
        load_gripper(_write(tmp_path, bad))

    bad = yaml.safe_load(yaml.safe_dump(doc))
    bad["opposition_pairs"][0] = ["thumb_distal_pad", "nobody"]
    with pytest.raises(GripperError, match=r"opposition_pairs\[0\]"):
        load_gripper(_write(tmp_path, bad))

    p = tmp_path / "broken.yaml"
    p.write_text("name: kg3\nfingers: [unclosed\n")
    with pytest.raises(GripperError, match=r"broken\.yaml"):
        load_gripper(p)
    with pytest.raises(GripperError, match="does not exist"):
        load_gripper(tmp_path / "missing.yaml")


def test_wrong_joint_array_shape_raises(g):
    with pytest.raises(GripperError, match="shape"):
        g.virtual_contacts(np.zeros((4, 5)))


def test_rpy_matches_urdf_convention():
    r, p, y = 0.3, -0.7, 2.1
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_to_matrix([r, p, y]), Rz @ Ry @ Rx, atol=1e-15)


def test_report_virtual_contacts_timing(g):
    """Measured, not asserted: virtual_contacts for N = 256 (target well under 100 us)."""
    q = np.random.default_rng(4).uniform(g.joint_lower, g.joint_upper, (256, 6))
    g.virtual_contacts(q)
    reps = 300
    best = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            g.virtual_contacts(q)
        best.append((time.perf_counter() - t0) / reps)
    print(f"\nvirtual_contacts N=256: {min(best) * 1e6:.1f} us (best of 5 x {reps})")


def test_signed_distance_agrees_with_coal_outside_and_shapes_build_coal_geometry(g):
    coal = pytest.importorskip("coal")
    q = g.joint_positions(np.array([0.3, 0.6]))
    X_GS = g.shape_poses(q)
    geoms = [
        coal.Box(*s.size) if s.kind == "box" else coal.Cylinder(s.size[0], s.size[1])
        for s in g.shapes
    ]
    point = coal.Sphere(1e-9)
    P = np.random.default_rng(6).normal(size=(100, 3)) * 0.06
    sd = g.signed_distance(q, P)
    checked = 0
    for p, d in zip(P, sd, strict=True):
        if d <= 0:
            continue
        ref = min(
            coal.distance(
                geom,
                coal.Transform3s(X[:3, :3], X[:3, 3]),
                point,
                coal.Transform3s(np.eye(3), p),
                coal.DistanceRequest(),
                coal.DistanceResult(),
            )
            for geom, X in zip(geoms, X_GS, strict=True)
        )
        assert d == pytest.approx(ref, abs=1e-8)
        checked += 1
    assert checked > 50


def test_more_open_follows_each_grippers_opening_sense(g):
    """The KG-3 opens towards -q (open at 0), the Franka hand towards +q (0.04 m): the
    more open of two postures is the minimum for the one and the maximum for the other."""
    q_a = np.array([0.2, 0.9, 0.0, 1.5, 0.7, 0.1])
    q_b = np.array([0.5, 0.3, 0.4, 1.5, 0.2, 0.0])
    np.testing.assert_array_equal(g.more_open(q_a, q_b), np.minimum(q_a, q_b))
    hand = load_gripper(config_path("grippers/panda_hand.yaml"))
    closed, half = np.array([0.0, 0.01]), np.array([0.02, 0.005])
    np.testing.assert_array_equal(hand.more_open(closed, half), [0.02, 0.01])
    np.testing.assert_array_equal(hand.more_open(closed, hand.q_open), hand.q_open)


def test_antipodal_seeds_is_an_optional_flag_of_the_description(tmp_path, doc):
    plain = yaml.safe_load(yaml.safe_dump(doc))
    plain.pop("antipodal_seeds", None)
    g = load_gripper(_write(tmp_path, plain))
    assert not g.antipodal_seeds and not g.antipodal_restarts
    for value, every_run, restarts in [(False, False, False), (True, True, True),
                                       ("restarts", False, True)]:  # fmt: skip
        plain["antipodal_seeds"] = value
        g = load_gripper(_write(tmp_path, plain))
        assert (g.antipodal_seeds, g.antipodal_restarts) == (every_run, restarts)
    plain["antipodal_seeds"] = "yes"
    with pytest.raises(GripperError, match=r"'antipodal_seeds' must be true, false or 'restarts'"):
        load_gripper(_write(tmp_path, plain))
