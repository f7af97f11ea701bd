"""Result types: rejection codes mirrored by the messages, JSON of rejected candidates."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from handoff_core.gws import GwsParams
from handoff_core.ranking import rank_handoff
from handoff_core.results import (
    GraspResult,
    HandoffPlan,
    ReceiverEvaluation,
    RejectionCode,
    rejection_summary,
)

MSG = Path(__file__).resolve().parents[2] / "handoff_msgs" / "msg" / "RejectionCode.msg"


def msg_constants() -> dict[str, int]:
    """`uint8 NAME=value` lines of the message definition."""
    pattern = re.compile(r"^uint8\s+([A-Z_][A-Z0-9_]*)\s*=\s*(\d+)", re.MULTILINE)
    return {name: int(value) for name, value in pattern.findall(MSG.read_text())}


def test_message_constants_are_the_enum_one_to_one():
    assert msg_constants() == {code.name: int(code) for code in RejectionCode}


def test_generated_message_class_has_the_enum_values():
    msg = pytest.importorskip("handoff_msgs.msg")
    for code in RejectionCode:
        assert getattr(msg.RejectionCode, code.name) == int(code)


def grasp(cost: float) -> GraspResult:
    return GraspResult("kg3", np.eye(4), np.zeros(2), ["j"], np.zeros(1), cost=cost)


def test_rejected_candidates_keep_code_and_text_in_json():
    ok, bad = grasp(1.0), grasp(2.0)
    bad.reject(RejectionCode.NO_IK, "no IK solution")
    assert bad.rejected and not ok.rejected
    assert "rejection_code" not in ok.to_dict()
    doc = bad.to_dict()
    assert doc["rejection_code"] == "NO_IK" and doc["rejection_reason"] == "no IK solution"
    other = grasp(3.0)
    other.reject(RejectionCode.NO_FORCE_CLOSURE, "no force closure after closing (1 contacts)")
    twice = grasp(4.0)
    twice.reject(RejectionCode.NO_IK, "no IK solution")
    plan = HandoffPlan("cube", [], False, {}, {}, rejected=[bad, other, twice])
    assert plan.to_dict()["rejected"][1] == {
        "cost": 3.0,
        "rejection_code": "NO_FORCE_CLOSURE",
        "reason": "no force closure after closing (1 contacts)",
    }
    assert rejection_summary(plan.rejected) == "2 NO_IK, 1 NO_FORCE_CLOSURE"
    assert rejection_summary([]) == ""


def test_ranked_grasp_json_has_Q_terms_and_rejected_receivers():
    hander = grasp(1.0)
    hander.epsilon, hander.volume = 0.1, 0.01
    dropped = grasp(5.0)
    dropped.reject(RejectionCode.COLLISION_WITH_HANDER, "collision with the hander gripper")
    gws = GwsParams(mu=0.5, cone_edges=8)
    found = ReceiverEvaluation([], -1.0, [dropped], {}, gws, 3)
    none = ReceiverEvaluation(
        [], -1.0, [], {}, gws, 3, rejection_code=RejectionCode.NO_CANDIDATE, reason="no room"
    )
    ranked = rank_handoff([hander, hander], [found, none], gws)
    doc = ranked[0].to_dict(with_pairs=True)
    assert doc["Q_p"] == pytest.approx((doc["Q_r"] + doc["q_h"]) / 2)
    assert doc["rejected_receivers"] == [
        {"cost": 5.0, "rejection_code": "COLLISION_WITH_HANDER", "reason": dropped.rejection_reason}
    ]
    assert "receivers_rejection_code" not in doc
    last = ranked[1].to_dict(with_pairs=True)
    assert last["receivers_rejection_code"] == "NO_CANDIDATE"
    assert last["receivers_rejection_reason"] == "no room"
