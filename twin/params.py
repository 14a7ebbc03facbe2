"""Rig parameters: the paper's defaults, every one overridable from a manifest's ``[rig]`` table.

Units are in the field names and follow ``docs/rig.md``: angles are pinion angles in rad,
torques, stiffnesses and dampings act at the pinion (N·m/rad, N·m·s/rad), the contact law is
linear (N/m, N·s/m) on the racks.

The manifest keys of ``[rig]`` are exactly the field names below (see ``MANIFEST_RIG_KEYS``), so
``RigParams.from_manifest(table)`` and ``RigParams.to_manifest()`` are inverse mappings.

The actuator terms (docs/actuator.md: gearhead friction per motor, the robot's EPOS loop) are off
by default: ``robot_coulomb_nm``, ``robot_stribeck_nm``, ``robot_stribeck_velocity_rad_s``, the
friction law's ``robot_friction_width_rad_s`` (smooth) or ``robot_bristle_stiffness_nm_per_rad``
and ``robot_bristle_damping_nms_per_rad`` (LuGre), the same six for the environment,
``controller_period_s``, ``controller_delay_periods``,
``velocity_average_samples`` and ``robot_torque_limit_nm``. While a term is off it appears neither
in ``to_manifest`` nor in ``as_flat_dict``, so a rig without them keeps the manifest and the
content keys it had before the terms existed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from rigtwin.twin.errors import ParameterError

__all__ = [
    "ACTUATOR_DEFAULTS",
    "MANIFEST_RIG_KEYS",
    "MotorParams",
    "RigParams",
    "Trajectory",
]


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """The environment's commanded trajectory ``θe*(t) = l0 + A·sin(2πft)`` (paper eq. 2)."""

    l0_rad: float = 4.7
    amplitude_rad: float = 4.97
    frequency_hz: float = 1.0

    def theta(self, t_s: float) -> float:
        """Commanded environment angle θe* at ``t_s`` [rad]."""
        return self.l0_rad + self.amplitude_rad * math.sin(2.0 * math.pi * self.frequency_hz * t_s)

    def omega(self, t_s: float) -> float:
        """Commanded environment velocity θ̇e* at ``t_s`` [rad/s]."""
        w = 2.0 * math.pi * self.frequency_hz
        return self.amplitude_rad * w * math.cos(w * t_s)

    def cycle(self, t_s: float) -> int:
        """1-based index of the strike cycle that ``t_s`` belongs to.

        A cycle runs from one maximum of θe* (plate farthest from the robot) to the next, so each
        cycle holds exactly one strike; times before the first maximum are cycle 0.
        """
        return math.floor(t_s * self.frequency_hz - 0.25) + 1

    def duration_for(self, n_collisions: int, *, window_s: float = 0.5) -> float:
        """Simulated time that holds ``n_collisions`` strikes with their full metric windows [s]."""
        period = 1.0 / self.frequency_hz
        return (n_collisions - 1) * period + 0.75 * period + window_s + 0.05


@dataclass(frozen=True, kw_only=True)
class MotorParams:
    """An EPOS-driven motor as the CSV logger sees it (docs/logs.md, Form 3)."""

    counts_per_turn: int = 500
    gear_ratio: float = 81.0
    torque_constant_nm_per_a: float = 0.0302
    environment_contact_qc: int = 0

    def qc_to_rad(self, qc: Any) -> Any:
        """Motor-shaft quadrature counts → pinion angle [rad]."""
        return qc * (2.0 * math.pi / (4.0 * self.counts_per_turn * self.gear_ratio))

    def rad_to_qc(self, theta_rad: Any) -> Any:
        """Pinion angle [rad] → motor-shaft quadrature counts (not rounded)."""
        return theta_rad * (4.0 * self.counts_per_turn * self.gear_ratio / (2.0 * math.pi))

    def rpm_to_rad_s(self, rpm: Any) -> Any:
        """Motor-shaft speed [rpm] → pinion angular velocity [rad/s]."""
        return rpm * (2.0 * math.pi / 60.0) / self.gear_ratio

    def rad_s_to_rpm(self, omega_rad_s: Any) -> Any:
        """Pinion angular velocity [rad/s] → motor-shaft speed [rpm]."""
        return omega_rad_s * self.gear_ratio * 60.0 / (2.0 * math.pi)

    def ma_to_nm(self, current_ma: Any) -> Any:
        """Motor current [mA] → torque at the pinion [N·m]."""
        return current_ma / 1000.0 * self.torque_constant_nm_per_a * self.gear_ratio

    def nm_to_ma(self, torque_nm: Any) -> Any:
        """Torque at the pinion [N·m] → motor current [mA]."""
        return torque_nm * 1000.0 / (self.torque_constant_nm_per_a * self.gear_ratio)


