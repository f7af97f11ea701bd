"""The rim margin of a grasp's pad contacts, for the executive (`receiver_rim_margin`).

The measure lives in the core (`handoff_core.contact_margin`), where the receiver search
uses it too (`ReceiverParams.min_rim_margin`); this module re-exports it.
"""

from handoff_core.contact_margin import RADII, RAYS, SAFE_MARGIN, TOUCH, rim_margin

__all__ = ["RADII", "RAYS", "SAFE_MARGIN", "TOUCH", "rim_margin"]
