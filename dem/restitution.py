"""Restitution coefficient -> damping ratio of the damped Hertz contact, exactly.

The damped Hertz contact m δ'' = -K δ^{3/2} - c δ^{1/4} δ' (the Hertz-Mindlin damping of
contact.py, with c ∝ sqrt(5/6) β) is self-similar: scaled by the impact speed it becomes
s'' = -s^{3/2} - C s^{1/4} s' with C = sqrt(5) |β|, so its restitution depends on C only.  The
linear-spring relation β = ln e / sqrt(ln² e + π²) (EDEM, LIGGGHTS) does not give back e for this
model once the normal force is clamped at zero: e = 0.1 comes out as 0.253, e = 0.5 as 0.550.
``damping_beta`` solves the clamped model instead and returns the β that gives exactly e.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit


@njit(cache=True)
def _acc(s, w, C):
    if s <= 0.0:
        return 0.0
    f = -s**1.5 - C * s**0.25 * w
    return min(f, 0.0)


@njit(cache=True)
def _restitution_of(C, steps=40000):
    """Realised restitution of s'' = -s^{3/2} - C s^{1/4} s', s(0) = 0, s'(0) = 1, with the
    total force clamped >= 0 (the force never pulls); RK4, converged to about 1e-9."""
    if C == 0.0:
        return 1.0
    h = 3.2145 / steps  # the undamped dimensionless contact time is 3.2145
    s, w = 0.0, 1.0
    for _ in range(100 * steps):
        k1s, k1w = w, _acc(s, w, C)
        k2s, k2w = w + 0.5 * h * k1w, _acc(s + 0.5 * h * k1s, w + 0.5 * h * k1w, C)
        k3s, k3w = w + 0.5 * h * k2w, _acc(s + 0.5 * h * k2s, w + 0.5 * h * k2w, C)
        k4s, k4w = w + h * k3w, _acc(s + h * k3s, w + h * k3w, C)
        s_new = s + h / 6 * (k1s + 2 * k2s + 2 * k3s + k4s)
        w_new = w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
        if s_new <= 0.0:
            return -w_new
        s, w = s_new, w_new
        if w < 0.0 and _acc(s, w, C) == 0.0:  # clamped: free flight out of the contact
            return -w
    return np.nan


@functools.lru_cache(maxsize=None)
def damping_beta(e: float) -> float:
    """β (<= 0) for which the clamped Hertz contact above rebounds with restitution ``e``."""
    if e >= 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while _restitution_of(hi) > e:
        hi *= 2.0
    for _ in range(60):  # bisection on the monotone e(C)
        mid = 0.5 * (lo + hi)
        if _restitution_of(mid) > e:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10 * hi:
            break
    return -0.5 * (lo + hi) / math.sqrt(5.0)
