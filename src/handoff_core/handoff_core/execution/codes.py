"""Phases of a handoff (thesis §1) and the one failure code each executed handoff ends with.

The thesis' raters judged a failed pair by one of four reasons (§5.3.3): invalid hander
grasp, invalid receiver grasp, collision on the receiver's approach, collision on the
hander's retreat. An executed handoff can also fail because no motion exists (no IK or
no path for any candidate), because the object falls between the hands, or at the place.
`HandoffFailure` holds all of them; code decides on these values, never on a text.
"""

from __future__ import annotations

import enum


class Phase(enum.Enum):
    """The five steps of a handoff (thesis §1), in execution order."""

    HANDER_GRASP = "hander_grasp"
    CARRY = "carry"
    RECEIVER_GRASP = "receiver_grasp"
    RELEASE_RETREAT = "release_retreat"
    PLACE = "place"


PHASES: tuple[Phase, ...] = tuple(Phase)


class HandoffFailure(enum.IntEnum):
    """Why an executed handoff failed (NONE: it succeeded).

    HANDER_GRASP_FAILED: the object was not lifted off the table, or not held during
    the carry. RECEIVER_GRASP_FAILED: the receiver does not hold the object once the
    hander lets go. RECEIVER_APPROACH_COLLISION: the receiver's approach or closing
    touched the hander (or no receiver grasp could be approached without it).
    HANDER_RETREAT_COLLISION: the hander's release or retreat touched the receiver.
    NO_HANDER_MOTION / NO_RECEIVER_MOTION: no IK solution or no collision-free path for
    any candidate of that arm. OBJECT_DROPPED: the object touched the table or the floor
    between lift-off and placing (other than by a failed grasp). PLACE_FAILED: the object
    did not end at the final pose.
    """

    NONE = 0
    HANDER_GRASP_FAILED = 1
    RECEIVER_GRASP_FAILED = 2
    RECEIVER_APPROACH_COLLISION = 3
    HANDER_RETREAT_COLLISION = 4
    NO_HANDER_MOTION = 5
    NO_RECEIVER_MOTION = 6
    OBJECT_DROPPED = 7
    PLACE_FAILED = 8


HANDER, RECEIVER = "hander", "receiver"
"""The scene arms the executive drives: the one that picks the object and hands it over,
and the one that takes it and places it."""


class PhaseFailedError(Exception):
    """Ends the handoff in the current phase with a code, a text and numbers."""

    def __init__(self, code: HandoffFailure, message: str, **numbers: float) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.numbers = numbers
