"""The ``diagnostics`` of a user controller that has none: computed from what it is fed.

A controller of the protocol (``blocks.controller_protocol``) need not output
``diagnostics`` or ``adaptive_state``; every run logs both, so the diagram then adds this
system beside it: inputs ``state`` [q; q̇] (4) and ``reference`` [q_r*; q̇_r*; q̈_r*] (6), the
controller's own inputs; outputs ``diagnostics`` (``tracking_diagnostics``: z1, ż1, V1 (32),
‖z1‖/k_d, zeros for what only the BLF controller has) and an empty ``adaptive_state``.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_exo.blocks.controller_config import DIAGNOSTICS
from drake_exo.blocks.controller_protocol import Measured, tracking_diagnostics

__all__ = ["TrackingDiagnostics"]

_N = 2


class TrackingDiagnostics(LeafSystem):
    """[q; q̇], [q_r*; q̇_r*; q̈_r*] → ``diagnostics`` (layout ``DIAGNOSTICS``), and an empty
    ``adaptive_state``; ``k_d`` [rad] is the barrier of (32)."""

    def __init__(self, k_d: float):
        LeafSystem.__init__(self)
        self.k_d = float(k_d)
        self._state = self.DeclareVectorInputPort("state", 2 * _N)
        self._reference = self.DeclareVectorInputPort("reference", 3 * _N)
        self.DeclareVectorOutputPort(
            "diagnostics", len(DIAGNOSTICS), self._calc,
            prerequisites_of_calc={self._state.ticket(), self._reference.ticket()})
        empty = BasicVector(np.zeros(0))
        self.DeclareVectorOutputPort("adaptive_state", 0,
                                     lambda context, output: output.SetFrom(empty),
                                     prerequisites_of_calc={self.nothing_ticket()})

    def _calc(self, context, output) -> None:
        y, r = self._state.Eval(context), self._reference.Eval(context)
        m = Measured(y[:_N], y[_N:], r[:_N], r[_N:2 * _N], r[2 * _N:], np.zeros(_N))
        output.SetFromVector(tracking_diagnostics(m, self.k_d))
