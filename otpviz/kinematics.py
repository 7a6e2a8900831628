"""Time series of points: sliding windows of ``(t, x, y, z)`` samples (s, m) and their
least-squares velocity, shared by the body tracker and the predictors."""

from __future__ import annotations

from collections import deque
from operator import mul

import numpy as np


def push_window(history: deque, item: tuple, span_s: float) -> None:
    """Append ``(t, ...)`` and drop what is older than ``span_s`` before it."""
    history.append(item)
    while history[0][0] < item[0] - span_s:
        history.popleft()


def least_squares_velocity(samples) -> np.ndarray:
    """Slope (m/s) of the least-squares line through ``samples``, a sequence of
    ``(t, x, y, z)`` tuples (s, m). Plain floats: this runs on every frame of every config."""
    n = len(samples)
    if n < 2:
        return np.zeros(3)
    ts, xs, ys, zs = zip(*samples)
    t_mean = sum(ts) / n
    dts = [t - t_mean for t in ts]
    denom = sum(map(mul, dts, dts))
    if denom <= 0.0:
        return np.zeros(3)
    # sum(dt) == 0, so the position means drop out of the slope
    return np.array([sum(map(mul, dts, xs)) / denom, sum(map(mul, dts, ys)) / denom, sum(map(mul, dts, zs)) / denom])


def limit_speed(previous_m: np.ndarray, target_m: np.ndarray, dt_s: float, max_speed_mps: float) -> np.ndarray:
    """``target_m``, or the point ``max_speed_mps * dt_s`` from ``previous_m`` towards it if it is
    farther than that: a point that may not move faster than ``max_speed_mps``."""
    step = target_m - previous_m
    reach = max_speed_mps * max(dt_s, 0.0)
    dist = float(np.linalg.norm(step))
    return target_m.copy() if dist <= reach else previous_m + step * (reach / dist)
