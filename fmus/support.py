"""What the three FMU slave classes share: variable declaration with units, the model
structure PythonFMU does not write, FMU state that includes the physics, and the wrapper of
a teleoperator side.

This module imports no physics: the FMU scripts hand it the physics package they loaded
(the source tree's, or the private copy bundled in the FMU), so it works in both.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

# unit name -> SI base-unit exponents (FMI 2.0 §2.2.2)
UNITS = {
    "m": {"m": 1}, "rad": {"rad": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "sqrt(W)": {},   # wave variables: W^½ has no integer exponents
}

OPERATOR_MODELS = {0: "none", 1: "wrench", 2: "hand"}
ENVIRONMENT_MODELS = {0: "none", 1: "wall", 2: "bolt", 3: "handle"}


class TeleopSlave(Fmi2Slave):
    """Base of MasterSide, SlaveSide and Channel."""

    author = "ipc-teleop"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=6.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._units = {}
        self._outputs = []
        self.start_time = 0.0
        # outputs come in groups computed at most once per communication point, and only
        # when read: a run that records every tenth point pays for the rest only in waves
        self._groups = {}                 # group -> function returning its values
        self._cache = {}                  # group -> values at the current point
        self._fast = {}                   # value reference -> (group, index) or a getter

    # -- declarations ---------------------------------------------------------------------
    def _declare(self, var, value, unit):
        setattr(self, var.local_name, value)
        self.register_variable(var)
        if unit:
            if unit not in UNITS:
                raise ValueError(f"unit {unit!r} has no definition")
            self._units[var.name] = unit

    def parameter(self, name, value, unit="", description=""):
        """A fixed parameter: Integer for an int value, String for a str, else Real."""
        kind = Integer if isinstance(value, int) else String if isinstance(value, str) else Real
        self._declare(kind(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                           description=description), value, unit if kind is Real else "")

    def input(self, name, unit="", description=""):
        self._declare(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                           description=description), 0.0, unit)

    def output(self, name, unit="", description="", group=None, index=0):
        """An output read from ``group``'s values at ``index`` (see :meth:`outputs_of`)."""
        # initial=exact: without it PythonFMU's model description fails fmpy validate
        var = Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact, description=description,
                   getter=lambda: self._value(group, index))
        self.register_variable(var)
        if unit:
            self._units[name] = unit
        self._outputs.append(name)
        self._fast[var.value_reference] = (group, index)

    def outputs_of(self, group, compute, declarations):
        """Declare the outputs (name, unit, description) that ``compute()`` returns, in order."""
        self._groups[group] = compute
        for i, (name, unit, description) in enumerate(declarations):
            self.output(name, unit, description, group, i)

    def _value(self, group, index):
        values = self._cache.get(group)
        if values is None:
            values = self._cache[group] = self._groups[group]()
        return values[index]

    def invalidate(self):
        """The physics moved on: every output group is stale."""
        self._cache.clear()

    def get_real(self, vrs):
        # PythonFMU's own loop checks types and calls a lambda per variable; the orchestrator
        # calls this once per component and step, so it is worth the shortcut
        out = []
        cache, fast = self._cache, self._fast
        for vr in vrs:
            where = fast.get(vr)
            if where is None:
                out.append(float(self.vars[vr].getter()))
                continue
            group, index = where
            values = cache.get(group)
            if values is None:
                values = cache[group] = self._groups[group]()
            out.append(values[index])
        return out

    def set_real(self, vrs, values):
        # inputs and Real parameters are plain attributes of this object: set them directly
        names = self.__dict__.get("_real_names")
        if names is None:
            names = self._real_names = {vr: v.local_name for vr, v in self.vars.items()
                                        if isinstance(v, Real) and v.setter is not None}
        d = self.__dict__
        for vr, value in zip(vrs, values):
            try:
                d[names[vr]] = value
            except KeyError:
                raise TypeError(f"variable with valueReference={vr} is not a settable Real") from None

    # -- model description ------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        """PythonFMU's description plus units and the outputs' dependencies.

        Every output is sampled at the end of doStep (and when initialization ends), from the
        inputs held over the step just taken; none changes when an input is set between two
        steps. So no output depends on an input at the same communication point: each is
        listed with an empty dependency list, and an importer sees no algebraic loop.
        """
        root = super().to_xml(model_options)
        if self._units:
            units = Element("UnitDefinitions")
            for name in sorted(set(self._units.values())):
                u = SubElement(units, "Unit", name=name)
                if UNITS[name]:
                    SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
            children = list(root)
            at = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
            root.insert(at, units)
            for sv in root.find("ModelVariables"):
                unit = self._units.get(sv.get("name"))
                if unit:
                    sv.find("Real").set("unit", unit)
        outputs = root.find("ModelStructure/Outputs")
        if outputs is not None:
            for unknown in outputs:
                unknown.set("dependencies", "")
        return root

    # -- FMU state --------------------------------------------------------------------------
    def physics_state(self) -> dict:
        raise NotImplementedError

    def restore_physics(self, state: dict) -> None:
        raise NotImplementedError

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["__physics__"] = self.physics_state()
        return state

    def _set_fmu_state(self, state):
        state = dict(state)           # the importer may restore the same state again
        physics = state.pop("__physics__")
        super()._set_fmu_state(state)
        self.restore_physics(physics)

    # -- life cycle -------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = float(start_time)

    def fail(self, message: str) -> bool:
        """Log an error and return False from do_step (fmi2Discard) instead of raising."""
        self.log(message, Fmi2Status.error)
        return False


def same_step(a: float, b: float) -> bool:
    """Importers compute a step as a difference of grid times (0.002 − 0.001 is not 0.001):
    steps within a billionth of each other are the same step."""
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b))


def model_parameters(model) -> dict:
    """The FMU parameters that select and configure an operator or environment model."""
    kind = getattr(model, "kind", "none")
    if kind == "wrench":
        return {"operator_model": 1, "op_wrench_fx": model.fx, "op_wrench_fy": model.fy, "op_wrench_m": model.m,
                "op_t_on": model.t_on, "op_t_off": model.t_off}
    if kind == "hand":
        p = model.trajectory
        return {"operator_model": 2, "hand_k": model.k, "hand_b": model.b, "hand_k_theta": model.k_theta,
                "hand_b_theta": model.b_theta, "path_cx": p.cx, "path_cy": p.cy, "path_r": p.r,
                "path_phi0": p.phi0, "path_turns": p.turns, "path_duration": p.duration,
                "path_t_start": p.t_start}
    if kind == "wall":
        return {"environment_model": 1, "wall_x": model.x_w, "wall_k": model.k, "wall_b": model.b}
    if kind == "bolt":
        return {"environment_model": 2, "bolt_cx": model.cx, "bolt_cy": model.cy, "bolt_k": model.k,
                "bolt_b": model.b}
    if kind == "handle":
        return {"environment_model": 3, "handle_cx": model.cx, "handle_cy": model.cy, "handle_r": model.r,
                "handle_k_r": model.k_r, "handle_b_r": model.b_r, "handle_k_theta": model.k_theta,
                "handle_b_theta": model.b_theta}
    return {}


class SideComponent(TeleopSlave):
    """A teleoperator side as an FMU: arm + IPC + scattering port (master_slave.Side)."""

    ROLE = "master"

    def __init__(self, physics, **kwargs):
        super().__init__(**kwargs)
        self.physics = physics
        master = self.ROLE == "master"
        self.description = (f"{'Master' if master else 'Slave'} side of a bilateral teleoperator: planar 3R arm, "
                            "intrinsically passive controller and scattering port (eq. 11/12).")
        arm, ipc = physics.ArmParameters(), physics.IPCParameters()
        for i in range(3):
            self.parameter(f"arm_a{i + 1}", arm.lengths[i], "m", f"length of link {i + 1} (Table 1)")
            self.parameter(f"arm_m{i + 1}", arm.masses[i], "kg", f"mass of link {i + 1} (Table 1)")
            self.parameter(f"arm_lc{i + 1}", arm.com[i], "m", f"joint {i + 1} to centre of mass of link {i + 1}")
            self.parameter(f"arm_I{i + 1}", arm.inertias[i], "kg.m2", f"inertia of link {i + 1} about its centre of mass")
        self.parameter("ipc_mass", ipc.mass, "kg", "mass of the virtual mass M_c (Table 2)")
        self.parameter("ipc_inertia", ipc.inertia, "kg.m2", "rotational inertia of M_c (Table 2)")
        for name, unit, what in (("kc_t", "N/m", "K_t of spring k_c"), ("kc_o", "N.m/rad", "Λo of spring k_c"),
                                 ("kv_t", "N/m", "K_t of spring k_v"), ("kv_o", "N.m/rad", "Λo of spring k_v"),
                                 ("bc_t", "N.s/m", "B_t of damper b_c (to ground)"),
                                 ("bc_o", "N.m.s/rad", "Λ̂o of damper b_c"),
                                 ("bv_t", "N.s/m", "B_t of damper b_v (impedance matching: = b)"),
                                 ("bv_o", "N.m.s/rad", "Λ̂o of damper b_v")):
            self.parameter(name, getattr(ipc, name), unit, f"{what} (Table 2)")
        self.parameter("b", 10.0, "N.s/m", "wave impedance of the line, all three components (eq. 3)")
        q0 = (-2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0, math.pi / 3.0)
        for i in range(3):
            self.parameter(f"q0_{i + 1}", q0[i], "rad", f"initial angle of joint {i + 1} (MODEL §7)")
        self.parameter("max_internal_step", 1e-3, "s", "largest RK4 step inside a communication step")
        if master:
            self.parameter("operator_model", 1, "", "operator: 0 none, 1 constant wrench, 2 hand impedance (MODEL §6)")
            for name, value, unit in (("op_wrench_fx", 10.0, "N"), ("op_wrench_fy", 0.0, "N"),
                                      ("op_wrench_m", 0.0, "N.m"), ("op_t_on", 0.0, "s"), ("op_t_off", 2.0, "s")):
                self.parameter(name, value, unit, "operator wrench profile: wrench for op_t_on <= t < op_t_off")
            for name, value, unit in (("hand_k", 1000.0, "N/m"), ("hand_b", 50.0, "N.s/m"),
                                      ("hand_k_theta", 50.0, "N.m/rad"), ("hand_b_theta", 5.0, "N.m.s/rad")):
                self.parameter(name, value, unit, "operator hand impedance toward the desired pose")
            for name, value, unit in (("path_cx", 1.0, "m"), ("path_cy", 0.0, "m"), ("path_r", 0.3, "m"),
                                      ("path_phi0", math.pi / 2, "rad"), ("path_turns", 1.0, ""),
                                      ("path_duration", 8.0, "s"), ("path_t_start", 0.0, "s")):
                self.parameter(name, value, unit, "hand's desired path: circle about (cx, cy), minimum-jerk phase")
        else:
            self.parameter("environment_model", 0, "", "environment: 0 none, 1 wall, 2 bolt, 3 grip handle (MODEL §6)")
            for name, value, unit, what in (
                    ("wall_x", 1.3, "m", "wall at x = wall_x, pushes only"), ("wall_k", 1e4, "N/m", "wall stiffness"),
                    ("wall_b", 50.0, "N.s/m", "wall damping"), ("bolt_cx", 1.0, "m", "bolt centre x"),
                    ("bolt_cy", 0.0, "m", "bolt centre y"), ("bolt_k", 1e4, "N/m", "bolt stiffness"),
                    ("bolt_b", 100.0, "N.s/m", "bolt damping"), ("handle_cx", 1.0, "m", "crank centre x"),
                    ("handle_cy", 0.0, "m", "crank centre y"), ("handle_r", 0.3, "m", "crank radius"),
                    ("handle_k_r", 1e4, "N/m", "radial stiffness"), ("handle_b_r", 100.0, "N.s/m", "radial damping"),
                    ("handle_k_theta", 1000.0, "N.m/rad", "alignment stiffness"),
                    ("handle_b_theta", 20.0, "N.m.s/rad", "alignment damping")):
                self.parameter(name, value, unit, what)
        for c, unit in (("x", "sqrt(W)"), ("y", "sqrt(W)"), ("theta", "sqrt(W)")):
            self.input(f"s_in_{c}", unit, f"wave received s⁻, {c} component (from the channel)")
        for c, unit in (("fx", "N"), ("fy", "N"), ("m", "N.m")):
            self.input(f"ext_{c}", unit, "external wrench on the end effector, added to the "
                       + ("operator" if master else "environment") + " model")
        w = "op" if master else "env"
        who = "operator" if master else "environment"
        self.outputs_of("observed", lambda: self.side.observe(), (
            ("ee_x", "m", "end-effector x"), ("ee_y", "m", "end-effector y"),
            ("ee_theta", "rad", "end-effector orientation, not wrapped"),
            (f"{w}_fx", "N", f"{who} wrench on the end effector, Fx"),
            (f"{w}_fy", "N", f"{who} wrench on the end effector, Fy"),
            (f"{w}_m", "N.m", f"{who} wrench on the end effector, moment"),
            ("energy_stored", "J", "kinetic energy of arm and M_c plus potentials of k_c and k_v"),
            ("energy_dissipated", "J", "energy dissipated in b_c and b_v since the start"),
            ("energy_port", "J", "energy delivered into the channel, integral of f·v_n"),
            ("work_" + w, "J", f"work done on the arm by the {who}")))
        self.outputs_of("state", lambda: self.side.y[:15], (
            [(f"q{i + 1}", "rad", f"joint {i + 1} angle") for i in range(3)]
            + [(f"qd{i + 1}", "rad/s", f"joint {i + 1} rate") for i in range(3)]
            + [(name, unit, "virtual mass M_c pose and twist") for name, unit in (
                ("mass_x", "m"), ("mass_y", "m"), ("mass_theta", "rad"), ("mass_vx", "m/s"),
                ("mass_vy", "m/s"), ("mass_omega", "rad/s"))]
            + [(name, unit, "port node pose") for name, unit in (("node_x", "m"), ("node_y", "m"),
                                                                 ("node_theta", "rad"))]))
        self.outputs_of("port", lambda: sum(self.side.port(), ()), [
            (name, unit, "port force f and velocity v_n (eq. 11/12)") for name, unit in (
                ("port_fx", "N"), ("port_fy", "N"), ("port_m", "N.m"), ("port_vx", "m/s"),
                ("port_vy", "m/s"), ("port_omega", "rad/s"))])
        self.outputs_of("wave", lambda: self.side.wave_out(), [
            (f"s_out_{c}", "sqrt(W)", f"wave sent s⁺, {c} component (to the channel)") for c in ("x", "y", "theta")])
        self.side = None
        self._build(1e-3)

    def _model(self):
        p, kind = self.physics, None
        if self.ROLE == "master":
            kind = OPERATOR_MODELS.get(self.operator_model)
            if kind == "wrench":
                return p.ConstantWrench(self.op_wrench_fx, self.op_wrench_fy, self.op_wrench_m,
                                        self.op_t_on, self.op_t_off)
            if kind == "hand":
                path = p.CircleTrajectory(self.path_cx, self.path_cy, self.path_r, self.path_phi0,
                                          self.path_turns, self.path_duration, self.path_t_start)
                return p.Hand(path, self.hand_k, self.hand_b, self.hand_k_theta, self.hand_b_theta)
        else:
            kind = ENVIRONMENT_MODELS.get(self.environment_model)
            if kind == "wall":
                return p.Wall(self.wall_x, self.wall_k, self.wall_b)
            if kind == "bolt":
                return p.Bolt(self.bolt_cx, self.bolt_cy, self.bolt_k, self.bolt_b)
            if kind == "handle":
                return p.GripHandle(self.handle_cx, self.handle_cy, self.handle_r, self.handle_k_r,
                                    self.handle_b_r, self.handle_k_theta, self.handle_b_theta)
        if kind is None:
            raise ValueError(f"unknown {'operator' if self.ROLE == 'master' else 'environment'} model number")
        return p.NoContact()

    def _build(self, h):
        p = self.physics
        arm = p.PlanarArm(p.ArmParameters(
            tuple(getattr(self, f"arm_a{i}") for i in (1, 2, 3)), tuple(getattr(self, f"arm_m{i}") for i in (1, 2, 3)),
            tuple(getattr(self, f"arm_lc{i}") for i in (1, 2, 3)), tuple(getattr(self, f"arm_I{i}") for i in (1, 2, 3))))
        ipc = p.IPCParameters(self.ipc_mass, self.ipc_inertia, self.kc_t, self.kc_o, self.kv_t, self.kv_o,
                              self.bc_t, self.bc_o, self.bv_t, self.bv_o)
        self.side = p.Side(self.ROLE, self._model(), (self.q0_1, self.q0_2, self.q0_3), h, arm=arm, ipc=ipc,
                           b=self.b, t0=self.start_time, max_internal_step=self.max_internal_step)
        self.invalidate()

    def exit_initialization_mode(self):
        self._build(self.side.h)

    def do_step(self, current_time, step_size):
        s = self.side
        if step_size != s.h and not same_step(step_size, s.h):
            if s.steps:
                return self.fail(f"communication step {step_size} s differs from the first, {s.h} s")
            self._build(step_size)          # the first step fixes the communication step
            s = self.side
        wave = s.step((self.s_in_x, self.s_in_y, self.s_in_theta), (self.ext_fx, self.ext_fy, self.ext_m))
        if not math.isfinite(sum(s.y)):   # a NaN or an infinity anywhere spoils the sum
            return self.fail(f"the {self.ROLE} side's state is no longer finite at t = {s.time:g} s "
                             "(unstable parameters or too long a step?)")
        cache = self._cache
        cache.clear()
        cache["wave"] = wave                # step() has just computed it
        return True

    def physics_state(self):
        return {"h": self.side.h, "side": self.side.get_state()}

    def restore_physics(self, state):
        self._build(state["h"])
        self.side.set_state(state["side"])
        self.invalidate()


def parse_profile(text: str):
    """A delay profile parameter, "t0 d0; t1 d1; …" [s], as (time, delay) rows."""
    rows = []
    for part in text.replace(",", " ").split(";"):
        if part.strip():
            t, d = (float(v) for v in part.split())
            rows.append((t, d))
    return rows


def format_profile(rows) -> str:
    return "; ".join(f"{float(t)!r} {float(d)!r}" for t, d in rows)


class ChannelComponent(TeleopSlave):
    """The communication channel as an FMU: two wave delay lines (channel.WaveChannel)."""

    def __init__(self, physics, **kwargs):
        super().__init__(**kwargs)
        self.physics = physics
        self.description = ("Communication channel of a bilateral teleoperator: wave delay lines both ways with "
                            "constant, profiled or jittered delay; the delay counts the one-step exchange latency.")
        self.parameter("delay", 0.2, "s", "one-way delay T1 = T2, rounded to whole communication steps (at least one)")
        self.parameter("delay_profile", "", "", "optional (time delay) rows 't0 d0; t1 d1; …' [s]; overrides delay")
        self.parameter("jitter", 0.0, "s", "standard deviation of Gaussian delay jitter drawn each step")
        self.parameter("seed", 0, "", "seed of the jitter's random generator")
        for side in ("master", "slave"):
            for c in ("x", "y", "theta"):
                self.input(f"s_in_{side}_{c}", "sqrt(W)", f"wave sent by the {side} side, {c} component")
        self.outputs_of("out", self._outputs_now, [
            (f"s_out_{side}_{c}", "sqrt(W)", f"wave delivered to the {side} side, {c} component")
            for side in ("master", "slave") for c in ("x", "y", "theta")] + [
            ("energy", "J", "energy in transit in both directions, never negative"),
            ("delay_to_slave", "s", "end-to-end delay of the wave now delivered to the slave"),
            ("delay_to_master", "s", "end-to-end delay of the wave now delivered to the master")])
        self.line = None
        self._build(1e-3)

    def _build(self, h):
        ch = self.physics
        profile = parse_profile(self.delay_profile) if self.delay_profile else None
        models = [ch.make_delay_model(self.delay, profile, self.jitter, self.seed, k) for k in (0, 1)]
        self.line = ch.WaveChannel(ch.DelayLine(models[0], h, self.start_time),
                                   ch.DelayLine(models[1], h, self.start_time))
        self.invalidate()

    def _outputs_now(self):
        line = self.line
        to_slave, to_master = line.outputs
        return to_master + to_slave + (line.energy, line.to_slave.delay_now * line.to_slave.h,
                                       line.to_master.delay_now * line.to_master.h)

    def exit_initialization_mode(self):
        self._build(self.line.to_slave.h)

    def do_step(self, current_time, step_size):
        line = self.line
        if step_size != line.to_slave.h and not same_step(step_size, line.to_slave.h):
            if line.to_slave.steps:
                return self.fail(f"communication step {step_size} s differs from the first, {line.to_slave.h} s")
            self._build(step_size)
            line = self.line
        line.step((self.s_in_master_x, self.s_in_master_y, self.s_in_master_theta),
                  (self.s_in_slave_x, self.s_in_slave_y, self.s_in_slave_theta))
        self.invalidate()
        return True

    def physics_state(self):
        return {"h": self.line.to_slave.h, "line": self.line.get_state()}

    def restore_physics(self, state):
        self._build(state["h"])
        self.line.set_state(state["line"])
        self.invalidate()
