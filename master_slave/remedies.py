"""Settings of the remedies of issue 12 for one side: how the wave is sampled, the coupling,
and the tank-paid drift compensation (docs/drift_compensation.md). Plain Python.

The defaults leave a :class:`~master_slave.side.Side` as it always was: the wave sampled at
the end of the step, scattering, no compensation.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

from .models import param

WAVE_SAMPLINGS = ("end", "average")
COUPLINGS = ("wave", "power")


@dataclass(frozen=True)
class DriftCompensation:
    """The drift compensation of one side, paid from an energy tank.

    Parameters
    ----------
    enabled : bool
        Compensate. Default False: the side runs as it always did.
    gain : float
        K_d [1/s], ≥ 0: the node is moved at v_c = K_d (p* − p_n) toward the pose p* the
        received waves imply (docs/drift_compensation.md, eq. D4). Default 2.
    alpha : float
        Fraction of the side's dissipated power that fills the tank, in [0, 1]. Default 0.5.
    tank0 : float
        Initial tank energy [J], ≥ 0. Default 0.2.
    tank_max : float
        Upper bound of the tank [J], > tank_gate. Default 1.
    tank_gate : float
        E_gate [J], > 0: a draw fades out over the last E_gate of the tank, inflow over the
        last E_gate below ``tank_max``, so the tank stays in [0, tank_max]. Default 0.01.
    drift_time : float
        τ [s], ≥ 0: the wanted pose is p* = p_other + Φ − L, Φ = (F_other + F_own)/b the
        offset the waves themselves put between the two nodes and L its low-pass of time
        constant τ (docs/drift_compensation.md, eq. D5): what the waves explain is left
        alone while it changes, what persists is corrected. 0: p* = p_other. Default 1.
    """

    # the metadata describes each field to the FMUs (fmus/parameters.py); the checks are below
    enabled: bool = param(False, "", "compensate the drift, paid from an energy tank (docs/drift_compensation.md)")
    gain: float = param(2.0, "1/s", "K_d: the node moves at K_d (p* - p_n) toward the pose the waves imply (D4)",
                        min=0.0)
    alpha: float = param(0.5, "", "fraction of the side's dissipated power that fills the tank", min=0.0, max=1.0)
    tank0: float = param(0.2, "J", "initial tank energy, at most tank_max", min=0.0)
    tank_max: float = param(1.0, "J", "upper bound of the tank, above tank_gate", min=0.0, open_min=True)
    tank_gate: float = param(0.01, "J", "E_gate: draws and inflow fade out over the last E_gate of the tank",
                             min=0.0, open_min=True)
    drift_time: float = param(1.0, "s", "tau: time constant of the low-passed wave offset L (D5); 0: p* = p_other",
                              min=0.0)

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled = {self.enabled!r} is not one of True, False")
        for f in fields(self):
            name, value = f.name, getattr(self, f.name)
            if name != "enabled" and not _finite_non_negative(value):
                raise ValueError(f"drift compensation {name} = {_shown(value)} is outside its range: finite and ≥ 0")
        if self.alpha > 1.0:
            raise ValueError(f"drift compensation alpha = {self.alpha!r} is outside its range [0, 1]")
        if not self.tank_gate > 0.0 or not self.tank_max > self.tank_gate:
            raise ValueError(f"drift compensation needs 0 < tank_gate < tank_max, not {self.tank_gate!r} "
                             f"and {self.tank_max!r}")
        if self.tank0 > self.tank_max:
            raise ValueError(f"drift compensation tank0 = {self.tank0!r} exceeds tank_max = {self.tank_max!r}")


def _finite_non_negative(value) -> bool:
    """Whether ``value`` is a real number (no bool), finite and ≥ 0: numpy's integers are,
    and an int past a double's range is not finite (math.isfinite raised OverflowError)."""
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
        return False
    try:
        return math.isfinite(value) and value >= 0.0
    except OverflowError:
        return False


def _shown(value) -> str:
    """``repr(value)`` for a message, cut short; an int of more digits than Python turns
    into text, by its length."""
    try:
        text = repr(value)
    except ValueError:
        return f"an integer of about {math.floor(math.log10(abs(value))) + 1} digits"
    return text if len(text) <= 40 else f"{text[:20]}… ({len(text)} characters)"


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} = {value!r} is not one of {', '.join(choices)}")
    return value


def as_compensation(value) -> DriftCompensation | None:
    """``value`` as a DriftCompensation: None or False → None (off), True → the defaults
    enabled, a dict → its fields (enabled unless it says otherwise)."""
    if value is None or value is False:
        return None
    if value is True:
        return DriftCompensation(enabled=True)
    if isinstance(value, dict):
        return DriftCompensation(**{"enabled": True, **value})
    if isinstance(value, DriftCompensation):
        return value if value.enabled else None
    raise ValueError(f"drift compensation {value!r} is not a DriftCompensation, dict or bool")