_ROBOT_MOTOR = MotorParams()
_ENVIRONMENT_MOTOR = MotorParams(gear_ratio=1.0, torque_constant_nm_per_a=0.0525)


@dataclass(frozen=True, kw_only=True)
class RigParams:
    """Every physical parameter of the rig (docs/rig.md, "Parameters"), paper defaults.

    ``robot_inertia_kgm2`` / ``environment_inertia_kgm2`` left at ``None`` are computed from the
    parts, ``J = I_motor + I_pinion + m·r²`` (paper §IV). As in the paper, the robot's rotor
    inertia is *not* reflected through the 1:81 gearhead; override ``robot_inertia_kgm2`` to
    include it.
    """

    pinion_radius_m: float = 0.04
    kr_nm_per_rad: float = 8.0
    cir_nms_per_rad: float = 0.8
    cie_nms_per_rad: float = 0.4
    ke_nm_per_rad: float = 90.0
    ce_nms_per_rad: float = 9.0
    c0_nms_per_rad: float = 0.2
    cmax_nms_per_rad: float = 5.0
    contact_stiffness_n_per_m: float = 2.0e3
    contact_damping_ns_per_m: float = 10.0
    robot_rotor_inertia_kgm2: float = 1.01e-5
    pinion_inertia_kgm2: float = 6.4e-4
    robot_mass_kg: float = 8.2
    environment_rotor_inertia_kgm2: float = 8.01e-5
    environment_mass_kg: float = 12.4
    robot_inertia_kgm2: float | None = None
    environment_inertia_kgm2: float | None = None
    load_cell_range_n: float = 50.0
    trajectory: Trajectory = field(default_factory=Trajectory)
    robot_motor: MotorParams = field(default_factory=lambda: _ROBOT_MOTOR)
    environment_motor: MotorParams = field(default_factory=lambda: _ENVIRONMENT_MOTOR)
    cie_feedforward_nms_per_rad: float | None = None
    """The environment controller's friction feed-forward ĉie (docs/rig.md, Model 2). ``None``: the
    plant's own ``cie`` (then free motion equals paper eq. 6). The emulator sets it to the
    manifest's nominal ``cie`` while the plant's ``cie`` differs."""

    # ---- actuator structure (docs/actuator.md), every term off by default
    robot_coulomb_nm: float = 0.0
    """Coulomb friction ``Fc`` of the robot's gearhead at the pinion [N·m]."""
    robot_stribeck_nm: float | None = None
    """Static (breakaway) friction ``Fs ≥ Fc`` of the robot's gearhead [N·m]; ``None``: ``Fc``."""
    robot_stribeck_velocity_rad_s: float | None = None
    """Stribeck velocity ``vs`` of the robot's friction [rad/s]; needed when ``Fs > Fc``."""
    robot_friction_width_rad_s: float | None = None
    """Width ``w`` of the robot friction's smooth transition ``tanh(ω/w)`` [rad/s]; ``None``:
    the exact stick-slip law (docs/actuator.md, "Friction laws")."""
    robot_bristle_stiffness_nm_per_rad: float | None = None
    """Pre-sliding (bristle) stiffness ``σ0`` of the robot's dynamic (LuGre) friction
    [N·m/rad]; ``None``: a static law."""
    robot_bristle_damping_nms_per_rad: float | None = None
    """Bristle damping ``σ1`` of the robot's LuGre friction [N·m·s/rad]; ``None``: 0 (Dahl's
    model when there is no Stribeck hump either)."""
    environment_coulomb_nm: float = 0.0
    """Coulomb friction ``Fc`` of the plate's drive and rack at the pinion [N·m]."""
    environment_stribeck_nm: float | None = None
    """Static (breakaway) friction ``Fs ≥ Fc`` of the plate's drive [N·m]; ``None``: ``Fc``."""
    environment_stribeck_velocity_rad_s: float | None = None
    """Stribeck velocity ``vs`` of the plate's friction [rad/s]; needed when ``Fs > Fc``."""
    environment_friction_width_rad_s: float | None = None
    """Width ``w`` of the plate friction's smooth transition ``tanh(ω/w)`` [rad/s]."""
    environment_bristle_stiffness_nm_per_rad: float | None = None
    """Pre-sliding (bristle) stiffness ``σ0`` of the plate's LuGre friction [N·m/rad]."""
    environment_bristle_damping_nms_per_rad: float | None = None
    """Bristle damping ``σ1`` of the plate's LuGre friction [N·m·s/rad]; ``None``: 0."""
    controller_period_s: float | None = None
    """The robot's EPOS loop period [s]; ``None``: a continuous controller (no sampling)."""
    controller_delay_periods: int = 0
    """Whole loop periods between a sample and the command computed from it taking effect."""
    velocity_average_samples: int = 1
    """Loop samples the EPOS velocity estimate averages over (1: the latest sample alone)."""
    robot_torque_limit_nm: float | None = None
    """Limit of the robot's commanded torque at the pinion [N·m] (current limit × torque
    constant × gear ratio); ``None``: no limit."""

    def __post_init__(self) -> None:
        _check_actuator(self)
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float | int) and not isinstance(value, bool):
                if not math.isfinite(value):
                    raise ParameterError(f"rig parameter {f.name} = {value!r} is not finite")
                if value < 0 and f.name not in _MAY_BE_NEGATIVE:
                    raise ParameterError(f"rig parameter {f.name} = {value!r} must be >= 0")
        if self.pinion_radius_m <= 0:
            raise ParameterError("rig parameter pinion_radius_m must be > 0")
        if self.cmax_nms_per_rad < self.c0_nms_per_rad:
            raise ParameterError(
                f"cmax_nms_per_rad = {self.cmax_nms_per_rad} is below c0_nms_per_rad = "
                f"{self.c0_nms_per_rad}; the damping profile needs c0 <= cmax"
            )

    @property
    def Jr_kgm2(self) -> float:
        """Robot inertia at the pinion, ``Jr = Irm + Ip + mr·r²`` unless overridden [kg·m²]."""
        if self.robot_inertia_kgm2 is not None:
            return self.robot_inertia_kgm2
        r = self.pinion_radius_m
        return self.robot_rotor_inertia_kgm2 + self.pinion_inertia_kgm2 + self.robot_mass_kg * r * r

    @property
    def Je_kgm2(self) -> float:
        """Environment inertia at the pinion, ``Je = Iem + Ip + me·r²`` unless overridden."""
        if self.environment_inertia_kgm2 is not None:
            return self.environment_inertia_kgm2
        r = self.pinion_radius_m
        return (
            self.environment_rotor_inertia_kgm2
            + self.pinion_inertia_kgm2
            + self.environment_mass_kg * r * r
        )

    @property
    def cie_ff_nms_per_rad(self) -> float:
        """The feed-forward ĉie the environment controller uses [N·m·s/rad]."""
        if self.cie_feedforward_nms_per_rad is None:
            return self.cie_nms_per_rad
        return self.cie_feedforward_nms_per_rad

    def with_overrides(self, **overrides: Any) -> RigParams:
        """A copy with fields replaced; ``trajectory``/motors may be given as mappings."""
        return RigParams.from_manifest(overrides, base=self, strict=False, where="override")

    # ------------------------------------------------------------------ manifest mapping

    @classmethod
    def from_manifest(
        cls,
        table: Mapping[str, Any],
        *,
        base: RigParams | None = None,
        where: str = "[rig]",
        strict: bool = True,
    ) -> RigParams:
        """Build parameters from a manifest ``[rig]`` table (docs/logs.md), on top of ``base``.

        ``strict`` accepts only the keys docs/logs.md lists (``MANIFEST_RIG_KEYS``); without it
        every field of this class may be set. Raises ``ParameterError`` naming the key for an
        unknown key or a value of the wrong type.
        """
        base = base or cls()
        allowed = MANIFEST_RIG_KEYS if strict else _ALL_FIELDS
        changes: dict[str, Any] = {}
        for key, value in table.items():
            if key in _NESTED and key in allowed:
                if not isinstance(value, Mapping):
                    raise ParameterError(f"{where}.{key} must be a table, got {value!r}")
                nested_cls, current = _NESTED[key], getattr(base, key)
                changes[key] = _replace_checked(current, nested_cls, value, f"{where}.{key}")
                continue
            if key not in _SCALAR_FIELDS or key not in allowed:
                known = ", ".join(sorted(allowed))
                raise ParameterError(f"{where}: unknown key {key!r}; known keys are {known}")
            if key in _COUNT_FIELDS:
                changes[key] = _as_count(value, f"{where}.{key}")
            else:
                changes[key] = _as_number(value, f"{where}.{key}", allow_none=key in _OPTIONAL)
        try:
            return replace(base, **changes)
        except ParameterError as err:
            raise ParameterError(f"{where}: {err}") from err

    def to_manifest(self) -> dict[str, Any]:
        """The manifest ``[rig]`` table (docs/logs.md keys only) that reproduces these parameters.

        The inertias are written as totals, so the environment's parts need no key of their own.
        """
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            if key in MANIFEST_RIG_KEYS and value is not None and not _is_off(key, value):
                out[key] = value
        out["robot_inertia_kgm2"] = self.Jr_kgm2
        out["environment_inertia_kgm2"] = self.Je_kgm2
        return out

    def as_flat_dict(self) -> dict[str, float | int | None]:
        """Every parameter as one flat mapping (nested tables joined with ``.``), for metadata;
        the actuator terms only while on (see the module docstring)."""
        flat: dict[str, float | int | None] = {}
        for key, value in asdict(self).items():
            if _is_off(key, value):
                continue
            if isinstance(value, dict):
                for sub, subvalue in value.items():
                    flat[f"{key}.{sub}"] = subvalue
            else:
                flat[key] = value
        flat["Jr_kgm2"] = self.Jr_kgm2
        flat["Je_kgm2"] = self.Je_kgm2
        return flat


