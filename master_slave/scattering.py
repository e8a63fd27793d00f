"""Scattering (wave) transformation at a communication port (paper eq. 3, 4, 11, 12).

A side's port node n is joined to the virtual mass by k_v ∥ b_v, so the port force is
f = F_kv + B_v (v_M − v_n) (MODEL.md §3) while the transformation sets v_n from f and the
wave received s⁻. The pair is linear in f and v_n and is solved here per component:

    master, eq. (11):  s⁺ = √(2/b) f − s⁻,   v_n = f/b − √(2/b) s⁻    (sign σ = +1)
    slave,  eq. (12):  s⁺ = −√(2/b) f − s⁻,  v_n = f/b + √(2/b) s⁻    (sign σ = −1)

so f = (F_kv + B_v v_M + σ B_v √(2/b) s⁻) / (1 + B_v/b). With B_v = b the wave sent is
s⁺ = σ (F_kv + b v_M)/√(2b): it does not depend on the wave received.
Units: f [N, N m], v [m/s, rad/s], s [√W].
"""

from __future__ import annotations

import math

MASTER = 1.0
SLAVE = -1.0


def solve_port(f_spring, v_mass, s_in, bv, b: float, sign: float):
    """Port force f, port velocity v_n and wave sent s⁺ at one side (eq. 11 or 12).

    f_spring: the k_v spring's wrench on the port node; v_mass: the virtual mass's twist;
    s_in: the wave received s⁻; bv: (B_t, B_t, Λ̂o) of b_v; b: the line impedance (the
    same on all three components); sign: MASTER or SLAVE. Returns three 3-tuples.
    """
    g = math.sqrt(2.0 / b)
    f = tuple((fk + d * vm + sign * d * g * s) / (1.0 + d / b)
              for fk, vm, s, d in zip(f_spring, v_mass, s_in, bv))
    v = tuple(fi / b - sign * g * s for fi, s in zip(f, s_in))
    s_out = tuple(sign * g * fi - s for fi, s in zip(f, s_in))
    return f, v, s_out


def wave_power(s_out, s_in) -> float:
    """Power into the channel at a port, eq. (4): ½|s⁺|² − ½|s⁻|² [W]."""
    return 0.5 * (sum(s * s for s in s_out) - sum(s * s for s in s_in))

