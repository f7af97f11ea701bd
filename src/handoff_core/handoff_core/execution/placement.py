"""Where the hander presents the object: the handoff pose chosen for the receiver (§6.3).

The thesis hands over at one fixed pose and names "the optimization of the placement of
the object for the receiver robot to grasp it" as future work. Here, once the hander
holds the object (palm frame G, the object at X_GO measured in the simulator):

1. Candidates: object positions p on a grid around the scene's handoff position
   (`PlacementParams.half_extent`, `step`), kept where both arms' reach spheres contain
   them, times rotations theta of the hander's wrist about its palm axis z_G
   (`angles`): the palm orientation is the fixed pose's, R_WG(theta) = R_WG0 Rz(theta)
   with R_WG0 = R_WO_handoff R_OG, and X_WO = X_WG(theta) X_GO placed so that the object
   origin is at p. The fixed pose (theta = 0 at the scene's position) is always one.
2. For each candidate the hander's IK for its palm there, collision-free with the object
   attached (EXACT, the receiver at home), and for its palm `retreat_distance` back along
   its axis, reached along the straight line (IK at `RETREAT_STEPS` points, each seeded
   with the last, joints moving at most `RETREAT_JOINT_STEP` between two: the hander
   retreats that way after the release), else the candidate is out.
3. For each receiver grasp X_OG_r (the planned receivers, moved with the palm by the
   object's displacement in it, `receiver_planner.moved_receivers`), its IK at
   X_WO X_OG_r and at the pre-grasp `approach_distance` back along its palm axis, then
   its clearance from the hander ARM (every link of the arm and gripper at the
   candidate's hander IK, `MotionPlanner.checker`): the receiver in its pre-shape
   touches nothing at the grasp (EXACT) and keeps the motion planner's padding at the
   pre-grasp (FREE).
4. Score: S = sum over the reachable receivers of (max(q_r, 0) + `SCORE_FLOOR`), the
   number of receivers the receiver can take, weighted by their quality q_r (eq 3.9
   terms); the highest S wins, ties (within `TIE`) broken by the hander's distance from
   its joint limits (the smallest, over its joints, of min(q - lower, upper - q) /
   (upper - lower)), then by the distance from the fixed pose.

Frames: W world, B an arm's base, O object, G palm. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from handoff_core.execution.attached import HandModels, HandState
from handoff_core.motion.collision import CheckMode
from handoff_core.motion.types import WorldState
from handoff_core.results import ReceiverPair
from handoff_core.transforms import invert_pose

SCORE_FLOOR = 0.01
"""Weight a reachable receiver adds on top of its q_r (so one of quality 0 still counts)."""
TIE = 1e-9
"""Scores closer than this are a tie."""
RETREAT_STEPS = 4
"""IK points along the hander's straight retreat checked for a candidate."""
RETREAT_JOINT_STEP = 0.5
"""Largest joint change [rad] between two of them (more: a branch flip, no straight line)."""
PLACEMENTS = ("optimize", "fixed")
"""`ExecutionParams.placement`: choose the handoff pose, or the scene's fixed one."""


@dataclass(frozen=True)
class PlacementParams:
    """The candidate grid: a box of half sizes `half_extent` (3,) [m] around the scene's
    handoff position, `step` [m] apart, times the wrist rotations `angles` [rad];
    `ik_restarts`: random restarts of each IK query (besides its seed: the last hander
    solution found, or the receiver's at the grasp for its pre-grasp)."""

    half_extent: tuple[float, float, float] = (0.10, 0.10, 0.10)
    step: float = 0.10
    angles: tuple[float, ...] = (0.0, -math.pi / 4, math.pi / 4, -math.pi / 2, math.pi / 2)
    ik_restarts: int = 1


