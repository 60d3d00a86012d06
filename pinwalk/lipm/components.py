"""Principal Equation of walking and the convergent/divergent components p, q.

Thesis Section 2-1 and 2-3. All functions broadcast over numpy arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["principal_equation_cop", "principal_equation_cop_momentum", "to_pq", "from_pq",
           "T_MATRIX", "T_INV"]


def principal_equation_cop(x: ArrayLike, y: ArrayLike, xdd: ArrayLike, ydd: ArrayLike,
                           Hdot_over_M: ArrayLike, g: float = 9.8) -> np.ndarray:
    """CoP of the ground reaction, the Principal Equation of walking, thesis (2-3).

    ``z = x + (Ḣ/M − y ẍ) / (g + ÿ)``, thesis axes (X forward, Y up, H counter-clockwise
    positive). Valid while ``g + ÿ > 0`` (unilateral contact).

    Args:
        x, y: CoM position [m] (y = height).
        xdd, ydd: CoM acceleration [m/s²].
        Hdot_over_M: rate of angular momentum about the CoM divided by the mass [m²/s²].
        g: gravity [m/s²].
    Returns:
        z: horizontal CoP [m].
    """
    x, y, xdd, ydd, hm = (np.asarray(a, dtype=float) for a in (x, y, xdd, ydd, Hdot_over_M))
    return x + (hm - y * xdd) / (g + ydd)


def principal_equation_cop_momentum(x: ArrayLike, y: ArrayLike, Ldot_x: ArrayLike,
                                    Ldot_y: ArrayLike, Hdot: ArrayLike, M: float,
                                    g: float = 9.8) -> np.ndarray:
    """CoP from momentum rates, thesis (2-2): ``z = x + (Ḣ − y L̇_X)/(M g + L̇_Y)``.

    Args:
        x, y: CoM position [m]; Ldot_x, Ldot_y: linear momentum rate [N];
        Hdot: angular momentum rate about the CoM, counter-clockwise positive [N·m];
        M: total mass [kg]; g: gravity [m/s²].
    """
    x, y, lx, ly, hd = (np.asarray(a, dtype=float) for a in (x, y, Ldot_x, Ldot_y, Hdot))
    return x + (hd - y * lx) / (M * g + ly)


def T_MATRIX(omega: float) -> np.ndarray:
    """The diagonalising transform T of (2-10): [p; q] = T [s; ṡ]."""
    return np.array([[1.0, -1.0 / omega], [1.0, 1.0 / omega]])


def T_INV(omega: float) -> np.ndarray:
    """Inverse transform T⁻¹ of (2-10): [s; ṡ] = T⁻¹ [p; q]."""
    return np.array([[0.5, 0.5], [-0.5 * omega, 0.5 * omega]])


def to_pq(s: ArrayLike, sd: ArrayLike, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Convergent and divergent components, thesis (2-10)/(2-15).

    ``p = s − ṡ/ω``, ``q = s + ṡ/ω`` with ``s = x − z_i`` the CoM offset from the stance-foot
    centre [m] and ``ṡ = ẋ`` [m/s]. ``q + z_i`` is the instantaneous capture point (DCM).
    """
    s = np.asarray(s, dtype=float)
    sd = np.asarray(sd, dtype=float)
    return s - sd / omega, s + sd / omega


def from_pq(p: ArrayLike, q: ArrayLike, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`to_pq`, thesis (2-15): ``s = (p + q)/2``, ``ṡ = ω (q − p)/2``."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    return 0.5 * (p + q), 0.5 * omega * (q - p)
