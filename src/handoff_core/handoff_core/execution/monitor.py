"""What the physics did at every step of a handoff: robot-robot contact and distance,
the object's support contacts while it should be in the air, its slip in the holding hand.

`StepMonitor.after_step()` is called after every physics step (`SimWorld.step`) and
accumulates into the `PhaseStats` of the current phase:

- robot-robot contact: any PyBullet contact point between any link of one arm and any
  link of the other (`getContactPoints(A, B)`, the contacts of the last step);
- minimum robot-robot distance d_AB = min over link pairs of the signed distance
  between their collision shapes [m] (`getClosestPoints(A, B, horizon)`, negative when
  penetrating), every `distance_every` steps; beyond `horizon` it is reported as inf;
  each query measures only the pairs nearer than the phase's minimum so far (the same
  minimum, at a fraction of the cost while the arms are apart);
- support contact: the object touching the table or the floor while `airborne` is set
  (from the lift-off to the place's descent);
- object displacement in the holding hand: with X_GO(t) = X_WG(t)^-1 X_WO(t) the
  object's pose in the palm frame G of the arm that holds it and X_GO(t0) its value when
  the hold began, the displacement |p_GO(t) - p_GO(t0)| [m] and the rotation angle of
  R_GO(t0)^T R_GO(t) [rad], maxima over the phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from handoff_core.sim.world import SimWorld
from handoff_core.transforms import invert_pose

DISTANCE_HORIZON = 1.0
"""Farthest robot-robot distance [m] that is measured (farther: inf)."""


@dataclass
class PhaseStats:
    """Per-phase counts and extremes (SI units); see the module docstring."""

    steps: int = 0
    robot_contact_steps: int = 0
    robot_contact_points: int = 0
    robot_contact_links: list[str] = field(default_factory=list)
    first_robot_contact_time: float = math.nan
    support_contact_steps: int = 0
    support_contacts: list[str] = field(default_factory=list)
    first_support_contact_time: float = math.nan
    min_robot_distance: float = math.inf
    max_object_displacement: float = 0.0
    max_object_rotation: float = 0.0
    holder: str = ""

    @property
    def robots_touched(self) -> bool:
        return self.robot_contact_steps > 0

    @property
    def support_touched(self) -> bool:
        return self.support_contact_steps > 0


def support_contacts(world: SimWorld, floor: int | None) -> list[str]:
    """ "table" and/or "floor" (the body `floor`, if any) when the object touches them now."""
    if world.object is None:
        return []
    out = ["table"] if world.object_on_table() else []
    if floor is not None and world.client.getContactPoints(floor, world.object.id):
        out.append("floor")
    return out


class StepMonitor:
    """Observes a `SimWorld` with two arms, its table, a floor body and the object."""

    def __init__(
        self,
        world: SimWorld,
        arms: tuple[str, str],
        floor: int | None,
        *,
        horizon: float = DISTANCE_HORIZON,
        distance_every: int = 1,
    ) -> None:
        if distance_every < 1:
            raise ValueError("distance_every must be >= 1")
        self.world = world
        self.client = world.client
        self.a, self.b = (world.unit(n).arm for n in arms)
        self.floor = floor
        self.horizon = float(horizon)
        self.distance_every = int(distance_every)
        self._names = {
            arm.id: {**{i: n for n, i in arm.link_index.items()}, -1: "base"}
            for arm in (self.a, self.b)
        }
        self.phases: dict[str, PhaseStats] = {}
        self.current: PhaseStats = PhaseStats()
        self.airborne = False
        self._holder: str = ""
        self._X_GO_ref: np.ndarray | None = None
        self._count = 0

    # ------------------------------------------------------------------ control
    def begin(self, phase: str) -> PhaseStats:
        """Start accumulating into a fresh record for `phase` (the hold carries over)."""
        self.current = PhaseStats(holder=self._holder)
        self.phases[phase] = self.current
        return self.current

    def hold(self, arm: str | None) -> None:
        """`arm` holds the object from now on (None: nobody); its X_GO now is the reference."""
        self._holder = arm or ""
        self.current.holder = self._holder
        self._X_GO_ref = self._X_GO() if arm else None

    def object_in_hand(self) -> np.ndarray | None:
        """X_GO (4, 4) of the object in the holding arm's palm frame, or None."""
        return self._X_GO() if self._holder else None

    def _X_GO(self) -> np.ndarray:
        unit = self.world.unit(self._holder)
        return invert_pose(unit.arm.palm_pose()) @ self.world.object.pose()

    # ------------------------------------------------------------------ measurements
    def robot_distance(self, below: float = math.inf) -> float:
        """Minimum signed distance [m] between the two arms' collision shapes: inf when it is
        beyond the horizon, or beyond `below` [m] (the phase's minimum so far: only a
        nearer pair can lower it, and PyBullet measures no pair beyond the distance it is
        given, the dearest part of a step's monitoring when the arms are far apart)."""
        horizon = max(min(self.horizon, below), 0.0)  # touching pairs always
        points = self.client.getClosestPoints(self.a.id, self.b.id, horizon)
        return min((float(p[8]) for p in points), default=math.inf)

    def robot_contacts(self) -> list[tuple[str, str]]:
        """(link of arm a, link of arm b) of every contact point between the arms now."""
        na, nb = self._names[self.a.id], self._names[self.b.id]
        return [
            (na.get(p[3], str(p[3])), nb.get(p[4], str(p[4])))
            for p in self.client.getContactPoints(self.a.id, self.b.id)
        ]

    def support_contacts(self) -> list[str]:
        """ "table" and/or "floor" when the object touches them now."""
        return support_contacts(self.world, self.floor)

    def after_step(self) -> None:
        """Record the step that has just been simulated."""
        s = self.current
        s.steps += 1
        self._count += 1
        contacts = self.robot_contacts()
        if contacts:
            if not s.robot_contact_steps:
                s.first_robot_contact_time = self.world.time
            s.robot_contact_steps += 1
            s.robot_contact_points += len(contacts)
            for a, b in contacts:
                pair = f"{self.a.name}/{a} vs {self.b.name}/{b}"
                if pair not in s.robot_contact_links:
                    s.robot_contact_links.append(pair)
            s.min_robot_distance = min(s.min_robot_distance, 0.0)
        if self._count % self.distance_every == 0 or contacts:
            s.min_robot_distance = min(
                s.min_robot_distance, self.robot_distance(below=s.min_robot_distance)
            )
        if self.airborne:
            support = self.support_contacts()
            if support:
                if not s.support_contact_steps:
                    s.first_support_contact_time = self.world.time
                s.support_contact_steps += 1
                for name in support:
                    if name not in s.support_contacts:
                        s.support_contacts.append(name)
        if self._X_GO_ref is not None:
            X = self._X_GO()
            ref = self._X_GO_ref
            s.max_object_displacement = max(
                s.max_object_displacement, float(np.linalg.norm(X[:3, 3] - ref[:3, 3]))
            )
            c = (np.trace(ref[:3, :3].T @ X[:3, :3]) - 1.0) / 2.0
            s.max_object_rotation = max(s.max_object_rotation, float(np.arccos(np.clip(c, -1, 1))))
