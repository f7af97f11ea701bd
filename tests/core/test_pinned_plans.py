"""Refactors never change results: the same seeds give the same ranked plans.

The figures were recorded from the planner before the architecture refactor (issue 8)
with Algorithm 1 at a small n; any change to them must be a deliberate change of the
method, made together with this file.
"""

from __future__ import annotations

import numpy as np
import pytest

from handoff_core.algorithm1 import plan_handoff
from handoff_core.hander_planner import HanderParams, HanderPlanner
from handoff_core.objects import load_object
from handoff_core.receiver_planner import ReceiverParams, ReceiverPlanner
from handoff_core.scene import DEFAULT_SCENE, load_scene
from handoff_core.transforms import invert_pose

# object -> per rank: (hander cost, q_h, Q_r, Q_p, p_OG [m], receiver costs best first)
PINNED = {
    # issue 14 (K honoured): at n_h = 3000 the first run gave 2 of K_h = 4; two
    # restarts supply the other 2, which re-ranks the hander grasps (and so the seeds
    # of their receivers, seed + rank index)
    "cube": [
        (41.12682985267345, 0.10398982793249999, -0.44778402941836254, -0.17189710074293127,
         [-0.102631, -0.001679, 0.022686],
         [14.101645837351, 12.14395275608304]),
        (30.869930233732127, 0.0808991699847082, -0.7500525179908073, -0.3345766740030496,
         [-0.015304, 0.010262, 0.090569],
         [14.283543679569425, 12.982545125148842]),
        (26.177807369888065, 0.08189387266753213, -0.898260077941273, -0.40818310263687047,
         [0.023122, 0.008801, 0.085548],
         [22.276137563983777, 22.94704636467739]),
    ],
    "small_cylinder": [
        (11.30114286476558, 0.2174365161575662, -0.8092815086245263, -0.29592249623348005,
         [-0.019152, -0.011369, 0.072205],
         [10.236419250549094, 8.814726883808568, 3.0688415262075366]),
        (5.48664739512067, 0.3886472615759372, -0.9892205994892763, -0.30028666895666956,
         [-0.007413, -0.026432, 0.0639],
         [11.589478956947737]),
        (11.627715673907144, 0.23114931433334462, -1.0, -0.3844253428333277,
         [-0.025664, -0.003058, 0.069887],
         []),
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def planners():
    scene = load_scene(DEFAULT_SCENE)
    return scene, HanderPlanner.from_scene(scene, "hander"), ReceiverPlanner.from_scene(scene)


@pytest.mark.parametrize("name", sorted(PINNED))
def test_same_seed_gives_the_pinned_top_3(planners, name):
    scene, hander, receiver = planners
    obj = load_object(name)
    X_BO = invert_pose(scene.arm("hander").X_WB) @ scene.object_pose_on_table(obj.vertices)
    plan = plan_handoff(
        hander,
        receiver,
        obj,
        X_BO,
        HanderParams(n_iterations=3000, k=4, seed=3),
        ReceiverParams(n_iterations=2000, k=3, seed=3, target_angle=scene.target_angle()),
    )
    got = plan.grasps[:3]
    assert len(got) == len(PINNED[name])
    for ranked, (cost, q_h, Q_r, Q_p, p_OG, receiver_costs) in zip(got, PINNED[name], strict=True):
        assert ranked.hander.cost == pytest.approx(cost, rel=1e-9)
        assert ranked.q_h == pytest.approx(q_h, rel=1e-9, abs=1e-12)
        assert ranked.Q_r == pytest.approx(Q_r, rel=1e-9, abs=1e-12)
        assert ranked.Q_p == pytest.approx(Q_p, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(ranked.hander.X_OG[:3, 3], p_OG, atol=1e-6)
        assert [r.receiver.cost for r in ranked.receivers] == pytest.approx(
            receiver_costs, rel=1e-9
        )
