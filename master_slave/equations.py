"""The equations of one side as functions of scalars (docs/model.md §2–§4; paper eq. 7-12).

Each equation is written once, here or in :mod:`.arm` (the 3R closed forms) and
:mod:`.scattering` (the port), as a function of scalars using only +, −, ×, / and the sin
and cos passed in, so that the same lines can serve floats and arrays. A :class:`~.side.Side`
calls them; for the 3R arm, :mod:`.codegen` pastes their bodies into one straight-line
Runge–Kutta step, which performs the same floating-point operations in the same order.

Names: p_M = (pMx, pMy, pMt), v_M = (vMx, vMy, vMt) pose and twist of the virtual mass,
p_n = (pnx, pny, pnt) pose of the port node, s⁻ = (sx, sy, sm) the wave received,
W_in = (ix, iy, iz) an external wrench added to the model's. Constants (see
``Side._constants``): kct, kco, kvt, kvo of the springs k_c, k_v; bct, bco, bvt, bvo of the
dampers b_c, b_v; im, ii = 1/mass, 1/inertia of M_c; sg, ib, sbt, sbo, gt, go from
:func:`.scattering.port_gains`; a1 … D of the arm (:mod:`.arm`).
"""

from __future__ import annotations

from math import cos

from .arm import (arm3_accelerations, arm3_coriolis, arm3_kinetic_energy, arm3_mass_matrix, arm3_pose,
                  arm3_twist)
from .scattering import port_component, wave_component


def spring_wrench(pax, pay, pat, pbx, pby, pbt, kt, ko, sin):
    """Wrench on frame b [N, N, N m] of the spring from a to b, eq. (7): the scalar form of
    :func:`.spatial.spring_wrench`."""
    return kt * (pax - pbx), kt * (pay - pby), ko * sin(pat - pbt)


def spring_energies(pax, pay, pat, pbx, pby, pbt, kt, ko, cos):
    """The two potentials [J] of the spring from a to b, eq. (7): ½ K_t |Δp_xy|² of its
    translation and Λo (1 − cos Δθ) of its rotation (their sum is
    :func:`.spatial.spring_potential`)."""
    dx = pax - pbx
    dy = pay - pby
    return 0.5 * kt * (dx * dx + dy * dy), ko * (1.0 - cos(pat - pbt))


def port_node(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, sx, sy, sm,
              kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin):
    """Port force f [N, N, N m] and node twist v_n [m/s, m/s, rad/s]: the k_v ∥ b_v element
    on the node and the scattering transformation, eq. (11) or (12)."""
    ex, ey, em = spring_wrench(pMx, pMy, pMt, pnx, pny, pnt, kvt, kvo, sin)
    fx, nx = port_component(ex, vMx, sx, bvt, sbt, gt, sg, ib)
    fy, ny = port_component(ey, vMy, sy, bvt, sbt, gt, sg, ib)
    fm, nm = port_component(em, vMt, sm, bvo, sbo, go, sg, ib)
    return fx, fy, fm, nx, ny, nm


def sent_wave(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, sx, sy, sm,
              kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin):
    """The wave s⁺ [√W] a side sends, eq. (11) or (12), from its state and the wave received."""
    fx, fy, fm, nx, ny, nm = port_node(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, sx, sy, sm,
                                       kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin)
    ox = wave_component(fx, sx, sg)
    oy = wave_component(fy, sy, sg)
    om = wave_component(fm, sm, sg)
    return ox, oy, om


def ipc_rates(vMx, vMy, vMt, kx, ky, km, fx, fy, fm, nx, ny, nm, wx, wy, wm, vx, vy, w,
              bct, bco, bvt, bvo, im, ii):
    """Acceleration of the virtual mass, M_c v̇_M = −W_kc − B_c v_M − f (docs/model.md §3), and the
    powers [W] of the energy flows: of W_ext = (wx, wy, wm) on the arm moving at (vx, vy, w),
    into the port (f·v_n, eq. 4) and dissipated in b_c and b_v. (kx, ky, km) is W_kc, the
    wrench of k_c on the end effector; (fx, fy, fm) and (nx, ny, nm) are f and v_n."""
    ex = vMx - nx
    ey = vMy - ny
    em = vMt - nm
    return ((-kx - bct * vMx - fx) * im, (-ky - bct * vMy - fy) * im, (-km - bco * vMt - fm) * ii,
            wx * vx + wy * vy + wm * w,
            fx * nx + fy * ny + fm * nm,
            bct * (vMx * vMx + vMy * vMy) + bco * vMt * vMt + bvt * (ex * ex + ey * ey) + bvo * em * em)