_MAY_BE_NEGATIVE = frozenset({"l0_rad", "environment_contact_qc"})
_NESTED: dict[str, type[Trajectory] | type[MotorParams]] = {
    "trajectory": Trajectory,
    "robot_motor": MotorParams,
    "environment_motor": MotorParams,
}
_SCALAR_FIELDS = frozenset(f.name for f in fields(RigParams)) - set(_NESTED)
ACTUATOR_DEFAULTS: dict[str, float | int | None] = {
    # each actuator key at its "off" value (docs/actuator.md)
    "robot_coulomb_nm": 0.0, "robot_stribeck_nm": None, "robot_stribeck_velocity_rad_s": None,
    "robot_friction_width_rad_s": None, "robot_bristle_stiffness_nm_per_rad": None,
    "robot_bristle_damping_nms_per_rad": None,
    "environment_coulomb_nm": 0.0, "environment_stribeck_nm": None,
    "environment_stribeck_velocity_rad_s": None, "environment_friction_width_rad_s": None,
    "environment_bristle_stiffness_nm_per_rad": None,
    "environment_bristle_damping_nms_per_rad": None, "controller_period_s": None,
    "controller_delay_periods": 0, "velocity_average_samples": 1, "robot_torque_limit_nm": None,
}
_OPTIONAL = frozenset({"robot_inertia_kgm2", "environment_inertia_kgm2",
                       "cie_feedforward_nms_per_rad"}
                      | {k for k, v in ACTUATOR_DEFAULTS.items() if v is None})
