"""Operator (master side) and environment (slave side) models, docs/model.md §7.

Every model gives the wrench it applies to the end effector, W_ext = (Fx [N], Fy [N],
M [N m]), from the time t [s], the end-effector pose (x, y, θ) and twist (ẋ, ẏ, ω).

Each model's equations are written once, as a function at the end of this module
(:data:`WRENCH_EQUATIONS`) of (t, pose, twist, p, ops): p holds the model's fields as
attributes and ``ops`` the operations that are not arithmetic (``where`` for a branch, sin,
cos, atan2, hypot). A model's ``wrench`` method calls it with the model itself and
:data:`FLOAT_OPS`; the batched engine calls the same function with arrays of the fields of
many cases and numpy's operations. Both sides of every branch are computed, with no
division by zero on either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

# Initial joint angles of both arms [rad] (docs/model.md §8): the end effector at (1, 0, π/3).
Q0 = (-2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0, math.pi / 3.0)


def param(default, unit: str = "", description: str = "", min: float | None = None, max: float | None = None,
          *, open_min: bool = False):
    """A dataclass field with the metadata a tool needs to expose it as a parameter.

    unit: SI unit text ("" for none); min, max: the valid closed range (None: unbounded);
    open_min: the value must exceed ``min`` (a mass, a duration). For a tuple field, each
    element must satisfy the range. The physics itself never reads the metadata.
    """
    return field(default=default, metadata={"unit": unit, "description": description, "min": min,
                                            "max": max, "open_min": open_min})


def select(condition, a, b):
    """``a`` where ``condition`` holds, ``b`` elsewhere: ``numpy.where`` for one float."""
    return a if condition else b


# the operations of the wrench equations on floats (bit for bit those the methods always used)
FLOAT_OPS = SimpleNamespace(where=select, sin=math.sin, cos=math.cos, atan2=math.atan2, hypot=math.hypot)


@dataclass(frozen=True)
class NoContact:
    """Free space: no wrench."""

    kind = "none"

    def wrench(self, t, pose, twist):
        """W_ext = (0, 0, 0) [N, N, N m] (docs/model.md §7)."""
        return no_wrench(t, pose, twist, self, FLOAT_OPS)


@dataclass(frozen=True)
class ConstantWrench:
    """Operator wrench profile: a constant wrench for t_on ≤ t < t_off [s] (docs/model.md §7).

    fx, fy [N]; m [N m]; t_on, t_off [s].
    """

    # the default is the paper's push (Fig. 4): 10 N along x for 2 s
    fx: float = param(10.0, "N", "operator wrench Fx, applied for t_on <= t < t_off")
    fy: float = param(0.0, "N", "operator wrench Fy, applied for t_on <= t < t_off")
    m: float = param(0.0, "N.m", "operator moment, applied for t_on <= t < t_off")
    t_on: float = param(0.0, "s", "time the operator wrench starts")
    t_off: float = param(2.0, "s", "time the operator wrench stops")
    kind = "wrench"

    def wrench(self, t, pose, twist):
        """(fx, fy, m) [N, N, N m], world frame, for t_on ≤ t < t_off, else 0 (docs/model.md §7)."""
        return constant_wrench(t, pose, twist, self, FLOAT_OPS)


@dataclass(frozen=True)
class CircleTrajectory:
    """Desired pose p_d(t) = (c + r(cos φ, sin φ), φ) along a circle (docs/model.md §9, handle).

    φ(t) = φ0 + 2π·turns·s((t − t_start)/duration), s(u) = 10u³ − 15u⁴ + 6u⁵ clipped to
    [0, 1]: at rest at both ends. cx, cy, r [m]; phi0 [rad]; duration, t_start [s].
    """

    cx: float = param(1.0, "m", "centre x of the hand's desired circle")
    cy: float = param(0.0, "m", "centre y of the hand's desired circle")
    r: float = param(0.3, "m", "radius of the hand's desired circle", min=0.0)
    phi0: float = param(math.pi / 2, "rad", "phase at the start of the hand's circle")
    turns: float = param(1.0, "", "turns made along the circle (minimum-jerk phase)")
    duration: float = param(8.0, "s", "time taken for the turns", min=0.0, open_min=True)
    t_start: float = param(0.0, "s", "time the hand starts along the circle")

    def phase(self, t):
        """φ [rad] and φ̇ [rad/s] at time t."""
        return circle_phase(t, self, FLOAT_OPS)

    def pose(self, t):
        """p_d (x, y, θ) and ṗ_d (ẋ, ẏ, ω) at time t."""
        return circle_pose(t, self, FLOAT_OPS)


@dataclass(frozen=True)
class Hand:
    """Operator's hand: an impedance pulling the end effector toward p_d(t) (docs/model.md §7).

    W = [K_h(p_d − p) + B_h(ṗ_d − ṗ) ; K_hθ sin(θ_d − θ) + B_hθ(θ̇_d − ω)];
    k [N/m], b [N s/m], k_theta [N m/rad], b_theta [N m s/rad].
    """

    trajectory: CircleTrajectory = field(default=CircleTrajectory(), metadata={
        "unit": "", "description": "desired pose p_d(t) of the hand", "min": None, "max": None, "open_min": False})
    k: float = param(1000.0, "N/m", "hand stiffness K_h toward the desired position", min=0.0)
    b: float = param(50.0, "N.s/m", "hand damping B_h toward the desired velocity", min=0.0)
    k_theta: float = param(50.0, "N.m/rad", "hand stiffness K_htheta toward the desired orientation", min=0.0)
    b_theta: float = param(5.0, "N.m.s/rad", "hand damping B_htheta toward the desired rate", min=0.0)
    kind = "hand"

    def wrench(self, t, pose, twist):
        """The hand's impedance wrench toward p_d(t) [N, N, N m], world frame (docs/model.md §7)."""
        return hand_wrench(t, pose, twist, self, FLOAT_OPS)


