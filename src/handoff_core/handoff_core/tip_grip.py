"""Under-actuated fingers that touch the object with their tips alone.

An under-actuated finger (`gripper_description.Underactuation.adaptive`, the KG-3's) is
driven at its proximal joint; its distal joint follows through a spring and is stopped
only by a contact. Touching the object with its distal phalanx alone, such a finger is in
equilibrium for few contact locations: the motor goes on closing the proximal joint, the
contact force back-drives the distal joint towards its limit, and the straightened
finger sweeps its tip along the object, which rolls or is squeezed out of the hand (the
"ejection" of under-actuated fingers, Birglen, Laliberte and Gosselin, *Underactuated
Robotic Hands*, 2008). The GWS of §3.2.3 takes the contacts where the closing stopped
and does not see it; the physics does (thesis §5.4.1: the under-actuated grasps "slide to
a stable position, dissimilar from the planned one").

`tip_only_fingers` names the fingers of a closed grasp that are under-actuated and touch
the object only with links beyond their proximal phalanx; `TipGripCheck` refuses a grasp
with more of them than allowed (TIP_GRIP). From the gripper description alone (its
under-actuation table and joint tree), for any gripper: a rigid or one-joint finger
never counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from handoff_core.grasp_search import Rejection
from handoff_core.gripper import GripperModel
from handoff_core.results import Contact, GraspResult, RejectionCode


def proximal_links(gripper: GripperModel) -> dict[str, str]:
    """Finger name -> the link its proximal joint moves, for the under-actuated fingers."""
    ua = gripper.underactuation
    out: dict[str, str] = {}
    for f, proximal in enumerate(ua.proximal):
        if not ua.adaptive[f]:
            continue
        name = gripper.joint_names[proximal]
        joint = next(j for j in gripper.joints if j.name == name)
        for finger in gripper.fingers:
            if joint.child in finger.link_names:
                out[finger.name] = joint.child
    return out


def tip_only_fingers(gripper: GripperModel, contacts: Sequence[Contact]) -> list[str]:
    """The under-actuated fingers (names, in description order) that touch the object and
    touch it only with links beyond their proximal phalanx (`contacts`: a closed grasp's)."""
    touching = {c.link for c in contacts}
    proximal = proximal_links(gripper)
    out = []
    for finger in gripper.fingers:
        if finger.name not in proximal:
            continue
        links = touching.intersection(finger.link_names)
        if links and proximal[finger.name] not in links:
            out.append(finger.name)
    return out


@dataclass
class TipGripCheck:
    """A `grasp_search.Check` refusing closed grasps in which more than `max_fingers`
    under-actuated fingers touch the object with their tips alone (`tip_only_fingers`),
    TIP_GRIP; `rejected` counts them. `max_fingers` at or above the finger count turns it
    off."""

    gripper: GripperModel
    max_fingers: int
    rejected: int = 0

    @property
    def active(self) -> bool:
        return self.max_fingers < len(proximal_links(self.gripper))

    def __call__(self, _i: int, grasp: GraspResult, _depth: float) -> Rejection | None:
        tips = tip_only_fingers(self.gripper, grasp.contacts)
        if len(tips) <= self.max_fingers:
            return None
        self.rejected += 1
        return Rejection(
            RejectionCode.TIP_GRIP,
            f"{len(tips)} under-actuated fingers ({', '.join(tips)}) touch with their tips "
            f"alone, more than max_tip_fingers {self.max_fingers}: they straighten and "
            "squeeze the object out as the motor closes on",
        )
