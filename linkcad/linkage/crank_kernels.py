"""Compiled crank-partner contact (numba).

:func:`linkcad.linkage.cranks.partner_limit` asks, for every sample an optimiser
scores, where each unit's lower crank first meets its partner's far arm; the
answer is in closed form per unit (the bars turn rigidly about their hinge, paper
3.1), but its numpy (:func:`linkcad.linkage.cranks.partner_thetas_reference`)
costs a few hundred microseconds a sample in array set-up. This is the same
formula in one loop, held equal to it by the tests.
"""

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _wrap(x):
    """x in (-pi, pi], as ``np.angle(np.exp(1j x))``."""
    return np.arctan2(np.sin(x), np.cos(x))


@njit(cache=True, inline="always")
def _arms(p, n, L, v, center, bar_ends, bar_hinge, normal, b, k, ub, uf, alpha):
    """Signed angle (rad, about ``normal``) from bar b's arm at end k to bar ub's at end
    uf, about b's hinge at alpha, and the two arms' lengths (mm)."""
    s = np.sqrt(max(1.0 - alpha * alpha, 0.0))
    h = bar_hinge[b]
    t0, s0 = bar_ends[b, k, 0], bar_ends[b, k, 1]
    t1, s1 = bar_ends[ub, uf, 0], bar_ends[ub, uf, 1]
    P, Q = np.empty(3), np.empty(3)
    for d in range(3):
        hd = center[d] + alpha * (v[h, d] - center[d])
        P[d] = center[d] + alpha * (p[t0, d] - center[d]) + s * (s0 * L[t0] * n[t0, d]) - hd
        Q[d] = center[d] + alpha * (p[t1, d] - center[d]) + s * (s1 * L[t1] * n[t1, d]) - hd
    cx = P[1] * Q[2] - P[2] * Q[1]
    cy = P[2] * Q[0] - P[0] * Q[2]
    cz = P[0] * Q[1] - P[1] * Q[0]
    y = cx * normal[0] + cy * normal[1] + cz * normal[2]
    x = P[0] * Q[0] + P[1] * Q[1] + P[2] * Q[2]
    return (np.arctan2(y, x), np.sqrt(P[0] ** 2 + P[1] ** 2 + P[2] ** 2),
            np.sqrt(Q[0] ** 2 + Q[1] ** 2 + Q[2] ** 2))


@njit(cache=True)
def partner_thetas(p, n, L, v, center, bar_ends, bar_hinge, plane_normal, bar_unit,
                   lb, lk, ub, uf, rho, w, c, lo, hi):
    """Per pair (:func:`linkcad.linkage.cranks.partner_arms`), the scissor angle theta
    (rad) at which the lower crank meets its partner's far arm, inf where it never does
    or is out of reach; (P,) float. ``lo``, ``hi``: the alpha range searched."""
    m = lb.shape[0]
    out = np.full(m, np.inf)
    th_hi, th_lo = 2 * np.arccos(min(hi, 1.0)), 2 * np.arccos(max(lo, 0.0))
    step = min(0.5, max(th_lo - th_hi, 1e-3))
    a1 = np.cos((th_hi + step) / 2)
    for i in range(m):
        r = max(rho[i], w)
        reach = np.arcsin(min(1.0, (w / 2 + c / 2) / r)) * 2
        nrm = plane_normal[bar_unit[lb[i]]]
        psi0, p_len, q_len = _arms(p, n, L, v, center, bar_ends, bar_hinge, nrm, lb[i], lk[i],
                                   ub[i], uf[i], hi)
        if not (q_len + w / 2 + c / 2 >= r and p_len > 0):  # the far arm misses the ramp
            continue
        wrapped = _wrap(psi0)
        if abs(wrapped) <= reach:
            out[i] = th_hi
            continue
        # which way the angle turns: from a pose further folded
        psi1 = _arms(p, n, L, v, center, bar_ends, bar_hinge, nrm, lb[i], lk[i], ub[i], uf[i],
                     a1)[0]
        gap = (-reach - wrapped) if _wrap(psi1 - psi0) >= 0 else (wrapped - reach)
        out[i] = th_hi + gap % (2 * np.pi)
    return out
