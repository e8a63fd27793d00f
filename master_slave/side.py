"""One side of the teleoperator: arm + intrinsically passive controller + scattering port.

docs/model.md §3 (Fig. 2 of the paper, reconstructed):

    end effector ──k_c── virtual mass M_c ──(k_v ∥ b_v)── port node n ══ channel
                              │ b_c (to ground)

    arm:           M(q) q̈ + C q̇ = Jᵀ (W_kc + W_ext)                    eq. (9), (10)
    virtual mass:  M_c v̇_M = −W_kc − B_c v_M − f
    port node:     ṗ_n = v_n, with f and v_n from the scattering port   eq. (11), (12)

A :class:`Side` owns its state and advances it over one communication step h with the
wave received held constant, returning the wave it sends; it integrates with classical
Runge–Kutta 4 at an internal step of at most ``max_internal_step``. Alongside the state it
integrates three energy flows, so the balance
``stored(t) − stored(0) = work_ext − energy_port − energy_dissipated`` closes to the
integrator's accuracy.

The equations are those of :mod:`.equations`, called as functions; for the 3R arm a step
runs them as one generated straight-line function (:func:`generate_3r`), the same
operations in the same order, so the results are bit for bit those of the calls.
"""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import asdict, dataclass

from . import arm as _arm
from . import equations as eq
from .arm import PlanarArm
from .arm import STEP_TOLERANCE
from .codegen import Inliner, compile_source
from .models import NoContact, param
from .remedies import COUPLINGS, WAVE_SAMPLINGS, DriftCompensation, as_compensation, check_choice
from .scattering import MASTER, SLAVE, port_component, port_gains, wave_component

ROLES = {"master": MASTER, "slave": SLAVE}


@dataclass(frozen=True)
class IPCParameters:
    """Table 2 of the paper, the same on both sides.

    mass [kg], inertia [kg m²] of M_c; kc_t, kv_t [N/m] and kc_o, kv_o [N m/rad] of the
    springs k_c, k_v (K_t·I₂ and Λo); bc_t, bv_t [N s/m] and bc_o, bv_o [N m s/rad] of the
    dampers b_c, b_v (B_t·I₂ and Λ̂o).
    """

    mass: float = param(0.1, "kg", "mass of the virtual mass M_c (Table 2)", min=0.0, open_min=True)
    inertia: float = param(0.1, "kg.m2", "rotational inertia of M_c (Table 2)", min=0.0, open_min=True)
    kc_t: float = param(500.0, "N/m", "K_t of spring k_c (Table 2)", min=0.0)
    kc_o: float = param(500.0, "N.m/rad", "Λo of spring k_c (Table 2)", min=0.0)
    kv_t: float = param(500.0, "N/m", "K_t of spring k_v (Table 2)", min=0.0)
    kv_o: float = param(500.0, "N.m/rad", "Λo of spring k_v (Table 2)", min=0.0)
    bc_t: float = param(10.0, "N.s/m", "B_t of damper b_c, to ground (Table 2)", min=0.0)
    bc_o: float = param(10.0, "N.m.s/rad", "Λ̂o of damper b_c (Table 2)", min=0.0)
    bv_t: float = param(10.0, "N.s/m", "B_t of damper b_v, impedance matching: = b (Table 2)", min=0.0)
    bv_o: float = param(10.0, "N.m.s/rad", "Λ̂o of damper b_v (Table 2)", min=0.0)

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not math.isfinite(value) or value < 0.0 or (name in ("mass", "inertia") and value == 0.0):
                raise ValueError(f"IPC parameter {name} = {value} must be finite and "
                                 + ("positive" if name in ("mass", "inertia") else "non-negative"))