def stored_energy(kinetic_arm, pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, x, y, th,
                  mass, inertia, kct, kco, kvt, kvo):
    """Stored energy [J]: the arm's kinetic energy, that of M_c and the potentials of k_c
    (M_c to the end-effector pose (x, y, th)) and of k_v (M_c to the port node).

    ``cos`` is the module's (math.cos) here, and in the side's generated step the name the
    step is compiled with: numpy's for the batched engine."""
    ct, co = spring_energies(pMx, pMy, pMt, x, y, th, kct, kco, cos)
    vt, vo = spring_energies(pMx, pMy, pMt, pnx, pny, pnt, kvt, kvo, cos)
    # one sum, term by term from the left: the order the reference results were made with
    return kinetic_arm + 0.5 * (mass * (vMx * vMx + vMy * vMy) + inertia * vMt * vMt) + ct + co + vt + vo


def rates_3r(t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt,
             sx, sy, sm, ix, iy, iz,
             a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D,
             kct, kco, kvt, kvo, bct, bco, bvt, bvo, im, ii, sbt, sbo, gt, go, sg, ib,
             wrench, sin, cos):
    """dy/dt of a side with a 3R arm, y = (q, q̇, p_M, v_M, p_n, work_ext, E_port, E_diss),
    at time t [s]; ``wrench(t, pose, twist)`` is the operator's or environment's W_ext."""
    vx, vy, w, kx, ky, km, wx, wy, wm, ud1, ud2, ud3 = arm_rates_3r(
        t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, ix, iy, iz,
        a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D, kct, kco, wrench, sin, cos)
    fx, fy, fm, nx, ny, nm = port_node(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, sx, sy, sm,
                                       kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin)
    ax, ay, am, p_ext, p_port, p_diss = ipc_rates(vMx, vMy, vMt, kx, ky, km, fx, fy, fm, nx, ny, nm,
                                                  wx, wy, wm, vx, vy, w, bct, bco, bvt, bvo, im, ii)
    return (u1, u2, u3, ud1, ud2, ud3, vMx, vMy, vMt, ax, ay, am, nx, ny, nm,
            p_ext, p_port, p_diss)


def observables_3r(t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt,
                   ix, iy, iz, a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D,
                   mass, inertia, kct, kco, kvt, kvo, wrench, sin, cos):
    """End-effector pose [m, m, rad], W_ext + W_in [N, N, N m] and stored energy [J] of a
    side with a 3R arm at time t [s]."""
    x1, y1, x2, y2, x, y, th = arm3_pose(q1, q2, q3, a1, a2, a3, sin, cos)
    vx, vy, w = arm3_twist(u1, u2, u3, x1, y1, x2, y2, x, y)
    m11, m12, m13, m22, m23, m33 = arm3_mass_matrix(q2, q3, k11, k12, k13, k22, k23, k33, A, B, D, cos)
    wx, wy, wm = wrench(t, (x, y, th), (vx, vy, w))
    kinetic = arm3_kinetic_energy(m11, m12, m13, m22, m23, m33, u1, u2, u3)
    stored = stored_energy(kinetic, pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, x, y, th,
                           mass, inertia, kct, kco, kvt, kvo)
    return x, y, th, wx + ix, wy + iy, wm + iz, stored


# -- the remedies of issue 12: power coupling, wave averaging, drift compensation ------------
# Every port function below has port_node's parameters, so that one rates function serves
# them all: a power port reads the sample it receives, u = (ux, uy, um), as a force or a
# velocity instead of a wave, and ignores the wave constants.

def port_power_master(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, ux, uy, um,
                      kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin):
    """Port force f [N, N, N m] and node twist v_n of the master under power coupling: the
    channel holds the node with the force −u, u the slave's port force received, so
    F_kv + B_v (v_M − v_n) = f = −u gives v_n = v_M + (F_kv − f)/B_v (needs B_v > 0)."""
    ex, ey, em = spring_wrench(pMx, pMy, pMt, pnx, pny, pnt, kvt, kvo, sin)
    fx = -ux
    fy = -uy
    fm = -um
    return fx, fy, fm, vMx + (ex - fx) / bvt, vMy + (ey - fy) / bvt, vMt + (em - fm) / bvo


