"""Getting out of a walker's way (control/evade.py): escapes are proposed only when standing still is where a
walker will be, and each one keeps the safety margin over its whole horizon."""

from __future__ import annotations

import numpy as np

from wcnav_core.config import Params
from wcnav_core.control.evade import evade_proposals, threatened
from wcnav_core.control.gate import MovingObstacle, mover_clearances

P = Params()


def _walker(x: float, y: float, vx: float, vy: float, r: float = 0.25) -> MovingObstacle:
    a = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    return MovingObstacle(np.column_stack([x + r * np.cos(a), y + r * np.sin(a)]), (vx, vy))


def test_no_walker_or_one_walking_away_gives_no_escape():
    assert evade_proposals((), P) == ()
    away = _walker(2.5, 0.0, 0.5, 0.0)
    assert threatened((away,), P) >= P.supervisor.safety_margin
    assert evade_proposals((away,), P) == ()


def test_a_walker_crossing_onto_the_standing_chair_gets_escapes_that_keep_the_margin():
    # from the left, 1.5 m off the axis, walking across 1.5 m ahead of the axle (over the front) at 0.4 m/s
    crossing = _walker(1.5, 1.5, 0.0, -0.4)
    assert threatened((crossing,), P) < P.supervisor.safety_margin
    escapes = evade_proposals((crossing,), P)
    assert escapes, "no escape from a walker crossing onto the chair"
    spv = P.supervisor
    for q in escapes:
        assert q.source == "evade"
        moving, _ = mover_clearances(q.v, q.w, (crossing,), P.wheelchair, 1.0, spv.track_uncertainty,
                                     spv.track_standing_s)
        assert float(moving.min()) >= spv.safety_margin
    # best first
    rooms = [float(mover_clearances(q.v, q.w, (crossing,), P.wheelchair, 1.0, spv.track_uncertainty,
                                    spv.track_standing_s)[0].min()) for q in escapes]
    assert rooms == sorted(rooms, reverse=True)


def test_no_escape_is_proposed_that_still_ends_in_the_walkers_way():
    """A walker coming head-on at the chair's front, or across its axle: no motion of the escape horizon gets
    the chair clear, so none is proposed (a walker can step round a chair standing still, not one that keeps
    moving about in front of them); the gate then keeps the chair standing."""
    for walker in (_walker(2.0, 0.0, -0.5, 0.0), _walker(0.3, 1.2, 0.0, -0.5)):
        assert threatened((walker,), P) < P.supervisor.safety_margin
        assert evade_proposals((walker,), P) == ()
