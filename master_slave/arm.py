"""Planar n-R serial arm in a horizontal plane: kinematics and dynamics.

Paper §4, Table 1 and eq. (10); docs/model.md §1. Joint angles are relative (DH θ_i), the
absolute angle of link i is φ_i = θ_1 + … + θ_i. All functions work on plain Python
floats and lists: the arm is small and evaluated once per Runge–Kutta stage, where numpy's
per-call overhead would dominate. The 3R closed forms at the end (``arm3_*``) are
arithmetic on their arguments with sin and cos passed in, so they take arrays as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# A duration within this fraction of a whole number of steps is taken as that number: 1e-3 s
# is one step of 1e-3 s, although 1e-3/1e-3 may round either way (channel.line has the same).
STEP_TOLERANCE = 1e-9

from .models import param


@dataclass(frozen=True)
class ArmParameters:
    """Link parameters, one entry per link (Table 1 gives three equal links).

    lengths  a_i [m]; masses m_i [kg]; com: distance from joint i to the centre of mass of
    link i along the link [m] (Table 1: r_x = −0.5 from the distal DH frame, i.e. the
    middle); inertias: rotational inertia about the centre of mass [kg m²].
    """

    lengths: tuple[float, ...] = param((1.0, 1.0, 1.0), "m", "length a_i of each link (Table 1)",
                                       min=0.0, open_min=True)
    masses: tuple[float, ...] = param((1.0, 1.0, 1.0), "kg", "mass m_i of each link (Table 1)", min=0.0, open_min=True)
    com: tuple[float, ...] = param((0.5, 0.5, 0.5), "m", "joint i to the centre of mass of link i, along the link")
    inertias: tuple[float, ...] = param((0.0833, 0.0833, 0.0833), "kg.m2",
                                        "inertia of each link about its centre of mass", min=0.0, open_min=True)

    def __post_init__(self):
        n = len(self.lengths)
        if n < 1 or not (len(self.masses) == len(self.com) == len(self.inertias) == n):
            raise ValueError("arm parameters need one length, mass, com and inertia per link")
        for name in ("lengths", "masses", "inertias"):
            if any(not (v > 0.0 and math.isfinite(v)) for v in getattr(self, name)):
                raise ValueError(f"arm {name} must be positive and finite")


class PlanarArm:
    """A planar serial arm of revolute joints, M(q) q̈ + C(q, q̇) q̇ = τ (eq. 10).

    The closed forms use that, in the plane, ∂p_ci/∂q_j is the position of the centre of
    mass i relative to joint j turned by +90°, so M and C q̇ follow from joint and
    centre-of-mass positions in O(n²) scalar operations.
    """

    def __init__(self, params: ArmParameters | None = None):
        self.params = params or ArmParameters()
        p = self.params
        self.n = len(p.lengths)
        self._a = tuple(float(v) for v in p.lengths)
        self._m = tuple(float(v) for v in p.masses)
        self._lc = tuple(float(v) for v in p.com)
        self._inertia = tuple(float(v) for v in p.inertias)
        # Σ_{i ≥ j} I_i: the rotational part of M_jk for every k ≥ j.
        self._inertia_tail = tuple(sum(self._inertia[j:]) for j in range(self.n))
        self._three = self._three_link_constants() if self.n == 3 else None

    def _three_link_constants(self):
        """Constant parts of M(q) and the coefficients A, B, D of its cosine terms."""
        (a1, a2, a3), (m1, m2, m3), (l1, l2, l3) = self._a, self._m, self._lc
        i1, i2, i3 = self._inertia
        k33 = i3 + m3 * l3 * l3
        k22 = i2 + m2 * l2 * l2 + m3 * a2 * a2 + k33
        k11 = i1 + m1 * l1 * l1 + (m2 + m3) * a1 * a1 + k22
        A, B, D = m2 * a1 * l2 + m3 * a1 * a2, m3 * a1 * l3, m3 * a2 * l3
        return k11, k22, k33, k22, k33, k33, A, B, D, a1, a2, a3

    # -- kinematics -------------------------------------------------------------------
    def forward_kinematics(self, q) -> tuple[float, float, float]:
        """End-effector pose (x [m], y [m], θ [rad]) of joint angles q [rad] (paper §4)."""
        x = y = phi = 0.0
        for a, qi in zip(self._a, q):
            phi += qi
            x += a * math.cos(phi)
            y += a * math.sin(phi)
        return x, y, phi

    def jacobian(self, q) -> list[list[float]]:
        """3×n geometric Jacobian mapping q̇ [rad/s] to the twist (ẋ, ẏ, ω)."""
        joints, _, (x, y, _) = self._positions(q)
        rows = [[0.0] * self.n for _ in range(3)]
        for j, (ox, oy) in enumerate(joints):
            rows[0][j] = -(y - oy)
            rows[1][j] = x - ox
            rows[2][j] = 1.0
        return rows

    def ee_twist(self, q, qd) -> tuple[float, float, float]:
        """End-effector twist (ẋ [m/s], ẏ [m/s], ω [rad/s]) = J(q) q̇."""
        J = self.jacobian(q)
        return tuple(sum(r * v for r, v in zip(row, qd)) for row in J)

    def inverse_kinematics(self, pose, elbow_up: bool = True) -> list[float]:
        """Joint angles of a 3R arm for a pose (x, y, θ); elbow branch θ2 > 0 by default."""
        if self.n != 3:
            raise ValueError("closed-form inverse kinematics is for three links")
        x, y, th = pose
        a1, a2, a3 = self._a
        wx, wy = x - a3 * math.cos(th), y - a3 * math.sin(th)
        c2 = (wx * wx + wy * wy - a1 * a1 - a2 * a2) / (2.0 * a1 * a2)
        if not -1.0 <= c2 <= 1.0:
            raise ValueError(f"pose {tuple(pose)} is out of the arm's reach")
        q2 = math.acos(c2) if elbow_up else -math.acos(c2)
        q1 = math.atan2(wy, wx) - math.atan2(a2 * math.sin(q2), a1 + a2 * math.cos(q2))
        return [q1, q2, th - q1 - q2]

    def _positions(self, q):
        """Joint positions o_j, centre-of-mass positions c_i and the end-effector pose."""
        joints, coms = [], []
        x = y = phi = 0.0
        for a, lc, qi in zip(self._a, self._lc, q):
            phi += qi
            c, s = math.cos(phi), math.sin(phi)
            joints.append((x, y))
            coms.append((x + lc * c, y + lc * s))
            x += a * c
            y += a * s
        return joints, coms, (x, y, phi)

    # -- dynamics ---------------------------------------------------------------------
    def mass_matrix(self, q) -> list[list[float]]:
        """Inertia matrix M(q) [kg m²], n×n, symmetric positive definite (eq. 10)."""
        joints, coms, _ = self._positions(q)
        return self._mass_matrix(joints, coms)

    def _mass_matrix(self, joints, coms):
        n, m, it = self.n, self._m, self._inertia_tail
        M = [[0.0] * n for _ in range(n)]
        for j in range(n):
            oxj, oyj = joints[j]
            for k in range(j, n):
                oxk, oyk = joints[k]
                acc = it[k]
                for i in range(k, n):
                    cx, cy = coms[i]
                    acc += m[i] * ((cx - oxj) * (cx - oxk) + (cy - oyj) * (cy - oyk))
                M[j][k] = M[k][j] = acc
        return M

    def _velocity_terms(self, q, qd):
        """Per link: (φ̇_i, COM velocity, proximal joint velocity) and the COM's
        velocity-product acceleration J̇_ci q̇; then the end-effector twist."""
        vel, acc = [], []
        vx = vy = ax = ay = phi = phid = 0.0
        for a, lc, qi, qdi in zip(self._a, self._lc, q, qd):
            phi += qi
            phid += qdi
            c, s = math.cos(phi), math.sin(phi)
            w2 = phid * phid
            vel.append((phid, vx - lc * phid * s, vy + lc * phid * c, vx, vy))
            acc.append((ax - lc * w2 * c, ay - lc * w2 * s))
            vx -= a * phid * s
            vy += a * phid * c
            ax -= a * w2 * c
            ay -= a * w2 * s
        return vel, acc, (vx, vy, phid)

    def coriolis_matrix(self, q, qd) -> list[list[float]]:
        """C(q, q̇) [kg m²/s] with Ṁ − 2C skew-symmetric: C = Σ_i m_i J_ciᵀ J̇_ci."""
        joints, coms, _ = self._positions(q)
        vel, _, _ = self._velocity_terms(q, qd)
        n, m = self.n, self._m
        C = [[0.0] * n for _ in range(n)]
        for i in range(n):
            cx, cy = coms[i]
            cvx, cvy = vel[i][1], vel[i][2]
            for j in range(i + 1):
                # column j of J_ci is ⊥(c_i − o_j); of J̇_ci, ⊥(ċ_i − ȯ_j)
                rx, ry = cx - joints[j][0], cy - joints[j][1]
                for k in range(i + 1):
                    C[j][k] += m[i] * (rx * (cvx - vel[k][3]) + ry * (cvy - vel[k][4]))
        return C

    def coriolis_vector(self, q, qd) -> list[float]:
        """Coriolis and centrifugal torques C(q, q̇) q̇ [N m]."""
        joints, coms, _ = self._positions(q)
        _, acc, _ = self._velocity_terms(q, qd)
        return self._coriolis_vector(joints, coms, acc)

    def _coriolis_vector(self, joints, coms, acc):
        n, m = self.n, self._m
        h = [0.0] * n
        for i in range(n):
            cx, cy = coms[i]
            ax, ay = acc[i]
            mi = m[i]
            for j in range(i + 1):
                ox, oy = joints[j]
                h[j] += mi * ((cx - ox) * ay - (cy - oy) * ax)
        return h

    def kinetic_energy(self, q, qd) -> float:
        """½ q̇ᵀ M(q) q̇ [J], summed link by link."""
        vel, _, _ = self._velocity_terms(q, qd)
        return 0.5 * sum(m * (vx * vx + vy * vy) + I * w * w
                         for m, I, (w, vx, vy, _, _) in zip(self._m, self._inertia, vel))

    def evaluate(self, q, qd):
        """Everything a time step needs at once: the end-effector pose and twist, and a
        context for :meth:`accelerations` holding M(q), C(q, q̇) q̇ and the joint positions."""
        if self._three is not None:
            return self._evaluate3(q, qd)
        joints, coms, pose = self._positions(q)
        _, acc, twist = self._velocity_terms(q, qd)
        ctx = (joints, pose[0], pose[1], self._mass_matrix(joints, coms),
               self._coriolis_vector(joints, coms, acc))
        return pose, twist, ctx

    def _evaluate3(self, q, qd):
        """Unrolled 3R form of :meth:`evaluate` (the generic loops cost 3× more), from the
        closed forms :func:`arm3_pose`, :func:`arm3_twist`, :func:`arm3_mass_matrix` and
        :func:`arm3_coriolis`."""
        k11, k12, k13, k22, k23, k33, A, B, D, a1, a2, a3 = self._three
        q1, q2, q3 = q
        u1, u2, u3 = qd
        x1, y1, x2, y2, x, y, th = arm3_pose(q1, q2, q3, a1, a2, a3, math.sin, math.cos)
        twist = arm3_twist(u1, u2, u3, x1, y1, x2, y2, x, y)
        M = arm3_mass_matrix(q2, q3, k11, k12, k13, k22, k23, k33, A, B, D, math.cos)
        h = arm3_coriolis(q2, q3, u1, u2, u3, A, B, D, math.sin)
        return (x, y, th), twist, (x, y, x1, y1, x2, y2) + M + h

    def accelerations(self, ctx, wrench) -> list[float]:
        """q̈ [rad/s²] from M(q) q̈ = Jᵀ(q) W − C(q, q̇) q̇ (eq. 10), W = (Fx, Fy, M) on the
        end effector, for a context from :meth:`evaluate`."""
        fx, fy, mz = wrench
        if self._three is None:
            joints, x, y, M, h = ctx
            rhs = [-(y - oy) * fx + (x - ox) * fy + mz - hj for (ox, oy), hj in zip(joints, h)]
            return solve_spd(M, rhs)
        return list(arm3_accelerations(*ctx, fx, fy, mz))

    def kinetic_energy_of(self, ctx, qd) -> float:
        """½ q̇ᵀ M q̇ [J] with M from an :meth:`evaluate` context."""
        if self._three is None:
            M = ctx[3]
            return 0.5 * sum(qd[i] * M[i][j] * qd[j] for i in range(self.n) for j in range(self.n))
        return arm3_kinetic_energy(*ctx[6:12], *qd)

    def forward_dynamics(self, q, qd, wrench) -> list[float]:
        """Joint accelerations q̈ [rad/s²] under an end-effector wrench (eq. 10)."""
        return self.accelerations(self.evaluate(q, qd)[2], wrench)


def solve_spd(A, b) -> list[float]:
    """Solve A x = b for a small symmetric positive definite A by Cholesky (lists)."""
    n = len(b)
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = A[i][j] - sum(L[i][k] * L[j][k] for k in range(j))
            if i == j:
                if s <= 0.0:
                    raise ValueError("matrix is not positive definite")
                L[i][i] = math.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    z = [0.0] * n
    for i in range(n):
        z[i] = (b[i] - sum(L[i][k] * z[k] for k in range(i))) / L[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (z[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return x


# -- the 3R arm in closed form ------------------------------------------------------------
# Functions of scalars, with sin and cos passed in, so that the same lines serve floats
# and arrays; master_slave.codegen pastes their bodies into the side's generated step, so
# these are the equations that run. Argument names: joint angles q_i [rad], rates u_i
# [rad/s]; k_jk, A, B, D and a_i from PlanarArm._three_link_constants.

def arm3_pose(q1, q2, q3, a1, a2, a3, sin, cos):
    """Joint 2 (x1, y1), joint 3 (x2, y2) [m] and the end-effector pose (x, y, θ) [m, m, rad]
    (paper §4)."""
    p12 = q1 + q2
    p123 = p12 + q3
    x1 = a1 * cos(q1)
    y1 = a1 * sin(q1)
    x2 = x1 + a2 * cos(p12)
    y2 = y1 + a2 * sin(p12)
    x = x2 + a3 * cos(p123)
    y = y2 + a3 * sin(p123)
    return x1, y1, x2, y2, x, y, p123


def arm3_twist(u1, u2, u3, x1, y1, x2, y2, x, y):
    """End-effector twist J(q) q̇ = (ẋ [m/s], ẏ [m/s], ω [rad/s]) from the joint positions
    of :func:`arm3_pose`: column j of J is the end effector relative to joint j turned by 90°."""
    w2 = u1 + u2
    w3 = w2 + u3
    vx = -y1 * u1 - (y2 - y1) * w2 - (y - y2) * w3
    vy = x1 * u1 + (x2 - x1) * w2 + (x - x2) * w3
    return vx, vy, w3


def arm3_mass_matrix(q2, q3, k11, k12, k13, k22, k23, k33, A, B, D, cos):
    """Upper triangle (M11, M12, M13, M22, M23, M33) of M(q) [kg m²] (eq. 10).

    With A = m2 a1 lc2 + m3 a1 a2, B = m3 a1 lc3, D = m3 a2 lc3 the configuration-dependent
    part is 2A c2 + 2B c23 + 2D c3 in M11, A c2 + B c23 + 2D c3 in M12, B c23 + D c3 in M13,
    2D c3 in M22 and D c3 in M23; k_jk are the constant parts.
    """
    Ac2 = A * cos(q2)
    Bc23 = B * cos(q2 + q3)
    Dc3 = D * cos(q3)
    m11 = k11 + 2.0 * (Ac2 + Bc23 + Dc3)
    m12 = k12 + Ac2 + Bc23 + 2.0 * Dc3
    m13 = k13 + Bc23 + Dc3
    m22 = k22 + 2.0 * Dc3
    m23 = k23 + Dc3
    return m11, m12, m13, m22, m23, k33


def arm3_coriolis(q2, q3, u1, u2, u3, A, B, D, sin):
    """Coriolis and centrifugal torques C(q, q̇) q̇ [N m], by the Christoffel symbols of the
    cosine terms of :func:`arm3_mass_matrix`."""
    As2 = A * sin(q2)
    Bs23 = B * sin(q2 + q3)
    Ds3 = D * sin(q3)
    w2 = u1 + u2
    u23 = u2 + u3
    d3 = Ds3 * u3 * (2.0 * w2 + u3)
    h1 = -As2 * u2 * (2.0 * u1 + u2) - Bs23 * u23 * (2.0 * u1 + u23) - d3
    h2 = (As2 + Bs23) * u1 * u1 - d3
    h3 = Bs23 * u1 * u1 + Ds3 * w2 * w2
    return h1, h2, h3


def arm3_accelerations(x, y, x1, y1, x2, y2, m11, m12, m13, m22, m23, m33, h1, h2, h3, fx, fy, mz):
    """q̈ [rad/s²] from M q̈ = Jᵀ W − C q̇ (eq. 10) for the wrench W = (fx, fy, mz) [N, N, N m]
    on the end effector, solving the symmetric 3×3 system by cofactors."""
    r1 = -y * fx + x * fy + mz - h1
    r2 = -(y - y1) * fx + (x - x1) * fy + mz - h2
    r3 = -(y - y2) * fx + (x - x2) * fy + mz - h3
    i11 = m22 * m33 - m23 * m23
    i12 = m13 * m23 - m12 * m33
    i13 = m12 * m23 - m13 * m22
    i22 = m11 * m33 - m13 * m13
    i23 = m12 * m13 - m11 * m23
    i33 = m11 * m22 - m12 * m12
    inv = 1.0 / (m11 * i11 + m12 * i12 + m13 * i13)
    return ((i11 * r1 + i12 * r2 + i13 * r3) * inv,
            (i12 * r1 + i22 * r2 + i23 * r3) * inv,
            (i13 * r1 + i23 * r2 + i33 * r3) * inv)


def arm3_kinetic_energy(m11, m12, m13, m22, m23, m33, u1, u2, u3):
    """½ q̇ᵀ M q̇ [J] from the upper triangle of M."""
    return (0.5 * (m11 * u1 * u1 + m22 * u2 * u2 + m33 * u3 * u3)
            + m12 * u1 * u2 + m13 * u1 * u3 + m23 * u2 * u3)
