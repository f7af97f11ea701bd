"""Arm kinematics with Pinocchio: forward kinematics and multi-start IK (thesis §3.2.2).

`load_arm(urdf, tip_frame)` keeps exactly the joints on the path from the root to the tip
frame (the arm); every other joint (the gripper's fingers) is locked with
`pin.buildReducedModel`, so nothing depends on which arm or gripper the URDF describes.

IK is Levenberg-Marquardt on the SE(3) log error e = log(X_BT^-1 X_BG*) (the tip T's pose
error in its own frame), damped with lambda = lambda0 + w |e|^2, steps clamped to the
joint limits, restarted from random configurations within the limits until it converges
to `position_tolerance` [m] and `rotation_tolerance` [rad] or the restarts run out.
Each query runs compiled (the default: `ik_kernel.solve_starts`, for serial revolute
chains: the target's checks, the reach test and every start in one call, the same steps
bit for bit in every process) or with Pinocchio's calls (`backend="pinocchio"`, the
reference); both draw the same random starts from the caller's generator, one start
at a time, and leave it in the same state.

A redundant arm (more joints than the pose's 6, the Panda's 7) resolves its redundancy
toward a rest posture q_rest when one is given (`ik(..., rest=)`): the descent starts
there, every step adds the pull `REST_GAIN (q_rest - q)` projected into the null space
of the task Jacobian, N = I - Je^T (Je Je^T + lambda I)^-1 Je, and a converged solution
keeps moving in that null space (`REST_STEPS` steps at most, the pose held) until the
pull is spent.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from handoff_core import ik_kernel
from handoff_core.errors import RobotError

IK_BACKENDS = ("numba", "pinocchio")
"""`ArmModel.backend`: the compiled descent (`ik_kernel`) or the Pinocchio reference."""

_ORTHONORMAL_TOL = ik_kernel.ORTHONORMAL_ATOL + ik_kernel.ORTHONORMAL_RTOL * np.eye(3)
"""|R^T R - I| bound of a target's rotation, elementwise: `np.allclose(R.T @ R, I,
atol=1e-6)` (its default rtol 1e-5) without its per-call overhead."""
_NOT_ROTATION = "X_BG's rotation part is not a rotation matrix"


@dataclass(frozen=True)
class IkResult:
    """Outcome of `ArmModel.ik`: joint angles [rad], residual errors [m], [rad], and why."""

    success: bool
    q: np.ndarray
    position_error: float
    rotation_error: float
    reason: str
    iterations: int = 0
    starts: int = 0
    time: float = 0.0


class ArmModel:
    """A serial arm (Pinocchio model reduced to the root -> tip chain) and its tip frame."""

    # Levenberg-Marquardt tuning: damping lambda = LM_DAMPING0 + LM_DAMPING * |e|^2, a start
    # is abandoned after LM_STALL iterations without a 5 % error decrease, and steps are
    # scaled to at most LM_MAX_STEP [rad] per joint.
    LM_DAMPING0 = 1e-6
    LM_DAMPING = 0.05
    LM_STALL = 8
    LM_MAX_STEP = 0.6
    REST_GAIN = 0.5
    REST_STEPS = 50

    def __init__(
        self, model: pin.Model, tip_frame: str, source: Path, backend: str = "numba"
    ) -> None:
        if backend not in IK_BACKENDS:
            raise RobotError(f"unknown IK backend {backend!r}; choose from {IK_BACKENDS}")
        self.model = model
        self.data = model.createData()
        self.source = source
        self.tip_frame = tip_frame
        self.tip_id = model.getFrameId(tip_frame)
        self.chain = ik_kernel.IkChain.from_model(model, self.tip_id)
        # the compiled descent serves every serial revolute chain; others keep Pinocchio's
        self.backend = backend if self.chain is not None else "pinocchio"
        self.joint_names: list[str] = list(model.names)[1:]
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self._rng = np.random.default_rng(0)
        q_mid = self.clip(pin.neutral(model))
        self._q_neutral = q_mid  # the joints of a failed IK without a seed
        pin.forwardKinematics(model, self.data, q_mid)
        # The reach is measured from the origin of the second joint (the shoulder of a
        # usual arm); any fixed point works for the pre-filter since the reach is the max
        # distance over all configurations.
        j = 2 if model.njoints > 2 else 1
        self.shoulder = np.array(self.data.oMi[j].translation)
        self.reach = self._max_reach()
        self._reach_bound = self.reach * 1.01 + 1e-3  # `reachable`'s conservative margin

    @property
    def nq(self) -> int:
        return self.model.nq

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Joint angles clamped into [lower, upper]."""
        return np.clip(q, self.lower, self.upper)

    def random_configuration(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Uniformly random joint angles within the limits, (nq,) [rad]."""
        rng = self._rng if rng is None else rng
        span = self.upper - self.lower  # what Generator.uniform(lower, upper) computes
        if not np.isfinite(span).all():
            return rng.uniform(self.lower, self.upper)  # raises its OverflowError
        # Generator.uniform's own formula, lower + (upper - lower) u, from the same draws
        return self.lower + span * rng.random(span.shape[0])

    def fk(self, q: np.ndarray) -> np.ndarray:
        """X_BG, the tip frame in the base frame: q (nq,) -> (4, 4); q (N, nq) -> (N, 4, 4)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.nq or q.ndim not in (1, 2):
            raise RobotError(
                f"expected joint angles of shape (N, {self.nq}) or ({self.nq},), got {q.shape}"
            )
        if q.ndim == 2:
            return np.array([self.fk(qi) for qi in q])
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(pin.updateFramePlacement(self.model, self.data, self.tip_id).homogeneous)

    def reachable(self, p_BG: np.ndarray) -> bool | np.ndarray:
        """Cheap necessary condition: the point (3,) or points (N, 3) [m] lie within the reach
        sphere around the shoulder (a 1 % + 1 mm margin keeps it conservative)."""
        p = np.asarray(p_BG, dtype=float)
        ok = np.linalg.norm(p - self.shoulder, axis=-1) <= self._reach_bound
        return bool(ok) if ok.ndim == 0 else ok

    def ik(
        self,
        X_BG: np.ndarray,
        q_seed: np.ndarray | None = None,
        *,
        restarts: int = 20,
        rng: np.random.Generator | None = None,
        position_tolerance: float = 1e-3,
        rotation_tolerance: float = 1e-2,
        max_iterations: int = 80,
        rest: np.ndarray | None = None,
    ) -> IkResult:
        """Joint angles placing the tip at X_BG (4, 4), within the joint limits.

        Starts from q_seed (if given; else from `rest` if given), then from up to
        `restarts` random configurations. With `rest` (nq,) [rad] the redundancy is
        resolved toward it (module docstring). Fails fast, without iterating, when the
        position is out of reach.
        """
        t0 = time.perf_counter()
        X = np.asarray(X_BG, dtype=float)
        rng = self._rng if rng is None else rng
        if self.backend == "numba":
            return self._ik_compiled(
                X, q_seed, restarts, rng, position_tolerance, rotation_tolerance,
                max_iterations, rest, t0,
            )  # fmt: skip
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise RobotError(f"X_BG must be a finite (4, 4) pose, got shape {X.shape}")
        R = X[:3, :3]
        if not np.all(np.abs(R.T @ R - np.eye(3)) <= _ORTHONORMAL_TOL) or _det3(R) < 0:
            raise RobotError(_NOT_ROTATION)
        rest = None if rest is None else self.clip(self._joint_vector(rest, "rest"))
        if q_seed is None and rest is not None:
            q_seed = rest
        q_best = None if q_seed is None else self.clip(self._joint_vector(q_seed, "q_seed"))
        d = X[:3, 3] - self.shoulder
        dist = math.sqrt(d @ d)  # `reachable`'s test, np.linalg.norm's sum, without its calls
        if not dist <= self._reach_bound:
            q0 = q_best if q_best is not None else self._q_neutral
            return self._out_of_reach(q0, dist, t0)
        oMdes = pin.SE3(R.copy(), X[:3, 3].copy())
        best = (np.inf, np.inf, None)
        iters = 0
        for start in range(restarts + 1):
            seeded = start == 0 and q_best is not None
            q0 = q_best if seeded else self.random_configuration(rng)
            q, pe, re, n = self._solve(
                oMdes, q0, position_tolerance, rotation_tolerance, max_iterations, rest=rest
            )
            iters += n
            if pe / position_tolerance + re / rotation_tolerance < (
                best[0] / position_tolerance + best[1] / rotation_tolerance
            ):
                best = (pe, re, q)
            if pe <= position_tolerance and re <= rotation_tolerance:
                return IkResult(
                    True, q, pe, re, "converged", iters, start + 1, time.perf_counter() - t0
                )
        pe, re, q = best
        if pe < 20 * position_tolerance and re < 20 * rotation_tolerance:
            # Nearly there (typically a slow, limit-bound descent): polish the best start.
            q2, pe2, re2, n = self._solve(
                oMdes,
                q,
                position_tolerance,
                rotation_tolerance,
                4 * max_iterations,
                stall=10**9,
                rest=rest,
            )
            iters += n
            if pe2 <= position_tolerance and re2 <= rotation_tolerance:
                return IkResult(
                    True,
                    q2,
                    pe2,
                    re2,
                    "converged (polished)",
                    iters,
                    restarts + 1,
                    time.perf_counter() - t0,
                )
        reason = _not_converged(position_tolerance, rotation_tolerance, restarts, pe, re)
        return IkResult(False, q, pe, re, reason, iters, restarts + 1, time.perf_counter() - t0)

    def _ik_compiled(
        self,
        X: np.ndarray,
        q_seed: np.ndarray | None,
        restarts: int,
        rng: np.random.Generator,
        tol_p: float,
        tol_r: float,
        max_it: int,
        rest: np.ndarray | None,
        t0: float,
    ) -> IkResult:
        """`ik` in one `ik_kernel.solve_starts` call: the checks of the target, the reach
        test and the loop over the starts, drawn from `rng` as the Pinocchio path draws
        them (the same starts, the same generator state after)."""
        if X.shape != (4, 4):
            raise RobotError(f"X_BG must be a finite (4, 4) pose, got shape {X.shape}")
        use_rest = rest is not None
        if use_rest:
            rest = self.clip(self._joint_vector(rest, "rest"))
            q_seed = rest if q_seed is None else q_seed
        seeded = q_seed is not None
        q0 = self._joint_vector(q_seed, "q_seed") if seeded else self._q_neutral
        c = self.chain
        outcome, q, pe, re, iters, n_starts, dist = ik_kernel.solve_starts(
            rng, c.X_PJ, c.axes, c.X_JT, np.ascontiguousarray(X), q0, seeded, restarts,
            self.lower, self.upper, self.shoulder, self._reach_bound, tol_p, tol_r, max_it,
            self.LM_STALL, rest if use_rest else q0, use_rest, self.LM_DAMPING0,
            self.LM_DAMPING, self.LM_MAX_STEP, self.REST_GAIN, self.REST_STEPS,
        )  # fmt: skip
        if outcome == ik_kernel.NOT_FINITE:
            raise RobotError(f"X_BG must be a finite (4, 4) pose, got shape {X.shape}")
        if outcome == ik_kernel.NOT_ROTATION:
            raise RobotError(_NOT_ROTATION)
        if outcome == ik_kernel.OUT_OF_REACH:
            return self._out_of_reach(q, dist, t0)
        pe, re = float(pe), float(re)
        if outcome == ik_kernel.NOT_CONVERGED:
            reason = _not_converged(tol_p, tol_r, restarts, pe, re)
        else:
            reason = "converged" if outcome == ik_kernel.CONVERGED else "converged (polished)"
        return IkResult(
            outcome != ik_kernel.NOT_CONVERGED, q, pe, re, reason, int(iters), int(n_starts),
            time.perf_counter() - t0,
        )  # fmt: skip

    def _joint_vector(self, q: np.ndarray, name: str) -> np.ndarray:
        """q as a float (nq,) array [rad]; RobotError for another shape."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise RobotError(f"{name} must have shape ({self.nq},), got {q.shape}")
        return q

    def _out_of_reach(self, q: np.ndarray, dist: float, t0: float) -> IkResult:
        """The failed result of a target `dist` [m] from the shoulder, beyond the reach."""
        reason = f"target is {dist:.3f} m from the shoulder, beyond the reach of {self.reach:.3f} m"
        return IkResult(
            False, q, float("inf"), float("inf"), reason, 0, 0, time.perf_counter() - t0
        )

    def _solve(
        self,
        oMdes: pin.SE3,
        q: np.ndarray,
        tol_p: float,
        tol_r: float,
        max_it: int,
        stall: int | None = None,
        rest: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float, float, int]:
        """One Levenberg-Marquardt descent from q with Pinocchio's calls (the reference of
        `ik_kernel.solve`); returns (q, position err, rotation err, its). `oMdes`: the
        target X_BG*."""
        max_stall = self.LM_STALL if stall is None else stall
        model, data, fid = self.model, self.data, self.tip_id
        eye = np.eye(6)
        prev = np.inf
        n_stall = 0
        pe = re = np.inf
        for it in range(1, max_it + 1):
            pin.computeJointJacobians(model, data, q)  # forward kinematics + joint Jacobians
            oMf = pin.updateFramePlacement(model, data, fid)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            iMd = oMf.actInv(oMdes)
            err = pin.log6(iMd).vector
            pe = float(np.linalg.norm(oMdes.translation - oMf.translation))
            re = float(np.linalg.norm(err[3:]))
            if pe <= tol_p and re <= tol_r:
                if rest is not None:
                    q, pe, re = self._toward_rest(oMdes, q, rest, tol_p, tol_r)
                return q, pe, re, it
            e2 = float(err @ err)
            n_stall = n_stall + 1 if e2 > 0.95 * prev else 0
            if n_stall >= max_stall:
                break
            prev = min(prev, e2)
            Je = pin.Jlog6(iMd.inverse()) @ J  # d(err)/dq = -Je
            damping = (self.LM_DAMPING0 + self.LM_DAMPING * e2) * eye
            dq = Je.T @ np.linalg.solve(Je @ Je.T + damping, err)
            if rest is not None:
                dq += self._null_pull(Je, damping, q, rest)
            # Active set: joints at a limit that the step pushes further out are frozen.
            blocked = ((q <= self.lower) & (dq < 0)) | ((q >= self.upper) & (dq > 0))
            if blocked.any():
                Je[:, blocked] = 0.0
                dq = Je.T @ np.linalg.solve(Je @ Je.T + damping, err)
            step = np.abs(dq).max()
            if step > self.LM_MAX_STEP:
                dq *= self.LM_MAX_STEP / step
            q = self.clip(q + dq)
        return q, pe, re, it

    def _null_pull(
        self, Je: np.ndarray, damping: np.ndarray, q: np.ndarray, rest: np.ndarray
    ) -> np.ndarray:
        """REST_GAIN (q_rest - q) projected into the null space of the task Jacobian Je."""
        pull = self.REST_GAIN * (rest - q)
        return pull - Je.T @ np.linalg.solve(Je @ Je.T + damping, Je @ pull)

    def _toward_rest(
        self, oMdes: pin.SE3, q: np.ndarray, rest: np.ndarray, tol_p: float, tol_r: float
    ) -> tuple[np.ndarray, float, float]:
        """Null-space steps toward `rest` from a converged q, each corrected back onto the
        pose and kept only while the pose stays within tolerance."""
        model, data, fid = self.model, self.data, self.tip_id
        pe = re = 0.0
        for _ in range(self.REST_STEPS):
            pin.computeJointJacobians(model, data, q)
            oMf = pin.updateFramePlacement(model, data, fid)
            iMd = oMf.actInv(oMdes)
            err = pin.log6(iMd).vector
            Je = pin.Jlog6(iMd.inverse()) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            damping = self.LM_DAMPING0 * np.eye(6)
            dq = self._null_pull(Je, damping, q, rest)
            dq += Je.T @ np.linalg.solve(Je @ Je.T + damping, err)
            if np.abs(dq).max() < 1e-4:
                break
            q_new = self.clip(q + dq)
            X = pin.SE3(self.fk(q_new))
            pe_new = float(np.linalg.norm(oMdes.translation - X.translation))
            re_new = float(np.linalg.norm(pin.log3(X.rotation.T @ oMdes.rotation)))
            if pe_new > tol_p or re_new > tol_r:
                break
            q, pe, re = q_new, pe_new, re_new
        else:
            return q, pe, re
        X = pin.SE3(self.fk(q))
        return (
            q,
            float(np.linalg.norm(oMdes.translation - X.translation)),
            float(np.linalg.norm(pin.log3(X.rotation.T @ oMdes.rotation))),
        )

    def _max_reach(self) -> float:
        """Max distance [m] of the tip from the shoulder: sampling, then gradient ascent."""
        model, data, fid = self.model, self.data, self.tip_id
        rng = np.random.default_rng(12345)
        samples = rng.uniform(self.lower, self.upper, size=(1500, self.nq))
        dist = np.array([np.linalg.norm(self.fk(q)[:3, 3] - self.shoulder) for q in samples])
        best = float(dist.max())
        for q in samples[np.argsort(dist)[-4:]]:
            for _ in range(150):
                pin.computeJointJacobians(model, data, q)
                r = pin.updateFramePlacement(model, data, fid).translation - self.shoulder
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
                g = J.T @ r
                q = self.clip(q + 2.0 * g)
            best = max(best, float(np.linalg.norm(self.fk(q)[:3, 3] - self.shoulder)))
        return best


def _not_converged(tol_p: float, tol_r: float, restarts: int, pe: float, re: float) -> str:
    """The reason of a query no start solved: its tolerances, starts and best errors."""
    return (
        f"no solution within {tol_p} m / {tol_r} rad after {restarts + 1} starts "
        f"(best {pe:.2e} m, {re:.2e} rad)"
    )


def _det3(R: np.ndarray) -> float:
    """det R of a 3x3 matrix by cofactors (np.linalg.det's LAPACK call costs more here)."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def load_arm(urdf_path: str | Path, tip_frame: str, backend: str = "numba") -> ArmModel:
    """Load a URDF with Pinocchio and keep only the joints between the root and `tip_frame`.

    `backend`: the IK descent, compiled (`ik_kernel`, the default) or Pinocchio's (the
    reference; both take the same steps, tests/core/test_ik_kernel.py).

    Raises RobotError for a missing or malformed URDF, an unknown tip frame, or arm joints
    that are not single-coordinate (e.g. URDF `continuous`).
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise RobotError(f"URDF {path} does not exist")
    try:
        full = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: not a valid URDF: {exc}") from None
    if not full.existFrame(tip_frame):
        names = [f.name for f in full.frames]
        raise RobotError(f"{path}: no frame {tip_frame!r}; frames are {names}")
    parent = full.frames[full.getFrameId(tip_frame)].parentJoint
    keep = set(full.supports[parent])
    lock = [j for j in range(1, full.njoints) if j not in keep]
    q_ref = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
    model = pin.buildReducedModel(full, lock, q_ref) if lock else full
    if model.nq != model.nv or model.nq == 0:
        raise RobotError(
            f"{path}: the joints up to {tip_frame!r} must each have one coordinate "
            f"(revolute/prismatic with limits); got nq={model.nq}, nv={model.nv}"
        )
    if not np.all(np.isfinite(model.lowerPositionLimit)) or np.any(
        model.upperPositionLimit <= model.lowerPositionLimit
    ):
        raise RobotError(f"{path}: every arm joint needs finite limits with lower < upper")
    return ArmModel(model, tip_frame, path, backend)
