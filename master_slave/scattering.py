"""Scattering (wave) transformation at a communication port (paper eq. 3, 4, 11, 12).

A side's port node n is joined to the virtual mass by k_v ∥ b_v, so the port force is
f = F_kv + B_v (v_M − v_n) (docs/model.md §3) while the transformation sets v_n from f and the
wave received s⁻. The pair is linear in f and v_n and is solved here per component:

    master, eq. (11):  s⁺ = √(2/b) f − s⁻,   v_n = f/b − √(2/b) s⁻    (sign σ = +1)
    slave,  eq. (12):  s⁺ = −√(2/b) f − s⁻,  v_n = f/b + √(2/b) s⁻    (sign σ = −1)

so f = (F_kv + B_v v_M + σ B_v √(2/b) s⁻) · 1/(1 + B_v/b). With B_v = b the wave sent is
s⁺ = σ (F_kv + b v_M)/√(2b): it does not depend on the wave received.
Units: f [N, N m], v [m/s, rad/s], s [√W].
"""

from __future__ import annotations

import math

MASTER = 1.0
SLAVE = -1.0


def port_gains(bv: float, b: float, sign: float):
    """Constants of the port solution for one component: (σg, 1/b, σg·B_v, 1/(1 + B_v/b)),
    g = √(2/b); bv [N s/m or N m s/rad] the b_v damping of that component."""
    sg = sign * math.sqrt(2.0 / b)
    return sg, 1.0 / b, sg * bv, 1.0 / (1.0 + bv / b)


def port_component(f_spring, v_mass, s_in, bv, sbv, gain, sg, ib):
    """Port force f and node velocity v_n of one component (eq. 11 or 12 with the k_v ∥ b_v
    element, f = F_kv + B_v (v_M − v_n)).

    f_spring: the k_v spring's force on the node; v_mass: the virtual mass's velocity; s_in:
    the wave received s⁻; bv, sbv, gain, sg, ib: B_v and the constants of :func:`port_gains`.
    Plain arithmetic, for floats and arrays alike; the side's generated step inlines it.
    """
    f = (f_spring + bv * v_mass + sbv * s_in) * gain
    v = f * ib - sg * s_in
    return f, v


def wave_component(f, s_in, sg):
    """The wave sent, s⁺ = σ√(2/b) f − s⁻ (eq. 11 or 12), of one component."""
    return sg * f - s_in


def solve_port(f_spring, v_mass, s_in, bv, b: float, sign: float):
    """Port force f, port velocity v_n and wave sent s⁺ at one side (eq. 11 or 12).

    f_spring: the k_v spring's wrench on the port node; v_mass: the virtual mass's twist;
    s_in: the wave received s⁻; bv: (B_t, B_t, Λ̂o) of b_v; b: the line impedance (the
    same on all three components); sign: MASTER or SLAVE. Returns three 3-tuples. The
    same functions, :func:`port_gains` and :func:`port_component`, run in a Side.
    """
    f, v, s_out = [], [], []
    for fk, vm, s, d in zip(f_spring, v_mass, s_in, bv):
        sg, ib, sbv, gain = port_gains(d, b, sign)
        fi, vi = port_component(fk, vm, s, d, sbv, gain, sg, ib)
        f.append(fi)
        v.append(vi)
        s_out.append(wave_component(fi, s, sg))
    return tuple(f), tuple(v), tuple(s_out)


def wave_power(s_out, s_in) -> float:
    """Power into the channel at a port, eq. (4): ½|s⁺|² − ½|s⁻|² [W]."""
    return 0.5 * (sum(s * s for s in s_out) - sum(s * s for s in s_in))

