"""The planar arm against an independent Lagrangian derivation (sympy), finite differences
and the textbook two-link closed form."""

import math
import random

import numpy as np
import pytest
import sympy as sp

from master_slave.arm import ArmParameters, PlanarArm

# deliberately unequal links, so an index slip in the closed forms cannot hide
ODD = ArmParameters(lengths=(1.1, 0.8, 0.6), masses=(1.3, 0.9, 0.5),
                    com=(0.45, 0.3, 0.35), inertias=(0.11, 0.05, 0.02))


def generic(params):
    """The arm with its unrolled three-link path switched off: the O(n²) loops only."""
    arm = PlanarArm(params)
    arm._three = None
    return arm


def random_states(n, count=6, seed=1):
    rng = random.Random(seed)
    return [([rng.uniform(-math.pi, math.pi) for _ in range(n)],
             [rng.uniform(-3, 3) for _ in range(n)]) for _ in range(count)]


@pytest.fixture(scope="module")
def lagrangian():
    """M(q) and C(q, q̇) q̇ of a planar 3R arm from its Lagrangian, derived with sympy."""
    q = sp.symbols("q1:4")
    qd = sp.symbols("qd1:4")
    a, m, lc, inertia = ODD.lengths, ODD.masses, ODD.com, ODD.inertias
    T = 0
    phi, ox, oy = 0, 0, 0
    for i in range(3):
        phi = phi + q[i]
        cx, cy = ox + lc[i] * sp.cos(phi), oy + lc[i] * sp.sin(phi)
        vx = sum(sp.diff(cx, q[j]) * qd[j] for j in range(3))
        vy = sum(sp.diff(cy, q[j]) * qd[j] for j in range(3))
        w = sum(qd[: i + 1])
        T += sp.Rational(1, 2) * m[i] * (vx ** 2 + vy ** 2) + sp.Rational(1, 2) * inertia[i] * w ** 2
        ox, oy = ox + a[i] * sp.cos(phi), oy + a[i] * sp.sin(phi)
    M = sp.hessian(T, qd)
    # Euler–Lagrange with q̈ = 0: d/dt ∂T/∂q̇ − ∂T/∂q = Ṁ q̇ − ∂T/∂q
    Mdot = sum((sp.diff(M, q[k]) * qd[k] for k in range(3)), sp.zeros(3, 3))
    h = Mdot * sp.Matrix(qd) - sp.Matrix([sp.diff(T, qi) for qi in q])
    fk = sp.Matrix([ox, oy, phi])
    return (sp.lambdify((q, qd), M, "numpy"), sp.lambdify((q, qd), h, "numpy"),
            sp.lambdify((q,), fk, "numpy"), sp.lambdify((q,), fk.jacobian(q), "numpy"))


