"""The lumped chain as the plant of the closed loop: an identified chain of two or three masses
(:class:`~panto_casadi.catenary.pantographs.ChainPantograph`, the chain's own scheme with its
dry friction on the lowest mass) with an actuator, behind the catenary's one coupling
interface.

``actuator_force`` [N, up] is held over the next step (set it before that step's trials; 0
gives the unactuated :class:`ChainPantograph` bit for bit): on the lowest mass (``location=
"frame"``, where the chain's uplift acts) or between the panhead and the mass below it
(``"panhead"``: up on mass 0, down on mass 1). ``frame_displacement`` is what the controller
measures, the lowest mass from its static position.
"""

from __future__ import annotations

import casadi as ca

from ..catenary.pantographs import ChainPantograph
from ..models.chain import Chain
from . import model as mdl


class ActuatedChainPantograph(ChainPantograph):
    """:class:`ChainPantograph` with an actuator (module docstring)."""

    def __init__(self, chain: Chain, static_force: float, location: str = "frame"):
        self.actuator_force = 0.0
        self.location = location
        self._gam_sub = {}
        super().__init__(chain, static_force)

    def compiled_trial(self, dt: float) -> None:
        """None: the actuator force is set between steps, so this one runs in the Python
        loop."""
        return None

    def trial(self, contact_force: float, dt: float) -> float:
        a = self.actuator_force
        if self.location == "frame" or a == 0.0:
            # the unactuated step with the force on the lowest mass (added to the uplift)
            F_up = self._F_up
            self._F_up = F_up + (a if self.location == "frame" else 0.0)
            try:
                return super().trial(contact_force, dt)
            finally:
                self._F_up = F_up
        if dt != self._dt:
            super().trial(contact_force, dt)  # sets the transition of this dt
        if dt not in self._gam_sub:
            self._gam_sub[dt] = mdl.sub_column(self.chain, dt)
        F = 0.5 * (self._F_prev + contact_force)
        self._next = mdl.chain_prediction(self.chain, self.x, self._F_up, F - a, -a, self._Phi,
                                          self._Gam, self._gam_sub[dt], self.chain.F_c, dt)
        self._next = ca.DM(self._next)
        self._F_last = float(contact_force)
        return float(self._next[0]) - self._q0_static

    @property
    def frame_displacement(self) -> float:
        """The lowest mass from its static position [m]."""
        return float(self.x[self.n - 1])
