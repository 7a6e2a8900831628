"""The minimum-jerk reach model (Flash & Hogan) and its inversion (paper Eq. 2), plus the
blending weights of Eq. 3. Pure functions: positions in meters (any fixed frame), times in seconds.
"""

from __future__ import annotations

import numpy as np


def minjerk_progress(s: float) -> float:
    """Fraction of the distance covered at normalized time ``s`` in [0, 1]:
    ``10 s^3 - 15 s^4 + 6 s^5`` (0 at s=0, 1 at s=1, speed peak at s=0.5)."""
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def minjerk_position(t: float, t0: float, tf: float, x0: np.ndarray, xf: np.ndarray) -> np.ndarray:
    """Position at time ``t`` (s) of a minimum-jerk reach from ``x0`` at ``t0`` to ``xf`` at ``tf``."""
    s = min(max((t - t0) / (tf - t0), 0.0), 1.0)
    return x0 + (xf - x0) * minjerk_progress(s)


def minjerk_speed_profile(t: float, t0: float, tf: float, distance_m: float) -> float:
    """Speed (m/s) at time ``t`` of a minimum-jerk reach of ``distance_m`` from ``t0`` to ``tf``."""
    duration = tf - t0
    s = min(max((t - t0) / duration, 0.0), 1.0)
    return distance_m / duration * 30.0 * s * s * (1.0 - s) ** 2


def invert_minjerk(
    x_c: np.ndarray, x0: np.ndarray, t_c: float, t0: float, tf: float
) -> np.ndarray | None:
    """Dynamic OTP by Eq. 2: the end point ``x_f`` of the minimum-jerk reach that started at
    rest at ``x0`` at ``t0``, ends at ``tf`` and passes through ``x_c`` at ``t_c``.

    ``s = (t_c - t0)/(tf - t0)`` is clipped to 1 (past the expected end the model says the hand
    has arrived, so x_f = x_c). Returns None at s <= 0, where the model says nothing.
    """
    s = min((t_c - t0) / (tf - t0), 1.0)
    if s <= 0.0:
        return None
    return (x_c - x0) / minjerk_progress(s) + x0


def weight_linear(t_c: float, t_s: float, tf: float) -> float:
    """Eq. 3, linear: share of the movement since the dynamic OTP became usable, clipped to [0, 1]."""
    if tf <= t_s:
        return 1.0
    return min(max((t_c - t_s) / (tf - t_s), 0.0), 1.0)


def weight_quadratic(t_c: float, t_s: float, tf: float) -> float:
    """Eq. 3, quadratic: ``0.2 w + 0.8 w^2`` with w the linear weight (through (0,0) and (1,1))."""
    w = weight_linear(t_c, t_s, tf)
    return 0.2 * w + 0.8 * w * w


def integrate(weight: float, dynamic: np.ndarray, static: np.ndarray) -> np.ndarray:
    """Eq. 4: ``W * dynamic + (1 - W) * static``."""
    return weight * dynamic + (1.0 - weight) * static
