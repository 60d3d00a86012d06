"""The Simplified Walking Model as a plant, thesis (2-39) with the jump (2-17).

Within a tick of length h the CoP reference and the push are constant, so the LIPM
``ẍ = ω²(x − z_ref) + F_x/M`` is integrated *exactly* (it is the LIPM about the shifted point
``z_ref − F_x/(Mω²)``): the plant reproduces the closed-form step-to-step map (2-19) to
round-off. Only the horizontal channel exists in the SWM: vertical and angular push components
are ignored (documented, not silently: :attr:`SwmPlant.ignored_channels`).
"""

from __future__ import annotations

import math

from pinwalk.errors import check_range
from pinwalk.params import WalkerParams
from pinwalk.plants.base import ZERO_WRENCH, InitialState, Measurement, Plant, Wrench

__all__ = ["SwmPlant"]


class SwmPlant(Plant):
    """SWM plant. Args: walker (g, h), mass_kg (only to turn push forces into accelerations)."""

    name = "swm"
    ignored_channels = ("fy", "tau")

    def __init__(self, walker: WalkerParams | None = None, mass_kg: float = 50.0,
                 dt: float = 1e-3) -> None:
        super().__init__(dt)
        self.walker = walker or WalkerParams()
        self.mass_kg = check_range("mass_kg", mass_kg, 0.0, 1e5, lo_open=True, unit="kg")
        self.omega = self.walker.omega
        self.x = 0.0
        self.xd = 0.0
        self._xdd = 0.0
        self._cop = 0.0

    def __repr__(self) -> str:
        return f"SwmPlant(g={self.walker.g:g}, h={self.walker.h:g}, mass_kg={self.mass_kg:g})"

    def reset(self, init: InitialState) -> None:
        self.x, self.xd = init.x0, init.xd0
        self._cop = init.z_stance
        self._xdd = self.omega**2 * (self.x - self._cop)
        self.fall_reason = None

    def measure(self) -> Measurement:
        return Measurement(x=self.x, xd=self.xd, xdd=self._xdd, y=self.walker.h, cop=self._cop)

    def advance(self, z_cop_ref: float, z_i: float, t_i: float, h: float,
                wrench: Wrench = ZERO_WRENCH, plan=None) -> None:
        w = self.omega
        pivot = z_cop_ref - wrench.fx / (self.mass_kg * w * w)
        s = self.x - pivot
        ch, sh = math.cosh(w * h), math.sinh(w * h)
        self.x = pivot + s * ch + self.xd * sh / w
        self.xd = s * w * sh + self.xd * ch
        self._xdd = w * w * (self.x - pivot)
        self._cop = z_cop_ref