_COUNT_FIELDS = frozenset({"controller_delay_periods", "velocity_average_samples"})
MANIFEST_RIG_KEYS = frozenset({
    # exactly the [rig] keys of docs/logs.md; the other fields are internal
    "pinion_radius_m", "kr_nm_per_rad", "cir_nms_per_rad", "cie_nms_per_rad", "ke_nm_per_rad",
    "ce_nms_per_rad", "c0_nms_per_rad", "cmax_nms_per_rad", "contact_stiffness_n_per_m",
    "contact_damping_ns_per_m", "robot_inertia_kgm2", "robot_rotor_inertia_kgm2",
    "pinion_inertia_kgm2", "robot_mass_kg", "environment_inertia_kgm2", "load_cell_range_n",
    "trajectory", "robot_motor", "environment_motor",
    # the actuator structure (docs/actuator.md)
    *ACTUATOR_DEFAULTS,
})
_ALL_FIELDS = frozenset(f.name for f in fields(RigParams))
_INTEGER_FIELDS = frozenset({"counts_per_turn", "environment_contact_qc"})


def _as_number(value: Any, where: str, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} must be a number, got {value!r}")
    return float(value)


def _as_count(value: Any, where: str) -> int:
    """A whole-number key (``controller_delay_periods``, ``velocity_average_samples``): an int,
    or a float with a whole value (TOML's ``2.0``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} must be a whole number, got {value!r}")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        remedy = _COUNT_REMEDY[where.rsplit(".", 1)[-1]]
        raise ParameterError(f"{where} = {value!r} is not a whole number; {remedy}")
    return int(value)


_COUNT_REMEDY = {
    "controller_delay_periods": (
        "the delay counts whole controller periods: round it to an integer >= 0, or change "
        "controller_period_s so that the delay is a whole number of periods"),
    "velocity_average_samples": "give the number of loop samples averaged (1: no averaging)",
}


def _is_off(key: str, value: Any) -> bool:
    """Whether ``key`` is an actuator term at its "off" value (left out of manifests)."""
    return key in ACTUATOR_DEFAULTS and value == ACTUATOR_DEFAULTS[key]


def _check_actuator(p: RigParams) -> None:
    """The actuator keys' own rules (docs/actuator.md), each message naming the key and remedy."""
    for side in ("robot", "environment"):
        fc_key, fs_key, vs_key = (f"{side}_coulomb_nm", f"{side}_stribeck_nm",
                                  f"{side}_stribeck_velocity_rad_s")
        fc, fs, vs = getattr(p, fc_key), getattr(p, fs_key), getattr(p, vs_key)
        for key, value in ((fc_key, fc), (fs_key, fs)):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ParameterError(
                    f"rig parameter {key} = {value!r} must be a finite friction torque >= 0 N·m "
                    f"(a magnitude; its sign follows the velocity): give 0 to turn it off")
        if vs is not None and not (math.isfinite(vs) and vs > 0):
            raise ParameterError(
                f"rig parameter {vs_key} = {vs!r} must be > 0 rad/s (the Stribeck velocity vs); "
                f"leave it out when {fs_key} is")
        if fs is not None and fs < fc:
            raise ParameterError(
                f"rig parameter {fs_key} = {fs!r} (the static breakaway torque Fs) is below "
                f"{fc_key} = {fc!r}; Fs must be >= Fc: raise {fs_key} or leave it out (then "
                f"Fs = Fc)")
        if fs is not None and fs > fc and vs is None:
            raise ParameterError(
                f"rig parameter {fs_key} = {fs!r} above {fc_key} = {fc!r} needs {vs_key} (the "
                f"Stribeck velocity vs > 0 rad/s over which friction falls from Fs to Fc)")
        _check_law(p, side)
    period = p.controller_period_s
    if period is not None and not (math.isfinite(period) and period > 0):
        raise ParameterError(
            f"rig parameter controller_period_s = {period!r} must be > 0 s (0.001 for a 1 kHz "
            "loop); leave it out for a continuous controller")
    delay, average = p.controller_delay_periods, p.velocity_average_samples
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ParameterError(
            f"rig parameter controller_delay_periods = {delay!r} must be an integer >= 0; "
            f"{_COUNT_REMEDY['controller_delay_periods']}")
    if isinstance(average, bool) or not isinstance(average, int) or average < 1:
        raise ParameterError(
            f"rig parameter velocity_average_samples = {average!r} must be an integer >= 1; "
            f"{_COUNT_REMEDY['velocity_average_samples']}")
    if period is None and (delay > 0 or average > 1):
        key = "controller_delay_periods" if delay > 0 else "velocity_average_samples"
        raise ParameterError(
            f"rig parameter {key} = {getattr(p, key)!r} counts loop periods and needs "
            "controller_period_s (e.g. 0.001 for a 1 kHz loop)")
    limit = p.robot_torque_limit_nm
    if limit is not None and not (math.isfinite(limit) and limit > 0):
        raise ParameterError(
            f"rig parameter robot_torque_limit_nm = {limit!r} must be > 0 N·m (current limit × "
            "torque constant × gear ratio); leave it out for no limit")


