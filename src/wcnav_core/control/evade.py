"""Getting out of a walker's way: proposals for when standing still is where a walker will be.

The gate lets a chair stand still while a walker comes at it (a walker who walks into a standing chair is not
the chair's doing), and lets through any motion that leaves more room than standing would. Nobody proposed such
a motion: a chair stopped in a crossing or head-on walker's way stood there and was walked into. These
proposals are the motions that would leave the most room over the next seconds; the gate judges them like any
other (obstacles, known floor, the walkers themselves), so an escape over unseen floor or into a box is never sent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..config import Params
from ..types import Mode
from .gate import MovingObstacle, Proposal, mover_clearances

#: (V [m/s], w [rad/s]) escape motions, tried for their room: aside forwards, straight on, back, turns on the spot
_FORWARD_W = (-0.6, -0.3, 0.0, 0.3, 0.6)
_HOLD_S = 1.0  # [s] an escape is judged held this long, then braked: stepping aside takes a second, not a tick
_GAIN_M = 0.05  # [m] an escape must leave at least this much more room than standing still


def threatened(movers: Sequence[MovingObstacle], params: Params) -> float:
    """The least room [m] a walker leaves the chair standing still over the escape horizon (inf: no walker)."""
    if not movers:
        return math.inf
    spv, wc = params.supervisor, params.wheelchair
    _, standing = mover_clearances(0.0, 0.0, movers, wc, _HOLD_S, spv.track_uncertainty, spv.track_standing_s)
    return float(standing.min())


def evade_proposals(movers: Sequence[MovingObstacle], params: Params, limit: int = 3) -> tuple[Proposal, ...]:
    """Escapes, best first, when a walker is predicted within the safety margin of the chair standing still;
    none otherwise. Each keeps the margin, and more room than standing, over the whole horizon (the escape held
    for a second, braked, then standing for ``supervisor.track_standing_s``)."""
    spv, wc = params.supervisor, params.wheelchair
    room_standing = threatened(movers, params)
    if room_standing >= spv.safety_margin:
        return ()
    v_fwd, v_back = spv.creep_speed * 2.0, -spv.creep_speed
    options = [(v_fwd, w) for w in _FORWARD_W] + [(v_back, 0.0), (0.0, spv.turn_rate), (0.0, -spv.turn_rate)]
    scored = []
    for v, w in options:
        moving, _ = mover_clearances(v, w, movers, wc, _HOLD_S, spv.track_uncertainty, spv.track_standing_s)
        room = float(np.min(moving))
        # only a way clear out of it: a half escape that still ends in the walker's way moves the chair about
        # in front of somebody, who can step round a chair standing still but not one that keeps moving
        if room >= max(spv.safety_margin, room_standing + _GAIN_M):
            scored.append((room, v, w))
    scored.sort(key=lambda r: -r[0])
    return tuple(Proposal(v, w, f"out of a walker's way ({room:+.2f} m of room)", Mode.DVZ, "evade")
                 for room, v, w in scored[:limit])
