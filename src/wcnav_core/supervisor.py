"""The supervisor: FLC <-> DVZ hysteresis and the latched fault.

The limits, the roll-forward checks and the command sent last belong to the safety gate
(``control/gate.py``), the one door to the wheels.
"""

from __future__ import annotations

import math

from .config import Params
from .types import Mode


def select_mode(mode: Mode, intrusion: float, i_flc_to_dvz: float, i_dvz_to_flc: float) -> Mode:
    """The paper's switching with hysteresis: DVZ takes over when I > I_FLCtoDVZ, the FLC returns
    when I < I_DVZtoFLC. STOP is left the same way as DVZ (a STOP came from the avoidance side).
    A non-finite intrusion counts as an obstacle (DVZ)."""
    if not math.isfinite(intrusion):
        return Mode.DVZ
    if mode == Mode.FLC:
        return Mode.DVZ if intrusion > i_flc_to_dvz else Mode.FLC
    return Mode.FLC if intrusion < i_dvz_to_flc else Mode.DVZ


class Supervisor:
    """Mode hysteresis and the latched fault."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.mode = Mode.FLC
        self.fault_reason = ""

    def fault(self, reason: str) -> None:
        """Latch a fault: every command is a stop until :meth:`rearm`."""
        if not self.fault_reason:
            self.fault_reason = reason or "fault"

    def rearm(self) -> None:
        self.fault_reason = ""
        self.mode = Mode.FLC

    @property
    def faulted(self) -> bool:
        return bool(self.fault_reason)

    def update_mode(self, intrusion: float) -> Mode:
        dv = self.params.dvz
        base = Mode.DVZ if self.mode == Mode.STOP else self.mode
        self.mode = select_mode(base, intrusion, dv.i_flc_to_dvz, dv.i_dvz_to_flc)
        return self.mode