@pytest.mark.parametrize("arm", [PlanarArm(ODD), generic(ODD)], ids=["unrolled", "generic"])
def test_dynamics_match_lagrangian(lagrangian, arm):
    M_ref, h_ref, fk_ref, J_ref = lagrangian
    for q, qd in random_states(3):
        np.testing.assert_allclose(arm.mass_matrix(q), np.array(M_ref(q, qd), float), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(arm.coriolis_vector(q, qd), np.array(h_ref(q, qd), float).ravel(),
                                   rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(arm.forward_kinematics(q), np.array(fk_ref(q), float).ravel(), atol=1e-13)
        np.testing.assert_allclose(arm.jacobian(q), np.array(J_ref(q), float), atol=1e-13)
        # the hot path: evaluate() + accelerations() solve M q̈ = Jᵀ W − C q̇
        pose, twist, ctx = arm.evaluate(q, qd)
        W = np.array([1.7, -0.4, 0.9])
        qdd = arm.accelerations(ctx, W)
        expected = np.linalg.solve(np.array(M_ref(q, qd), float),
                                   np.array(J_ref(q), float).T @ W - np.array(h_ref(q, qd), float).ravel())
        np.testing.assert_allclose(qdd, expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(twist, np.array(J_ref(q), float) @ qd, atol=1e-12)
        np.testing.assert_allclose(pose, np.array(fk_ref(q), float).ravel(), atol=1e-13)
        assert arm.kinetic_energy_of(ctx, qd) == pytest.approx(arm.kinetic_energy(q, qd), rel=1e-12)


def test_mass_matrix_symmetric_positive_definite():
    for params in (ArmParameters(), ODD):
        arm = PlanarArm(params)
        for q, _ in random_states(3, count=20):
            M = np.array(arm.mass_matrix(q))
            np.testing.assert_allclose(M, M.T, atol=0)
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_mdot_minus_2c_is_skew_symmetric():
    """Ṁ from central differences of M along q̇, C from the arm: Ṁ − 2C = −(Ṁ − 2C)ᵀ."""
    arm = PlanarArm(ODD)
    eps = 1e-6
    for q, qd in random_states(3):
        qp = [a + eps * b for a, b in zip(q, qd)]
        qm = [a - eps * b for a, b in zip(q, qd)]
        Mdot = (np.array(arm.mass_matrix(qp)) - np.array(arm.mass_matrix(qm))) / (2 * eps)
        N = Mdot - 2.0 * np.array(arm.coriolis_matrix(q, qd))
        np.testing.assert_allclose(N, -N.T, atol=1e-7)
        np.testing.assert_allclose(np.array(arm.coriolis_matrix(q, qd)) @ qd, arm.coriolis_vector(q, qd),
                                   atol=1e-12)


def test_jacobian_matches_finite_differences():
    arm = PlanarArm()
    for q, _ in random_states(3):
        J = np.array(arm.jacobian(q))
        for j in range(3):
            dq = [0.0] * 3
            dq[j] = 1e-6
            up = np.array(arm.forward_kinematics([a + b for a, b in zip(q, dq)]))
            dn = np.array(arm.forward_kinematics([a - b for a, b in zip(q, dq)]))
            np.testing.assert_allclose((up - dn) / 2e-6, J[:, j], atol=1e-8)


def test_two_link_textbook_closed_form():
    """Spong, Hutchinson and Vidyasagar's two-link planar arm."""
    p = ArmParameters(lengths=(1.2, 0.7), masses=(2.0, 1.5), com=(0.5, 0.3), inertias=(0.2, 0.1))
    arm = PlanarArm(p)
    (a1, _), (m1, m2), (l1, l2), (i1, i2) = p.lengths, p.masses, p.com, p.inertias
    for q, qd in random_states(2):
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        d11 = m1 * l1 ** 2 + m2 * (a1 ** 2 + l2 ** 2 + 2 * a1 * l2 * c2) + i1 + i2
        d12 = m2 * (l2 ** 2 + a1 * l2 * c2) + i2
        d22 = m2 * l2 ** 2 + i2
        hh = -m2 * a1 * l2 * s2
        np.testing.assert_allclose(arm.mass_matrix(q), [[d11, d12], [d12, d22]], atol=1e-12)
        np.testing.assert_allclose(arm.coriolis_vector(q, qd),
                                   [hh * (2 * qd[0] * qd[1] + qd[1] ** 2), -hh * qd[0] ** 2], atol=1e-12)


def test_unforced_arm_conserves_kinetic_energy():
    """No input, no gravity, no friction: ½ q̇ᵀ M q̇ is a constant of the motion."""
    arm = PlanarArm()
    y = [0.3, 1.1, -0.4, 1.5, -2.0, 3.0]

    def f(y):
        return y[3:] + arm.forward_dynamics(y[:3], y[3:], (0.0, 0.0, 0.0))

    e0 = arm.kinetic_energy(y[:3], y[3:])
    dt = 1e-3
    for _ in range(2000):
        k1 = f(y)
        k2 = f([a + 0.5 * dt * b for a, b in zip(y, k1)])
        k3 = f([a + 0.5 * dt * b for a, b in zip(y, k2)])
        k4 = f([a + dt * b for a, b in zip(y, k3)])
        y = [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
    assert arm.kinetic_energy(y[:3], y[3:]) == pytest.approx(e0, rel=1e-8)
    assert e0 > 1.0   # the arm did move


def test_inverse_kinematics_elbow_branch():
    arm = PlanarArm()
    for pose in [(1.0, 0.3, math.pi / 2), (1.0, 0.0, math.pi / 3), (1.5, -0.7, 0.2)]:
        q = arm.inverse_kinematics(pose)
        assert q[1] > 0.0
        np.testing.assert_allclose(arm.forward_kinematics(q), pose, atol=1e-12)
    # docs/model.md §9: q0 = (−2π/3, 2π/3, π/3) puts the end effector at (1, 0, π/3)
    np.testing.assert_allclose(arm.forward_kinematics([-2 * math.pi / 3, 2 * math.pi / 3, math.pi / 3]),
                               (1.0, 0.0, math.pi / 3), atol=1e-12)
    with pytest.raises(ValueError, match="reach"):
        arm.inverse_kinematics((3.5, 0.0, 0.0))