@dataclass
class Candidate:
    """One candidate handoff pose: the object at `X_WO`, the wrist turned by `angle`
    [rad]; `score` S, `reachable` the indices of the receivers that can take it there,
    `hander_margin` [-] the hander's normalized distance from its joint limits (-1: no
    hander IK), `q_hander` its joints [rad] (None: no IK)."""

    X_WO: np.ndarray
    angle: float
    score: float = 0.0
    reachable: list[int] = field(default_factory=list)
    hander_margin: float = -1.0
    q_hander: np.ndarray | None = None


@dataclass
class Placement:
    """The chosen handoff pose (`best`), the fixed pose's candidate (`fixed`), every
    candidate evaluated and the wall time [s]."""

    best: Candidate
    fixed: Candidate
    candidates: list[Candidate]
    seconds: float

    @property
    def X_WO(self) -> np.ndarray:
        """The chosen pose of the object (4, 4) in W."""
        return self.best.X_WO


def rot_z(angle: float) -> np.ndarray:
    """X (4, 4): a rotation by `angle` [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    X = np.eye(4)
    X[:2, :2] = [[c, -s], [s, c]]
    return X


def joint_margin(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """The smallest normalized distance of q (n,) from its limits, in [0, 0.5]."""
    span = np.maximum(upper - lower, 1e-12)
    return float(np.min(np.minimum(q - lower, upper - q) / span))


class PlacementChooser:
    """Scores candidate handoff poses for one scene's two arms (module docstring)."""

    def __init__(
        self,
        hands: HandModels,
        approach_distance: float,
        params: PlacementParams | None = None,
        hander: str = "hander",
        receiver: str = "receiver",
        retreat_distance: float = 0.0,
    ) -> None:
        self.hands = hands
        self.motion = hands.planner
        self.scene = self.motion.scene
        self.approach_distance = approach_distance
        self.retreat_distance = retreat_distance
        self.params = params or PlacementParams()
        self.hander, self.receiver = hander, receiver

    def positions(self) -> np.ndarray:
        """Grid positions (N, 3) [m] in W that both arms' reach spheres contain, the
        scene's handoff position first."""
        p0 = self.scene.X_WO_handoff[:3, 3]
        axes = [
            np.arange(-h, h + 1e-9, self.params.step) if h > 0 else np.zeros(1)
            for h in self.params.half_extent
        ]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        order = np.argsort(np.linalg.norm(grid, axis=1), kind="stable")  # the centre first
        points = p0 + grid[order]
        keep = np.ones(len(points), dtype=bool)
        for arm in (self.hander, self.receiver):
            X_BW = invert_pose(self.scene.arm(arm).X_WB)
            p_B = points @ X_BW[:3, :3].T + X_BW[:3, 3]
            keep &= np.asarray(self.motion.arm(arm).kinematics.reachable(p_B))
        keep[0] = True  # the fixed pose is always a candidate
        return points[keep]

    def candidates(self, X_GO: np.ndarray, X_OGh: np.ndarray) -> list[Candidate]:
        """Every candidate pose of the object held at X_GO (module docstring, step 1)."""
        R_WG0 = self.scene.X_WO_handoff[:3, :3] @ X_OGh[:3, :3]
        out = []
        for p in self.positions():
            for angle in self.params.angles:
                X_WG = np.eye(4)
                X_WG[:3, :3] = R_WG0 @ rot_z(angle)[:3, :3]
                X_WO = X_WG @ X_GO
                X_WO[:3, 3] = p
                out.append(Candidate(X_WO, float(angle)))
        return out

    def choose(
        self,
        q_hander_fingers: np.ndarray,
        X_GO: np.ndarray,
        receivers: Sequence[ReceiverPair],
        mesh,
        seed: int = 0,
    ) -> Placement:
        """The best handoff pose for the hander's hand (fingers q_hander_fingers [rad],
        the object `mesh` at X_GO) and the receiver grasps `receivers` (X_OG_r in O)."""
        t = time.perf_counter()
        rng = np.random.default_rng(seed)
        X_OGh = invert_pose(X_GO)
        candidates = self.candidates(X_GO, X_OGh)
        held = HandState(np.asarray(q_hander_fingers, dtype=float), mesh, X_GO, "held_object")
        hander_checker = self.hands.with_hands({self.hander: held}).checker(
            self.hander, self.motion.home_world()
        )
        q_seed = None
        for c in candidates:
            self._score(c, held, hander_checker, X_OGh, receivers, rng, q_seed)
            q_seed = c.q_hander if c.q_hander is not None else q_seed
        fixed = candidates[0]
        best = max(
            candidates,
            key=lambda c: (
                round(c.score / TIE) if c.score > 0 else -1,
                c.hander_margin,
                -np.linalg.norm(c.X_WO[:3, 3] - fixed.X_WO[:3, 3]) - abs(c.angle),
            ),
        )
        return Placement(best, fixed, candidates, time.perf_counter() - t)

    def _straight_retreat(self, X_WG: np.ndarray, q: np.ndarray) -> bool:
        """The hander's palm at X_WG (joints q [rad]) can move `retreat_distance` straight
        back along its axis: IK at `RETREAT_STEPS` points of the line, each seeded with the
        last, no joint moving more than `RETREAT_JOINT_STEP` [rad] between two (a branch
        flip or a singularity on the way fails it, as the Cartesian retreat would)."""
        kin = self.motion.arm(self.hander).kinematics
        X_BG = invert_pose(self.scene.arm(self.hander).X_WB) @ X_WG
        for d in np.linspace(0.0, self.retreat_distance, RETREAT_STEPS + 1)[1:]:
            X = X_BG.copy()
            X[:3, 3] -= d * X_BG[:3, 2]
            step = kin.ik(X, q, restarts=0)
            if not step.success or np.max(np.abs(step.q - q)) > RETREAT_JOINT_STEP:
                return False
            q = step.q
        return True

    def _score(self, c: Candidate, held: HandState, checker, X_OGh, receivers, rng, q_seed) -> None:
        """Steps 2-4 of the module docstring for one candidate (fills it in)."""
        hander_kin = self.motion.arm(self.hander).kinematics
        X_WG = c.X_WO @ X_OGh
        ik = hander_kin.ik(
            invert_pose(self.scene.arm(self.hander).X_WB) @ X_WG,
            q_seed,
            restarts=self.params.ik_restarts,
            rng=rng,
        )
        if not ik.success or not checker.is_valid(ik.q, CheckMode.EXACT):
            return
        if self.retreat_distance > 0 and not self._straight_retreat(X_WG, ik.q):
            return
        c.q_hander = ik.q
        c.hander_margin = joint_margin(ik.q, hander_kin.lower, hander_kin.upper)
        kin = self.motion.arm(self.receiver).kinematics
        gripper = self.hands.grippers[self.receiver]
        X_BW = invert_pose(self.scene.arm(self.receiver).X_WB)
        checkers: dict[bytes, object] = {}
        for i, pair in enumerate(receivers):
            g = pair.receiver
            X_BG = X_BW @ c.X_WO @ g.X_OG
            grasp = kin.ik(X_BG, restarts=self.params.ik_restarts, rng=rng)
            if not grasp.success:
                continue
            X_BP = X_BG.copy()
            X_BP[:3, 3] -= self.approach_distance * X_BG[:3, 2]
            pre = kin.ik(X_BP, q_seed=grasp.q, restarts=self.params.ik_restarts, rng=rng)
            if not pre.success:
                continue
            q_pre = gripper.joint_positions(g.amplitudes)
            key = np.round(q_pre, 4).tobytes()
            if key not in checkers:
                hands = {self.hander: HandState(held.q_fingers), self.receiver: HandState(q_pre)}
                world = WorldState({self.hander: ik.q})
                checkers[key] = self.hands.with_hands(hands).checker(self.receiver, world)
            arm_checker = checkers[key]
            if arm_checker.is_valid(grasp.q, CheckMode.EXACT) and arm_checker.is_valid(
                pre.q, CheckMode.FREE
            ):
                c.reachable.append(i)
                c.score += max(float(pair.pair_quality), 0.0) + SCORE_FLOOR