def port_power_slave(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, ux, uy, um,
                     kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin):
    """Port force f and node twist v_n of the slave under power coupling: the node moves at
    the master's node twist received, v_n = u, and f = F_kv + B_v (v_M − v_n)."""
    ex, ey, em = spring_wrench(pMx, pMy, pMt, pnx, pny, pnt, kvt, kvo, sin)
    return ex + bvt * (vMx - ux), ey + bvt * (vMy - uy), em + bvo * (vMt - um), ux, uy, um


def out_wave(fx, fy, fm, nx, ny, nm, sx, sy, sm, sg):
    """What a wave port sends: s⁺ = σ√(2/b) f − s⁻ [√W], eq. (11) or (12)."""
    return wave_component(fx, sx, sg), wave_component(fy, sy, sg), wave_component(fm, sm, sg)


def out_velocity(fx, fy, fm, nx, ny, nm, sx, sy, sm, sg):
    """What the master sends under power coupling: its node twist v_n [m/s, m/s, rad/s]."""
    return nx, ny, nm


def out_force(fx, fy, fm, nx, ny, nm, sx, sy, sm, sg):
    """What the slave sends under power coupling: its port force f [N, N, N m]."""
    return fx, fy, fm


def drift_correction(pMx, pMy, pMt, pnx, pny, pnt, Fx, Fy, Fm, tank, rx, ry, rm, kd, p_diss,
                     kvt, kvo, ibr, alpha, igate, tank_max, sin, fmin, fmax):
    """The tank-paid drift correction (docs/drift_compensation.md).

    The wanted node pose is p* = r + ibr·F, eq. (D5): r = p_other + F_other/b − L from the
    payload received (:func:`drift_reference`), F = ∫ f dt this side's port-force integral
    (Fx, Fy, Fm) and ibr = 1/b. The correction moves the k_v spring's anchor on the node at
    v_c = γ K_d (p* − p_n), eq. (D4), kd = K_d [1/s] (0 before a payload came). Its power
    into the side, P = −F_kv·v_c [W] (D6), is paid from the tank [J] while it is positive;
    γ = min(1, tank/E_gate), so the tank cannot cross zero (D7). The tank takes the fraction
    α of the dissipated power p_diss [W] and what a negative P returns, both faded out over
    the last E_gate below ``tank_max``; igate = 1/E_gate.

    Returns v_c [m/s, m/s, rad/s], the tank's rate [W] and the rate of the energy dissipated
    for good [W]: p_diss − (tank inflow) + (what a full tank refuses).
    """
    ex, ey, em = spring_wrench(pMx, pMy, pMt, pnx, pny, pnt, kvt, kvo, sin)
    cx = kd * (rx + Fx * ibr - pnx)
    cy = kd * (ry + Fy * ibr - pny)
    cm = kd * (rm + Fm * ibr - pnt)
    p_raw = -(ex * cx + ey * cy + em * cm)
    # γ fades the correction out over the last E_gate of the tank, whatever its power's sign:
    # continuous in the state, so that RK4's stages agree and the balance closes
    g = fmin(1.0, fmax(tank, 0.0) * igate)
    p_plus = fmax(g * p_raw, 0.0)
    p_minus = p_plus - g * p_raw
    inflow = fmin(1.0, fmax(tank_max - tank, 0.0) * igate) * (alpha * p_diss + p_minus)
    return g * cx, g * cy, g * cm, inflow - p_plus, p_diss + p_minus - inflow


def select(condition, a, b):
    """``a`` where ``condition`` holds, ``b`` elsewhere: numpy's ``where`` for floats."""
    return a if condition else b


def reduced_gain(kd, gain, where):
    """K_d [1/s] for a step taken again because it would overdraw the tank: a quarter of the
    one tried, and 0 once that is below 1e-3 of the gain (docs/drift_compensation.md)."""
    return where(kd < 1e-3 * gain, 0.0, 0.25 * kd)


def drift_reference(p_other, f_other, f_own, low, a, ib):
    """One component of r in eq. (D5), from the payload received: r = p_other + F_other/b − L
    with L ← L + a (Φ − L), Φ = (F_other + F_own)/b, a = min(1, h/τ) and ib = 1/b. Returns
    the new L and r [m or rad]."""
    phi = (f_other + f_own) * ib
    low = low + a * (phi - low)
    return low, p_other + f_other * ib - low