def _check_law(p: RigParams, side: str) -> None:
    """A motor's friction law keys (docs/actuator.md, "Friction laws"): a smooth width and the
    bristle terms are each > 0 (the damping >= 0), and a motor has one law, smooth or dynamic."""
    width_key = f"{side}_friction_width_rad_s"
    s0_key, s1_key = (f"{side}_bristle_stiffness_nm_per_rad",
                      f"{side}_bristle_damping_nms_per_rad")
    width, s0, s1 = getattr(p, width_key), getattr(p, s0_key), getattr(p, s1_key)
    if width is not None and not (math.isfinite(width) and width > 0):
        raise ParameterError(
            f"rig parameter {width_key} = {width!r} must be > 0 rad/s (the width w of the "
            f"smooth law tanh(ω/w)); leave it out for exact stick-slip")
    if s0 is not None and not (math.isfinite(s0) and s0 > 0):
        raise ParameterError(
            f"rig parameter {s0_key} = {s0!r} must be > 0 N·m/rad (the pre-sliding stiffness "
            f"σ0 of the LuGre law); leave it out for a static law")
    if s1 is not None and not (math.isfinite(s1) and s1 >= 0):
        raise ParameterError(
            f"rig parameter {s1_key} = {s1!r} must be >= 0 N·m·s/rad (the bristle damping σ1)")
    if s1 is not None and s0 is None:
        raise ParameterError(
            f"rig parameter {s1_key} = {s1!r} needs {s0_key} (the bristles' stiffness σ0): "
            f"give both, or leave both out")
    if width is not None and s0 is not None:
        raise ParameterError(
            f"rig parameters {width_key} and {s0_key} both given: a motor has one friction "
            f"law, smooth (tanh) or dynamic (LuGre); leave one out")


def _replace_checked(current: Any, cls: type[Any], table: Mapping[str, Any], where: str) -> Any:
    names = {f.name for f in fields(cls)}
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key not in names:
            raise ParameterError(
                f"{where}: unknown key {key!r}; known keys are {', '.join(sorted(names))}"
            )
        if key in _INTEGER_FIELDS:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{where}.{key} must be an integer, got {value!r}")
            changes[key] = value
        else:
            changes[key] = _as_number(value, f"{where}.{key}")
    for key, value in changes.items():
        if key != "environment_contact_qc" and key != "l0_rad" and value is not None and value < 0:
            raise ParameterError(f"{where}.{key} = {value!r} must be >= 0")
    if cls is Trajectory and changes.get("frequency_hz", 1.0) == 0:
        raise ParameterError(f"{where}.frequency_hz must be > 0")
    return replace(current, **changes)