@dataclass(frozen=True)
class Wall:
    """A wall at x = x_w that only pushes (docs/model.md §7): for x > x_w,
    Fx = min(0, −(K_w (x − x_w) + B_w ẋ)). x_w [m], k [N/m], b [N s/m]."""

    x_w: float = param(1.3, "m", "wall at x = x_w, pushes only")
    k: float = param(1.0e4, "N/m", "wall stiffness K_w", min=0.0)
    b: float = param(50.0, "N.s/m", "wall damping B_w", min=0.0)
    kind = "wall"

    def wrench(self, t, pose, twist):
        """The wall's push (Fx ≤ 0 beyond x_w, 0, 0) [N, N, N m], world frame (docs/model.md §7)."""
        return wall_wrench(t, pose, twist, self, FLOAT_OPS)


@dataclass(frozen=True)
class Bolt:
    """A bolt at c holding the position, orientation free (docs/model.md §7):
    F = −K_b (p − c) − B_b ṗ, M = 0. cx, cy [m], k [N/m], b [N s/m]."""

    cx: float = param(1.0, "m", "bolt centre x")
    cy: float = param(0.0, "m", "bolt centre y")
    k: float = param(1.0e4, "N/m", "bolt stiffness K_b", min=0.0)
    b: float = param(100.0, "N.s/m", "bolt damping B_b", min=0.0)
    kind = "bolt"

    def wrench(self, t, pose, twist):
        """(−K_b (p − c) − B_b ṗ, 0) [N, N, N m], world frame (docs/model.md §7)."""
        return bolt_wrench(t, pose, twist, self, FLOAT_OPS)


@dataclass(frozen=True)
class GripHandle:
    """A massless crank about c of radius r that holds the end effector on its circle and
    the last link along the radius, pointing out (docs/model.md §7).

    With d = p − c, ρ = |d|, u = d/ρ, t̂ = (−u_y, u_x), φ = atan2(d_y, d_x), φ̇ = ṗ·t̂/ρ:
    M = K_θ sin(φ − θ) + B_θ(φ̇ − ω), F = −(K_r(ρ − r) + B_r ṗ·u) u − (M/ρ) t̂.
    The −(M/ρ) t̂ term is the crank's reaction to the moment; it keeps the model passive.
    cx, cy, r [m]; k_r [N/m]; b_r [N s/m]; k_theta [N m/rad]; b_theta [N m s/rad].
    """

    cx: float = param(1.0, "m", "crank centre x")
    cy: float = param(0.0, "m", "crank centre y")
    r: float = param(0.3, "m", "crank radius", min=0.0, open_min=True)
    k_r: float = param(1.0e4, "N/m", "radial stiffness K_r", min=0.0)
    b_r: float = param(100.0, "N.s/m", "radial damping B_r", min=0.0)
    k_theta: float = param(1000.0, "N.m/rad", "alignment stiffness K_theta", min=0.0)
    b_theta: float = param(20.0, "N.m.s/rad", "alignment damping B_theta", min=0.0)
    kind = "handle"

    def wrench(self, t, pose, twist):
        """The crank's wrench [N, N, N m], world frame; −B_r ṗ only at the hub (docs/model.md §7)."""
        return handle_wrench(t, pose, twist, self, FLOAT_OPS)

    def check_start(self, pose) -> None:
        """Refuse an end effector that starts at the centre (within a billionth of r): the
        crank's angle is undefined there, and the moment's reaction M/ρ unbounded near it
        (the FMU's default q0 puts the end effector 4e-16 m from the default centre)."""
        rho = math.hypot(pose[0] - self.cx, pose[1] - self.cy)
        if not rho > 1e-9 * self.r:
            raise ValueError(f"the end effector starts {rho:.3g} m from the grip handle's centre ({self.cx:g}, "
                             f"{self.cy:g}), where the crank's angle is undefined: start it on the handle's "
                             f"circle, r = {self.r:g} m (q0), or move the centre")