def sampling_loss(e_port, u0, u1, u2, o0, o1, o2, h):
    """The Jensen surplus of a step-averaged wave [J], eq. (D2): ∫½|s⁺|² dt − h½|s̄|², where
    ∫½|s⁺|² dt = ∫ f·v_n dt + h½|s⁻|² (eq. 4, s⁻ = u held over the step h [s]); e_port is
    the step's ∫ f·v_n dt [J] and o = s̄ the average sent."""
    return e_port + 0.5 * h * (u0 * u0 + u1 * u1 + u2 * u2) - 0.5 * h * (o0 * o0 + o1 * o1 + o2 * o2)


def arm_rates_3r(t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, ix, iy, iz,
                 a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D, kct, kco, wrench, sin, cos):
    """The arm's part of :func:`rates_3r`: end-effector twist, W_kc, W_ext + W_in and q̈."""
    x1, y1, x2, y2, x, y, th = arm3_pose(q1, q2, q3, a1, a2, a3, sin, cos)
    vx, vy, w = arm3_twist(u1, u2, u3, x1, y1, x2, y2, x, y)
    m11, m12, m13, m22, m23, m33 = arm3_mass_matrix(q2, q3, k11, k12, k13, k22, k23, k33, A, B, D, cos)
    h1, h2, h3 = arm3_coriolis(q2, q3, u1, u2, u3, A, B, D, sin)
    kx, ky, km = spring_wrench(pMx, pMy, pMt, x, y, th, kct, kco, sin)
    wx, wy, wm = wrench(t, (x, y, th), (vx, vy, w))
    wx = wx + ix
    wy = wy + iy
    wm = wm + iz
    ud1, ud2, ud3 = arm3_accelerations(x, y, x1, y1, x2, y2, m11, m12, m13, m22, m23, m33, h1, h2, h3,
                                       kx + wx, ky + wy, km + wm)
    return vx, vy, w, kx, ky, km, wx, wy, wm, ud1, ud2, ud3


def rates_3r_ext(t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt,
                 Fx, Fy, Fm, tank, ux, uy, um, ix, iy, iz, rx, ry, rm, kd,
                 a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D,
                 kct, kco, kvt, kvo, bct, bco, bvt, bvo, im, ii, sbt, sbo, gt, go, sg, ib,
                 ibr, alpha, igate, tank_max, port, out, wrench, sin, cos, fmin, fmax):
    """dy/dt of a 3R side with the remedies of issue 12, y = (q, q̇, p_M, v_M, p_n, work_ext,
    E_port, E_diss, ∫o dt, ∫f dt, tank): 25 states.

    ``port`` is :func:`port_node`, :func:`port_power_master` or :func:`port_power_slave` on the
    sample u received; ``out`` what the side sends (:func:`out_wave`, :func:`out_velocity`,
    :func:`out_force`), whose integral ∫o dt gives the step average; (rx, ry, rm) and kd the
    drift correction's reference and gain (:func:`drift_correction`), which moves p_n at
    v_n + v_c. With kd = 0 and alpha = 0 the first 18 rates are those of :func:`rates_3r`."""
    vx, vy, w, kx, ky, km, wx, wy, wm, ud1, ud2, ud3 = arm_rates_3r(
        t, q1, q2, q3, u1, u2, u3, pMx, pMy, pMt, ix, iy, iz,
        a1, a2, a3, k11, k12, k13, k22, k23, k33, A, B, D, kct, kco, wrench, sin, cos)
    fx, fy, fm, nx, ny, nm = port(pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt, ux, uy, um,
                                  kvt, kvo, bvt, bvo, sbt, sbo, gt, go, sg, ib, sin)
    ox, oy, om = out(fx, fy, fm, nx, ny, nm, ux, uy, um, sg)
    ax, ay, am, p_ext, p_port, p_diss = ipc_rates(vMx, vMy, vMt, kx, ky, km, fx, fy, fm, nx, ny, nm,
                                                  wx, wy, wm, vx, vy, w, bct, bco, bvt, bvo, im, ii)
    cx, cy, cm, p_tank, p_gone = drift_correction(pMx, pMy, pMt, pnx, pny, pnt, Fx, Fy, Fm, tank, rx, ry, rm,
                                                  kd, p_diss, kvt, kvo, ibr, alpha, igate, tank_max, sin, fmin, fmax)
    return (u1, u2, u3, ud1, ud2, ud3, vMx, vMy, vMt, ax, ay, am, nx + cx, ny + cy, nm + cm,
            p_ext, p_port, p_gone, ox, oy, om, fx, fy, fm, p_tank)