class Side:
    """Master or slave side stepped over communication steps of h [s].

    role: "master" (eq. 11, the operator acts on it) or "slave" (eq. 12, the environment);
    model: the operator or environment model giving W_ext; q0: initial joint angles [rad];
    b: wave impedance of the line [N s/m, same number on every component]; t0: start time
    [s]; arm: a :class:`PlanarArm` (default the 3R arm of Table 1); ipc: the
    :class:`IPCParameters` (default Table 2); max_internal_step: the longest RK4 step [s]
    within a communication step (default 1e-3; :func:`substeps_of`).

    The remedies of issue 12 (3R arm only; the defaults leave the side as it always was):
    wave_sampling "end" sends the wave at the end of the step, "average" its step average
    s̄ = (1/h)∫s⁺ dt, the Jensen surplus ∫½|s⁺|² dt − h½|s̄|² then counted as dissipated at
    the port; coupling "wave" (eq. 11, 12) or "power" (the master sends its node twist, the
    slave its port force, no transformation); compensation a :class:`DriftCompensation`
    (or True, or a dict of its fields) for the tank-paid drift correction; sends_payload
    integrates ∫f dt and gives :meth:`payload` for the other side's drift compensation even
    with none of them on this side.
    """

    N_ENERGY = 3  # work_ext, energy_port, energy_dissipated

    def __init__(self, role: str, model=None, q0=(0.0, 0.0, 0.0), h: float = 1e-3, *,
                 arm: PlanarArm | None = None, ipc: IPCParameters | None = None,
                 b: float = 10.0, t0: float = 0.0, max_internal_step: float = 1e-3,
                 wave_sampling: str = "end", coupling: str = "wave", compensation=None,
                 sends_payload: bool = False):
        if role not in ROLES:
            raise ValueError(f"role must be 'master' or 'slave', not {role!r}")
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"communication step must be positive and finite, not {h}")
        if not (b > 0.0 and math.isfinite(b)):
            raise ValueError(f"wave impedance b must be positive and finite, not {b}")
        self.role = role
        self.sign = ROLES[role]
        self.arm = arm or PlanarArm()
        self.ipc = ipc or IPCParameters()
        self.model = model if model is not None else NoContact()
        self.b = float(b)
        self.h = float(h)
        self.t0 = float(t0)
        self.substeps = substeps_of(self.h, max_internal_step)
        n = self.arm.n
        if len(q0) != n:
            raise ValueError(f"q0 needs {n} joint angles")
        self._n = n
        # where the parts of the state y sit: q, q̇, then p_M, v_M, p_n (the IPC), then energies
        self._Q, self._QD, self._IPC = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + 9)
        self.wave_sampling = check_choice("wave_sampling", wave_sampling, WAVE_SAMPLINGS)
        self.coupling = check_choice("coupling", coupling, COUPLINGS)
        self.compensation = as_compensation(compensation)
        # the other side's drift compensation needs this side's ∫f dt, a state of the remedies' step
        self.features = (wave_sampling != "end" or coupling != "wave" or self.compensation is not None
                         or bool(sends_payload))
        if self.features and self.arm._three is None:
            raise ValueError("wave_sampling, coupling, compensation and sends_payload need the 3R arm")
        if self.compensation is not None and coupling != "wave":
            raise ValueError("drift compensation works on the waves: it needs coupling 'wave'")
        if coupling == "power" and min(self.ipc.bv_t, self.ipc.bv_o) <= 0.0:
            raise ValueError("power coupling needs b_v > 0 on every component (the master's node)")
        self._link()
        self.steps = 0
        self.s_in = (0.0, 0.0, 0.0)
        self.w_in = (0.0, 0.0, 0.0)
        q = [float(v) for v in q0]
        pose = self.arm.forward_kinematics(q)
        check_start = getattr(self.model, "check_start", None)
        if check_start is not None:      # a model that cannot start everywhere says why
            check_start(pose)
        # q, q̇, p_M, v_M, p_n (the port node is massless: no velocity state), energy flows
        self.y = q + [0.0] * n + list(pose) + [0.0] * 3 + list(pose) + [0.0] * self.N_ENERGY
        if self.features:
            # ∫o dt (the output's integral over the step), ∫f dt, the tank [J]
            self.y += [0.0] * 6 + [self.compensation.tank0 if self.compensation else 0.0]
            self.reference = None            # r of eq. (D5) from the last payload
            self.offset = (0.0, 0.0, 0.0)    # L, the low-passed offset Φ [m, m, rad]
            self.payload_delay = 0.0         # now − the payload's send time [s]
            self.sampling_loss = 0.0         # Σ (∫½|s⁺|² dt − h½|s̄|²) [J]
        self.stored0 = self.stored_energy()
        self._check_start()

    def _check_start(self) -> None:
        """ValueError when what the side puts out at its start is not finite: parameters each
        in range that the arithmetic cannot carry together (b = 5e-324 divides the waves by
        zero, a link of 1e300 m stores an infinite energy) would send NaN from t0 and fail
        only at the first step."""
        values = dict(zip(self.OBSERVED, self.observe()))
        values.update(zip(("s_out_x", "s_out_y", "s_out_theta"), self.wave_out()))
        bad = next((name for name, v in values.items() if not math.isfinite(v)), None)
        if bad is not None:
            raise ValueError(f"the {self.role} side's {bad} at the start is {values[bad]}: its parameters are beyond "
                             "what double arithmetic carries (a value near 0 or near 1e308)")

    # the equations bound to this side's constants and model, rebuilt after unpickling
    _LINKED = ("_wrench", "_is_3r", "_port_node", "_sent_wave", "_ipc_rates", "_stored_energy",
               "_rates_3r", "_observables_3r", "_advance", "_observe", "_rates_ext", "_advance_ext",
               "_port_ext", "_out_ext")

    def _link(self) -> None:
        self._wrench = self.model.wrench
        k = self._constants()
        self._port_node = _bind(eq.port_node, k, sin=math.sin)
        self._sent_wave = _bind(eq.sent_wave, k, sin=math.sin)
        self._ipc_rates = _bind(eq.ipc_rates, k)
        self._stored_energy = _bind(eq.stored_energy, k)
        self._is_3r = self.arm._three is not None
        if self._is_3r:
            fixed = dict(wrench=self._wrench, sin=math.sin, cos=math.cos)
            self._rates_3r = _bind(eq.rates_3r, k, **fixed)
            self._observables_3r = _bind(eq.observables_3r, k, **fixed)
            make = generate_3r()
            self._advance, self._observe = make(self._wrench, **{p: k[p] for p in make.constants})
        else:
            self._advance, self._observe = self._advance_readable, self._observe_readable
        if self.features:
            self._link_features(k)

    def _link_features(self, k: dict) -> None:
        port, out = feature_functions(self.coupling, self.role)
        fixed = dict(wrench=self._wrench, sin=math.sin, cos=math.cos, fmin=min, fmax=max)
        self._port_ext = _bind(port, k, sin=math.sin)
        self._out_ext = _bind(out, k)
        self._rates_ext = _bind(eq.rates_3r_ext, k, port=port, out=out, **fixed)
        make = generate_3r_ext(port, out)
        self._advance_ext = make(self._wrench, **{p: k[p] for p in make.constants})

    def __getstate__(self):
        return {key: v for key, v in self.__dict__.items() if key not in self._LINKED}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._link()

    # -- time ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """t_k = t0 + k·h [s], from the step counter (docs/model.md §10)."""
        return self.t0 + self.steps * self.h

    # -- right-hand side ----------------------------------------------------------------
    def _constants(self) -> dict:
        """The constants of :mod:`.equations`, by the names of their parameters."""
        p = self.ipc
        sg, ib, sbt, gt = port_gains(p.bv_t, self.b, self.sign)
        _, _, sbo, go = port_gains(p.bv_o, self.b, self.sign)
        k = dict(kct=p.kc_t, kco=p.kc_o, kvt=p.kv_t, kvo=p.kv_o, bct=p.bc_t, bco=p.bc_o, bvt=p.bv_t, bvo=p.bv_o,
                 mass=p.mass, inertia=p.inertia, im=1.0 / p.mass, ii=1.0 / p.inertia,
                 sg=sg, ib=ib, sbt=sbt, sbo=sbo, gt=gt, go=go)
        if self.arm._three is not None:
            k.update(zip(ARM3_CONSTANTS, self.arm._three))
        c = getattr(self, "compensation", None) or DriftCompensation()
        k.update(alpha=c.alpha if self.compensation else 0.0, igate=1.0 / c.tank_gate, tank_max=c.tank_max,
                 ibr=1.0 / self.b)
        return k

    def _rates(self, t, y, s_in, w_in):
        """dy/dt at time t [s] holding the wave s_in and the external wrench w_in."""
        if self._is_3r:
            return self._rates_3r(t, *y[:N_3R], *s_in, *w_in)
        q, qd = y[self._Q], y[self._QD]
        pMx, pMy, pMt, vMx, vMy, vMt, pnx, pny, pnt = y[self._IPC]
        pose, tw, ctx = self.arm.evaluate(q, qd)
        kx, ky, km = eq.spring_wrench(pMx, pMy, pMt, *pose, self.ipc.kc_t, self.ipc.kc_o, math.sin)
        wx, wy, wm = self._wrench(t, pose, tw)
        wx, wy, wm = wx + w_in[0], wy + w_in[1], wm + w_in[2]
        qdd = self.arm.accelerations(ctx, (kx + wx, ky + wy, km + wm))
        fx, fy, fm, nx, ny, nm = self._port_node(*y[self._IPC], *s_in)
        ax, ay, am, p_ext, p_port, p_diss = self._ipc_rates(vMx, vMy, vMt, kx, ky, km, fx, fy, fm,
                                                            nx, ny, nm, wx, wy, wm, *tw)
        return qd + qdd + [vMx, vMy, vMt, ax, ay, am, nx, ny, nm, p_ext, p_port, p_diss]

    def derivatives(self, t: float, y) -> list[float]:
        """dy/dt of the state y = (q, q̇, p_M, v_M, p_n, work_ext, E_port, E_diss)."""
        return list(self._rates(t, y, self.s_in, self.w_in))

    # -- stepping -----------------------------------------------------------------------
    def _advance_readable(self, y, t, dt, substeps, s_in, w_in):
        """``substeps`` RK4 steps of dt [s] from y at t [s]; the new state and the wave sent.
        The generated 3R step does the same operations (tests/test_generated_side.py)."""
        y = _rk4(lambda t, y: self._rates(t, y, s_in, w_in), y, t, dt, substeps)
        return y, self._sent_wave(*y[self._IPC], *s_in)

    def wave_out(self) -> tuple[float, float, float]:
        """The wave s⁺ this side sends now [√W], from its state and the wave it holds (under
        power coupling: the master's node twist, the slave's port force)."""
        if self.features:
            return self._output_at(self.y, self.s_in)
        return self._sent_wave(*self.y[self._IPC], *self.s_in)

    def step(self, s_in=None, w_in=None, payload=None) -> tuple[float, float, float]:
        """Advance one communication step from t_k to t_{k+1} holding the received wave
        s⁻ = s_in [√W] (and an external wrench w_in [N, N m] added to W_ext) constant;
        return the wave sent at t_{k+1} (its step average with wave_sampling "average").
        payload: what the other side's :meth:`payload` sent with the sample, or None; read
        only by the drift compensation."""
        if s_in is not None:
            self.s_in = (float(s_in[0]), float(s_in[1]), float(s_in[2]))
        if w_in is not None:
            self.w_in = (float(w_in[0]), float(w_in[1]), float(w_in[2]))
        saved = (self.reference, self.offset, self.payload_delay, self.sampling_loss) if self.features else None
        try:
            if self.features:
                y, wave = self._step_features(payload)
            else:
                y, wave = self._advance(self.y, self.time, self.h / self.substeps, self.substeps,
                                        self.s_in, self.w_in)
        except (ValueError, OverflowError, ZeroDivisionError) as err:
            # math's sin and cos refuse an infinite angle: the state ran away within the step;
            # a determinant of masses near 0 underflows to 0 (numpy, on the batch, gives inf)
            if str(err) not in MATH_ERRORS:
                raise
            y = None
        if y is None or not math.isfinite(sum(y)):      # a NaN or an infinity anywhere spoils the sum
            # the state stays that of t_k: an FMU's outputs after a failed step are those of
            # its last successful time, and a run stopped here records t_k as it was
            if saved is not None:
                self.reference, self.offset, self.payload_delay, self.sampling_loss = saved
            raise not_finite(self.role, self.t0 + (self.steps + 1) * self.h)
        self.y = y
        self.steps += 1
        return wave

    # -- the remedies of issue 12 -------------------------------------------------------
    def _output_at(self, y, u_in):
        """What the side sends from state y holding the sample u_in: s⁺, or v_n or f."""
        port = self._port_ext(*y[6:15], *u_in)
        return self._out_ext(*port, *u_in)

    def _step_features(self, payload):
        """One step with the remedies on: the drift reference from the payload, the extended
        RK4 step, the output sampled at the end or averaged, the Jensen surplus moved from
        the port to the dissipated energy (docs/drift_compensation.md, eq. D2)."""
        h, u = self.h, self.s_in
        kd = 0.0
        if self.compensation is not None and payload is not None:
            kd = self.compensation.gain
            self.reference = self._drift_reference(payload)
        ref = self.reference if self.reference is not None else (0.0, 0.0, 0.0)
        y0 = list(self.y)                            # the state of t_k, kept until the step succeeds
        y0[18] = y0[19] = y0[20] = 0.0               # ∫o dt over this step only
        port0 = y0[16]
        y = self._advance_ext(y0, self.time, h / self.substeps, self.substeps, u, self.w_in, ref, kd)
        while y[24] < 0.0 and kd > 0.0:
            # the fade γ of eq. (D7) is exact in continuous time only: a step that would overdraw
            # the tank is taken again with less correction, and at kd = 0 the tank only fills
            kd = eq.reduced_gain(kd, self.compensation.gain, eq.select)
            y = self._advance_ext(y0, self.time, h / self.substeps, self.substeps, u, self.w_in, ref, kd)
        if self.wave_sampling == "average":
            out = (y[18] / h, y[19] / h, y[20] / h)
            if self.coupling == "wave":
                # ∫½|s⁺|² dt = ∫ f·v_n dt + h½|s⁻|² (eq. 4, s⁻ held); the channel gets h½|s̄|²
                loss = eq.sampling_loss(y[16] - port0, *u, *out, h)
                y[16] -= loss
                y[17] += loss
                self.sampling_loss += loss
        else:
            out = self._output_at(y, u)
        return y, out

    def _drift_reference(self, payload):
        """r of eq. (D5), held over the step: p* = r + F_own/b with r = p_other + F_other/b − L,
        L ← L + (h/τ)(Φ − L) the low-pass of Φ = (F_other + F_own)/b at t_k (L = Φ for τ = 0)."""
        ib, y, a = 1.0 / self.b, self.y, self.lowpass_factor()
        self.offset, ref = zip(*(eq.drift_reference(payload[1 + i], payload[4 + i], y[21 + i], self.offset[i], a, ib)
                                 for i in range(3)))
        self.payload_delay = self.time - payload[0]
        return ref

    def lowpass_factor(self) -> float:
        """a = min(1, h/τ) of the low-pass of eq. (D5), 1 for τ = 0 (the drift compensation's)."""
        tau = self.compensation.drift_time
        return min(1.0, self.h / tau) if tau > 0.0 else 1.0

    def _advance_ext_readable(self, y, t, dt, substeps, u_in, w_in, ref, kd):
        """``substeps`` RK4 steps of the 25 states of :func:`~.equations.rates_3r_ext`; the
        generated form (:func:`generate_3r_ext`) does the same operations."""
        return _rk4(lambda t, y: self._rates_ext(t, *y[:N_3R], *y[21:25], *u_in, *w_in, *ref, kd),
                    y, t, dt, substeps)

    def payload(self):
        """What this side sends with its sample for the other side's drift compensation: (t
        [s], p_n [m, m, rad], ∫f dt [N s, N s, N m s]) at the end of the step just taken;
        None when the remedies are off."""
        if not self.features:
            return None
        y = self.y
        return (self.time, y[12], y[13], y[14], y[21], y[22], y[23])

    @property
    def tank_energy(self) -> float:
        """Energy in the drift compensation's tank [J], never negative; 0 without one."""
        return self.y[24] if self.features else 0.0

    # -- observations ---------------------------------------------------------------------
    @property
    def q(self):
        """Joint angles q [rad], a list (a copy)."""
        return self.y[:self._n]

    @property
    def qd(self):
        """Joint rates q̇ [rad/s], a list (a copy)."""
        return self.y[self._n:2 * self._n]

    @property
    def mass_pose(self):
        """Pose p_M of the virtual mass M_c (x [m], y [m], θ [rad]) (docs/model.md §3)."""
        return tuple(self.y[2 * self._n:2 * self._n + 3])

    @property
    def mass_twist(self):
        """Twist v_M of the virtual mass M_c (ẋ [m/s], ẏ [m/s], ω [rad/s])."""
        return tuple(self.y[2 * self._n + 3:2 * self._n + 6])

    @property
    def node_pose(self):
        """Pose p_n of the massless port node n (x [m], y [m], θ [rad]), ṗ_n = v_n (eq. 11/12)."""
        return tuple(self.y[2 * self._n + 6:2 * self._n + 9])

    def ee_pose(self):
        """End-effector pose (x [m], y [m], θ [rad]), angle not wrapped."""
        return self.arm.forward_kinematics(self.q)

    def ee_twist(self):
        """End-effector twist (ẋ [m/s], ẏ [m/s], ω [rad/s]) = J(q) q̇ now."""
        return self.arm.ee_twist(self.q, self.qd)

    def external_wrench(self):
        """W_ext on the end effector now: the model's wrench plus the external input."""
        w = self.model.wrench(self.time, self.ee_pose(), self.ee_twist())
        return tuple(a + b for a, b in zip(w, self.w_in))

    def port(self):
        """Port force f [N, N, N m] and node twist v_n [m/s, m/s, rad/s] now (eq. 11/12)."""
        fx, fy, fm, nx, ny, nm = self._port_node(*self.y[self._IPC], *self.s_in)
        return (fx, fy, fm), (nx, ny, nm)

    def stored_energy(self) -> float:
        """Kinetic energy of arm and M_c plus the potentials of k_c and k_v [J], and the
        drift compensation's tank when the remedies are on."""
        y = self.y
        pose, _, ctx = self.arm.evaluate(y[self._Q], y[self._QD])
        return self._stored(y, pose, ctx) + self.tank_energy

    def _stored(self, y, pose, ctx) -> float:
        """stored_energy() of state y from the arm's pose and evaluate() context."""
        return self._stored_energy(self.arm.kinetic_energy_of(ctx, y[self._QD]), *y[self._IPC], *pose)

    def energies(self) -> dict[str, float]:
        """stored [J]; work_ext: work done on the arm by the operator or environment;
        port: energy delivered into the channel, ∫ f·v_n dt; dissipated: in b_c and b_v."""
        w, e_port, e_diss = self.y[2 * self._n + 9:2 * self._n + 9 + self.N_ENERGY]
        return {"stored": self.stored_energy(), "work_ext": w, "port": e_port, "dissipated": e_diss}

    OBSERVED = ("ee_x", "ee_y", "ee_theta", "fx", "fy", "m",
                "energy_stored", "energy_dissipated", "energy_port", "work")

    def observe(self) -> tuple[float, ...]:
        """The values of :attr:`OBSERVED` now: end-effector pose [m, m, rad], W_ext [N, N,
        N m], stored, dissipated and port energy and the work of W_ext [J]."""
        if self.features:
            obs = self._observe(self.y[:18], self.time, self.w_in)
            return obs[:6] + (obs[6] + self.y[24],) + obs[7:]
        return self._observe(self.y, self.time, self.w_in)

    def _observe_readable(self, y, t, w_in):
        """observe() of state y at time t [s]; the generated 3R form does the same operations."""
        if self._is_3r:
            obs = self._observables_3r(t, *y[:N_3R], *w_in)
        else:
            pose, tw, ctx = self.arm.evaluate(y[self._Q], y[self._QD])
            w = self._wrench(t, pose, tw)
            obs = (*pose, w[0] + w_in[0], w[1] + w_in[1], w[2] + w_in[2], self._stored(y, pose, ctx))
        return (*obs, y[-1], y[-2], y[-3])

    def balance_residual(self) -> float:
        """stored(t) − stored(0) − (work_ext − port − dissipated) [J]: zero for exact
        integration, eq. (2) for this side."""
        e = self.energies()
        return e["stored"] - self.stored0 - (e["work_ext"] - e["port"] - e["dissipated"])

    # -- state (for FMU get/set state) ----------------------------------------------------
    def get_state(self) -> dict:
        """The side's state, JSON-ready: y, the step count, the wave and wrench held, and with the
        remedies their drift reference, offset, payload delay and sampling loss;
        :meth:`set_state` restores it bit for bit."""
        state = {"y": list(self.y), "steps": self.steps, "s_in": list(self.s_in), "w_in": list(self.w_in)}
        if self.features:
            state["remedies"] = {"reference": list(self.reference) if self.reference is not None else None,
                                 "offset": list(self.offset), "payload_delay": self.payload_delay,
                                 "sampling_loss": self.sampling_loss}
        return state

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` dict into a side built with the same settings;
        ValueError for a state vector of another length."""
        y = [float(v) for v in state["y"]]
        if len(y) != len(self.y):
            raise ValueError("state vector of the wrong length")
        self.y = y
        self.steps = int(state["steps"])
        self.s_in = tuple(float(v) for v in state["s_in"])
        self.w_in = tuple(float(v) for v in state["w_in"])
        if "remedies" in state:
            r = state["remedies"]
            self.reference = tuple(float(v) for v in r["reference"]) if r["reference"] is not None else None
            self.offset = tuple(float(v) for v in r["offset"])
            self.payload_delay = float(r["payload_delay"])
            self.sampling_loss = float(r["sampling_loss"])


# what math says of an infinite argument, and Python of a float divided by 0
MATH_ERRORS = ("math domain error", "math range error", "float division by zero")


class NotFinite(ValueError):
    """A side's state is no longer finite: its parameters are unstable, or the step too long."""


MAX_SUBSTEPS = 1_000_000      # RK4 substeps a communication step may take: more is refused, not run for hours


def substeps_of(h: float, max_internal_step: float) -> int:
    """The RK4 substeps of a communication step h [s] that keep each at most
    ``max_internal_step`` [s] (docs/model.md §10): at least one.

    Raises
    ------
    ValueError
        When that is more than MAX_SUBSTEPS (a step that would run for hours, or a count
        beyond any integer).
    """
    ratio = h / max_internal_step
    if not ratio <= MAX_SUBSTEPS:
        # seven digits: a count just past the limit (1 000 500) read as the limit itself at three
        raise ValueError(f"a step of {h:g} s needs {ratio:.7g} RK4 substeps of at most {max_internal_step:g} s; "
                         f"the limit is {MAX_SUBSTEPS:g}")
    return max(1, math.ceil(ratio - STEP_TOLERANCE))


def not_finite(role: str, t: float) -> NotFinite:
    """The error of the ``role`` side whose state stopped being finite by time t [s]: the one
    message every engine reports (the FMUs, run_python, the batched engine)."""
    return NotFinite(f"the {role} side's state is no longer finite at t = {t:g} s "
                     "(unstable parameters or too long a step?)")


def _rk4(f, y, t, dt, substeps):
    """``substeps`` classical Runge–Kutta steps of dt [s] of dy/dt = f(t, y) from y at t [s];
    the generated steps do the same operations in the same order."""
    half, sixth = 0.5 * dt, dt / 6.0
    for j in range(substeps):
        ts = t + j * dt
        k1 = f(ts, y)
        k2 = f(ts + half, [a + half * d for a, d in zip(y, k1)])
        k3 = f(ts + half, [a + half * d for a, d in zip(y, k2)])
        # the left limit of t + dt: a switch at a communication point (the operator
        # letting go at t = 2 s) then falls between two steps, not inside one
        k4 = f(math.nextafter(ts + dt, -math.inf), [a + dt * d for a, d in zip(y, k3)])
        y = [a + sixth * (d1 + 2.0 * (d2 + d3) + d4) for a, d1, d2, d3, d4 in zip(y, k1, k2, k3, k4)]
    return y


def _bind(func, constants: dict, **fixed):
    """``func`` of :mod:`.equations` with its constant parameters bound by name."""
    names = inspect.signature(func).parameters
    return functools.partial(func, **{n: v for n, v in constants.items() if n in names}, **fixed)


# -- the generated 3R step ----------------------------------------------------------------
ARM3_CONSTANTS = ("k11", "k12", "k13", "k22", "k23", "k33", "A", "B", "D", "a1", "a2", "a3")
N_3R = 15                      # q, q̇, p_M, v_M, p_n of a 3R side: the states its equations take
STATE_3R = ("q1", "q2", "q3", "u1", "u2", "u3", "pMx", "pMy", "pMt", "vMx", "vMy", "vMt",
            "pnx", "pny", "pnt")
INLINED = (_arm.arm3_pose, _arm.arm3_twist, _arm.arm3_mass_matrix, _arm.arm3_coriolis,
           _arm.arm3_accelerations, _arm.arm3_kinetic_energy, port_component, wave_component,
           eq.spring_wrench, eq.spring_energies, eq.port_node, eq.sent_wave, eq.ipc_rates, eq.stored_energy,
           eq.arm_rates_3r, eq.rates_3r, eq.observables_3r)


@functools.cache
def generate_3r(observed: bool = False):
    """``make(wrench, **constants) -> (advance, observe)``: the 3R side's
    :meth:`Side._advance_readable` and :meth:`Side._observe_readable` with every call of
    :mod:`.equations` inlined (:mod:`.codegen`), generated once per process.
    ``make.constants`` names the constants it takes, ``make.source`` is its source.

    With ``observed`` (the batch's), make returns a third function, ``advance_observed``:
    advance, which also returns what observe gives of the state it starts from (its first
    substep unrolled after observe's lines, which then compute once what both do: the
    batch's rows). Both then return last the sum of the new state's values, in their order,
    whose finiteness is :meth:`Side.step`'s test (``sum(y)``), made while they are at hand."""
    inl = Inliner(INLINED)
    variables = {"t", *STATE_3R, "sx", "sy", "sm", "ix", "iy", "iz", "wrench", "sin", "cos"}
    params = {f: list(inspect.signature(f).parameters) for f in (eq.rates_3r, eq.observables_3r, eq.sent_wave)}
    constants = sorted({p for ps in params.values() for p in ps} - variables)
    generated = {"y", "dt", "substeps", "s_in", "w_in", "half", "sixth", "j", "ts", "t_half", "t_end",
                 "nextafter", "inf", "P15", "P16", "P17"}
    if generated & set(constants):
        raise RuntimeError(f"constants named like the generated step's own variables: {generated & set(constants)}")

    def call(func, t, state, targets):
        given = {"t": t, **dict(zip(STATE_3R, state))}
        return inl.call(func, [given.get(p, p) for p in params[func]], targets)

    # Y state, Z the state a stage evaluates at, K the stage rates: _advance_readable's
    # y, the lists it builds, k1 … k4 (the energies are not an input of the rates)
    Y = [f"Y{i}" for i in range(18)]
    Z = [f"Z{i}" for i in range(15)]
    K = [[f"K{s}_{i}" for i in range(18)] for s in range(1, 5)]
    adv = ["half = 0.5 * dt", "sixth = dt / 6.0", "sx, sy, sm = s_in", "ix, iy, iz = w_in",
           f"{', '.join(Y)} = y", "for j in range(substeps):"]
    loop = ["ts = t + j * dt", "t_half = ts + half", "t_end = nextafter(ts + dt, -inf)"]
    loop += call(eq.rates_3r, "ts", Y, K[0])
    loop += [f"{z} = {y} + half * {k}" for z, y, k in zip(Z, Y, K[0])]
    loop += call(eq.rates_3r, "t_half", Z, K[1])
    loop += [f"{z} = {y} + half * {k}" for z, y, k in zip(Z, Y, K[1])]
    loop += call(eq.rates_3r, "t_half", Z, K[2])
    loop += [f"{z} = {y} + dt * {k}" for z, y, k in zip(Z, Y, K[2])]
    loop += call(eq.rates_3r, "t_end", Z, K[3])
    loop += [f"{y} = {y} + sixth * ({k1} + 2.0 * ({k2} + {k3}) + {k4})" for y, k1, k2, k3, k4 in zip(Y, *K)]
    # the batch's steps also hand on the sum of the new state (observed)
    sent = call(eq.sent_wave, "t", Y, ["O0", "O1", "O2"]) + ([f"total = {' + '.join(Y)}"] if observed else [])
    state, total = f"[{', '.join(Y)}], (O0, O1, O2)", ", total" if observed else ""
    observables = call(eq.observables_3r, "t", Y, [f"R{i}" for i in range(7)])
    obs = ["ix, iy, iz = w_in", f"{', '.join(Y)} = y"] + observables
    obs += ["return (R0, R1, R2, R3, R4, R5, R6, Y17, Y16, Y15)"]
    functions = [("advance(y, t, dt, substeps, s_in, w_in)",
                  adv + ["    " + line for line in loop] + sent + [f"return {state}{total}"]),
                 ("observe(y, t, w_in)", obs)]
    if observed:
        first = adv[:-1] + observables + ["P15 = Y15", "P16 = Y16", "P17 = Y17", "j = 0"] + loop
        again = ["for j in range(1, substeps):"] + ["    " + line for line in loop]
        ret = f"return {state}, (R0, R1, R2, R3, R4, R5, R6, P17, P16, P15){total}"
        functions.append(("advance_observed(y, t, dt, substeps, s_in, w_in)", first + again + sent + [ret]))
    source = "\n".join([f"def make(wrench, {', '.join(constants)}):"]
                       + [line for head, body in functions
                          for line in [f"    def {head}:"] + ["        " + b for b in body]]
                       + [f"    return {', '.join(head.split('(')[0] for head, _ in functions)}", ""])
    namespace = dict(inl.namespace, sin=math.sin, cos=math.cos, nextafter=math.nextafter, inf=math.inf)
    make = compile_source(source, "make", f"<generated {__name__}.generate_3r>", namespace)
    make.constants = tuple(constants)
    make.source = source
    return make


# -- the generated 3R step with the remedies of issue 12 -------------------------------------
STATE_EXT = STATE_3R + ("Fx", "Fy", "Fm", "tank")
STATE_EXT_INDEX = tuple(range(15)) + (21, 22, 23, 24)      # where they sit in the 25 states
N_EXT = 25
INLINED_EXT = INLINED + (eq.port_power_master, eq.port_power_slave, eq.out_wave, eq.out_velocity,
                         eq.out_force, eq.drift_correction, eq.arm_rates_3r, eq.rates_3r_ext)


def feature_functions(coupling: str, role: str):
    """The port and output functions of :func:`~.equations.rates_3r_ext` for a coupling
    ("wave", "power") and a role ("master", "slave")."""
    if coupling == "wave":
        return eq.port_node, eq.out_wave
    if role == "master":
        return eq.port_power_master, eq.out_velocity
    return eq.port_power_slave, eq.out_force


@functools.cache
def generate_3r_ext(port, out):
    """``make(wrench, **constants) -> advance``: :meth:`Side._advance_ext_readable` with
    :func:`~.equations.rates_3r_ext` on ``port`` and ``out`` inlined, generated once per
    process and pair. ``make.constants`` names the constants it takes, ``make.source`` is
    its source."""
    inl = Inliner(INLINED_EXT)
    names = list(inspect.signature(eq.rates_3r_ext).parameters)
    variables = {"t", *STATE_EXT, "ux", "uy", "um", "ix", "iy", "iz", "rx", "ry", "rm", "kd", "port", "out",
                 "wrench", "sin", "cos", "fmin", "fmax"}
    constants = sorted(set(names) - variables)
    generated = {"y", "dt", "substeps", "u_in", "w_in", "ref", "half", "sixth", "j", "ts", "t_half", "t_end",
                 "nextafter", "inf"}
    if generated & set(constants):
        raise RuntimeError(f"constants named like the generated step's own variables: {generated & set(constants)}")
    Y = [f"Y{i}" for i in range(N_EXT)]
    Z = [f"Z{i}" for i in range(N_EXT)]
    K = [[f"K{s}_{i}" for i in range(N_EXT)] for s in range(1, 5)]

    def stage(t, state, targets):
        given = {"t": t, "port": port.__name__, "out": out.__name__,
                 **{v: state[i] for v, i in zip(STATE_EXT, STATE_EXT_INDEX)}}
        return inl.call(eq.rates_3r_ext, [given.get(p, p) for p in names], targets)

    def step_to(weight, k):
        # only the stage states the rates read; the others are never used
        return [f"{Z[i]} = {Y[i]} + {weight} * {k[i]}" for i in STATE_EXT_INDEX]

    loop = ["ts = t + j * dt", "t_half = ts + half", "t_end = nextafter(ts + dt, -inf)"]
    loop += stage("ts", Y, K[0]) + step_to("half", K[0]) + stage("t_half", Z, K[1]) + step_to("half", K[1])
    loop += stage("t_half", Z, K[2]) + step_to("dt", K[2]) + stage("t_end", Z, K[3])
    loop += [f"{y} = {y} + sixth * ({k1} + 2.0 * ({k2} + {k3}) + {k4})" for y, k1, k2, k3, k4 in zip(Y, *K)]
    adv = ["half = 0.5 * dt", "sixth = dt / 6.0", "ux, uy, um = u_in", "ix, iy, iz = w_in", "rx, ry, rm = ref",
           f"{', '.join(Y)} = y", "for j in range(substeps):"] + ["    " + line for line in loop]
    adv += [f"return [{', '.join(Y)}]"]
    source = "\n".join([f"def make(wrench, {', '.join(constants)}):",
                        "    def advance(y, t, dt, substeps, u_in, w_in, ref, kd):"]
                       + ["        " + line for line in adv] + ["    return advance", ""])
    namespace = dict(inl.namespace, sin=math.sin, cos=math.cos, fmin=min, fmax=max, nextafter=math.nextafter,
                     inf=math.inf)
    make = compile_source(source, "make", f"<generated {__name__}.generate_3r_ext {port.__name__} {out.__name__}>",
                          namespace)
    make.constants = tuple(constants)
    make.source = source
    return make


# Generated now, while this module's sources can be read: an FMU's copy of them may be gone
# by the time the first side is built (a host that ran another FMU of the same build and
# removed its folder leaves the modules imported, their files deleted).
generate_3r()