# -- the equations, once, for floats and arrays alike -------------------------------------------
# (t, pose, twist, p, ops): time [s], end-effector pose and twist, the model's fields as
# attributes of p (floats, or arrays of many cases), ops as FLOAT_OPS. Each returns the
# wrench (Fx [N], Fy [N], M [N m]); every branch is an ops.where over both of its sides.

def no_wrench(t, pose, twist, p, ops):
    """Free space: no wrench."""
    return 0.0, 0.0, 0.0


def constant_wrench(t, pose, twist, p, ops):
    """(fx, fy, m) for t_on ≤ t < t_off, zero otherwise."""
    on = (p.t_on <= t) & (t < p.t_off)
    return ops.where(on, p.fx, 0.0), ops.where(on, p.fy, 0.0), ops.where(on, p.m, 0.0)


def circle_phase(t, p, ops):
    """φ [rad] and φ̇ [rad/s] of a CircleTrajectory p at time t: minimum jerk, at rest
    before the start and after the end."""
    u = (t - p.t_start) / p.duration
    s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u * u * (1.0 - u) * (1.0 - u)
    k = 2.0 * math.pi * p.turns
    before, after = u <= 0.0, u >= 1.0
    phi = ops.where(before, p.phi0, ops.where(after, p.phi0 + k, p.phi0 + k * s))
    return phi, ops.where(before | after, 0.0, k * ds / p.duration)


def circle_pose(t, p, ops):
    """p_d (x, y, θ) and ṗ_d (ẋ, ẏ, ω) of a CircleTrajectory p at time t."""
    phi, dphi = circle_phase(t, p, ops)
    c, s = ops.cos(phi), ops.sin(phi)
    return ((p.cx + p.r * c, p.cy + p.r * s, phi),
            (-p.r * s * dphi, p.r * c * dphi, dphi))


def hand_wrench(t, pose, twist, p, ops):
    """The hand's impedance toward its trajectory's p_d(t) (see :class:`Hand`)."""
    (xd, yd, thd), (vxd, vyd, wd) = circle_pose(t, p.trajectory, ops)
    return (p.k * (xd - pose[0]) + p.b * (vxd - twist[0]),
            p.k * (yd - pose[1]) + p.b * (vyd - twist[1]),
            p.k_theta * ops.sin(thd - pose[2]) + p.b_theta * (wd - twist[2]))


def wall_wrench(t, pose, twist, p, ops):
    """Fx = min(0, −(K_w (x − x_w) + B_w ẋ)) beyond the wall, zero before it."""
    d = pose[0] - p.x_w
    f = -(p.k * d + p.b * twist[0])
    # min(0, f) as Python's min has it: f only when below zero (0.0 for NaN and −0.0)
    return ops.where(d > 0.0, ops.where(f < 0.0, f, 0.0), 0.0), 0.0, 0.0


def bolt_wrench(t, pose, twist, p, ops):
    """F = −K_b (p − c) − B_b ṗ, M = 0."""
    return (-p.k * (pose[0] - p.cx) - p.b * twist[0],
            -p.k * (pose[1] - p.cy) - p.b * twist[1], 0.0)


def handle_wrench(t, pose, twist, p, ops):
    """The grip handle's wrench (see :class:`GripHandle`); at the hub (ρ = 0), where the
    crank angle is undefined, it holds radially only."""
    dx, dy = pose[0] - p.cx, pose[1] - p.cy
    rho = ops.hypot(dx, dy)
    hub = rho == 0.0
    rs = ops.where(hub, 1.0, rho)          # ρ, or a harmless 1 at the hub
    ux, uy = dx / rs, dy / rs
    vr = twist[0] * ux + twist[1] * uy
    dphi = (-twist[0] * uy + twist[1] * ux) / rs
    m = p.k_theta * ops.sin(ops.atan2(dy, dx) - pose[2]) + p.b_theta * (dphi - twist[2])
    fr = -(p.k_r * (rho - p.r) + p.b_r * vr)
    ft = -m / rs
    return (ops.where(hub, -p.b_r * twist[0], fr * ux - ft * uy),
            ops.where(hub, -p.b_r * twist[1], fr * uy + ft * ux), ops.where(hub, 0.0, m))


# model class -> its equations
WRENCH_EQUATIONS = {NoContact: no_wrench, ConstantWrench: constant_wrench, Hand: hand_wrench,
                    Wall: wall_wrench, Bolt: bolt_wrench, GripHandle: handle_wrench}
