"""Planar spatial springs and dampers between two frames (paper eq. 7, 8; docs/model.md §2).

Poses are (x [m], y [m], θ [rad]), twists (ẋ, ẏ, ω), wrenches (Fx [N], Fy [N], M [N m]).
Each function returns the wrench on frame b; the wrench on frame a is its opposite. These
are the restoring forms: eq. (9) as printed has the opposite sign.
"""

from __future__ import annotations

import math


def spring_wrench(pa, pb, kt: float, ko: float) -> tuple[float, float, float]:
    """Wrench on b of a spring from a to b, eq. (7): [K_t (p_a − p_b); Λo sin(θ_a − θ_b)].

    kt: translational stiffness K_t (isotropic, K_t·I₂) [N/m]; ko: Λo [N m/rad].
    """
    return (kt * (pa[0] - pb[0]), kt * (pa[1] - pb[1]), ko * math.sin(pa[2] - pb[2]))


def spring_potential(pa, pb, kt: float, ko: float) -> float:
    """Potential of the spring of eq. (7) [J]: ½ K_t |Δp_xy|² + Λo (1 − cos Δθ)."""
    dx, dy = pa[0] - pb[0], pa[1] - pb[1]
    return 0.5 * kt * (dx * dx + dy * dy) + ko * (1.0 - math.cos(pa[2] - pb[2]))


def damper_wrench(va, vb, bt: float, bo: float) -> tuple[float, float, float]:
    """Wrench on b of a damper from a to b, eq. (8): [B_t (v_a − v_b); Λ̂o (ω_a − ω_b)].

    bt: translational damping B_t (isotropic) [N s/m]; bo: Λ̂o [N m s/rad].
    """
    return (bt * (va[0] - vb[0]), bt * (va[1] - vb[1]), bo * (va[2] - vb[2]))


def damper_power(va, vb, bt: float, bo: float) -> float:
    """Power the damper of eq. (8) dissipates [W], never negative."""
    dx, dy, dw = va[0] - vb[0], va[1] - vb[1], va[2] - vb[2]
    return bt * (dx * dx + dy * dy) + bo * dw * dw
