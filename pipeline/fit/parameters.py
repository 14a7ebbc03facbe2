"""The parameters ``rigtwin identify`` can fit: what each is, its bounds, and ``--params``.

Each :class:`ParamSpec` names a parameter by its short name (``kr``) and its key in
identification.json (the ``[rig]`` key of docs/logs.md for rig parameters), its unit, its bounds,
and which side of an evaluation it moves (:class:`Side`): a robot-side parameter needs a twin
replay of every log, an environment or sensor one none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum

from rigtwin.pipeline.errors import IdentifyError

__all__ = [
    "DEFAULT_NUISANCE",
    "DEFAULT_PARAMS",
    "PARAMETERS",
    "RIG_KEYS",
    "ROBOT_KEYS",
    "STRIBECK_EXCESS",
    "ParamSpec",
    "Side",
    "parse_nuisance",
    "parse_params",
    "rig_overrides",
]


class Side(StrEnum):
    """What an evaluation must redo when a parameter changes."""

    ROBOT = "robot"
    """The twin replays (the robot, the contact law, the load cell's delay)."""
    ENVIRONMENT = "environment"
    """The plate's linear model (``rigtwin.twin.environment``)."""
    SENSOR = "sensor"
    """Neither: the load cell's gain and offset apply to the recorded force."""


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One identifiable parameter.

    ``key`` is its name in identification.json (the ``[rig]`` key of docs/logs.md for rig
    parameters); ``side`` says what an evaluation must redo when it changes: ``robot`` (the twin
    windows), ``environment`` (the plate's linear model) or ``sensor`` (neither).
    ``scale`` is the unit of the optimiser's variable when the initial value is 0.
    """

    short: str
    key: str
    side: Side
    unit: str
    lower: float
    upper: float
    scale: float
    rig: bool = True


PARAMETERS: Mapping[str, ParamSpec] = {
    # sorted by short name
    "cie": ParamSpec(short="cie", key="cie_nms_per_rad", side=Side.ENVIRONMENT, unit="N·m·s/rad",
                     lower=0.0, upper=math.inf, scale=0.1),
    "cir": ParamSpec(short="cir", key="cir_nms_per_rad", side=Side.ROBOT, unit="N·m·s/rad",
                     lower=0.0, upper=math.inf, scale=0.1),
    "fc": ParamSpec(short="fc", key="robot_coulomb_nm", side=Side.ROBOT, unit="N·m",
                    lower=0.0, upper=math.inf, scale=0.01),
    "fce": ParamSpec(short="fce", key="environment_coulomb_nm", side=Side.ENVIRONMENT,
                     unit="N·m", lower=0.0, upper=math.inf, scale=0.05),
    "fs": ParamSpec(short="fs", key="robot_stribeck_excess_nm", side=Side.ROBOT, unit="N·m",
                    lower=0.0, upper=math.inf, scale=0.01, rig=False),
    "vs": ParamSpec(short="vs", key="robot_stribeck_velocity_rad_s", side=Side.ROBOT,
                    unit="rad/s", lower=1e-3, upper=math.inf, scale=0.05),
    "fw": ParamSpec(short="fw", key="robot_friction_width_rad_s", side=Side.ROBOT,
                    unit="rad/s", lower=1e-3, upper=math.inf, scale=0.02),
    "dc": ParamSpec(short="dc", key="contact_damping_ns_per_m", side=Side.ROBOT, unit="N·s/m",
                    lower=0.0, upper=math.inf, scale=1.0),
    "delay": ParamSpec(short="delay", key="load_cell_delay_s", side=Side.ROBOT, unit="s",
                       lower=-0.02, upper=0.02, scale=1e-3, rig=False),
    "gain": ParamSpec(short="gain", key="force_gain", side=Side.SENSOR, unit="1",
                      lower=0.5, upper=2.0, scale=1.0, rig=False),
    "kc": ParamSpec(short="kc", key="contact_stiffness_n_per_m", side=Side.ROBOT, unit="N/m",
                    lower=1.0, upper=math.inf, scale=100.0),
    "kr": ParamSpec(short="kr", key="kr_nm_per_rad", side=Side.ROBOT, unit="N·m/rad",
                    lower=0.01, upper=math.inf, scale=1.0),
    "offset": ParamSpec(short="offset", key="force_offset_n", side=Side.SENSOR, unit="N",
                        lower=-10.0, upper=10.0, scale=0.1, rig=False),
    "s0": ParamSpec(short="s0", key="robot_bristle_stiffness_nm_per_rad", side=Side.ROBOT,
                    unit="N·m/rad", lower=1.0, upper=1e4, scale=100.0),
}
"""Every parameter ``--params`` accepts, by short name (the ``key`` is accepted too)."""

DEFAULT_PARAMS: tuple[str, ...] = ("kr", "cir", "cie")
DEFAULT_NUISANCE: tuple[str, ...] = ("kc", "dc")
"""Fitted alongside ``--params`` by default, reported apart (``"nuisance"``): the contact law's
stiffness and damping. A plant whose contact differs from the nominal one makes the twin's
peak forces wrong whatever ``kr``/``cir`` are; held at nominal, the fit bends ``kr`` and ``cir``
to make up for it and reports them with confident, wrong intervals (the shipped campaign's
contact is 25 % stiffer: kr 17 % low). Fitted, they take up that difference, and the
intervals of the requested parameters account for them (one Jacobian)."""


def parse_params(text: str | Sequence[str], *, flag: str = "--params") -> tuple[ParamSpec, ...]:
    """``"kr,cir,cie"`` (short names or keys) → the specs, in the order given, no duplicates."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    by_key = {spec.key: spec for spec in PARAMETERS.values()}
    out: list[ParamSpec] = []
    for name in names:
        if not name:
            continue
        spec = PARAMETERS.get(name) or by_key.get(name)
        if spec is None:
            known = ", ".join(f"{s.short} ({s.key})" for s in PARAMETERS.values())
            raise IdentifyError(f"{flag}: unknown parameter {name!r}; known: {known}")
        if spec not in out:
            out.append(spec)
    if not out:
        raise IdentifyError(f"{flag}: no parameter given; e.g. {flag} "
                            + ("kr,cir,cie" if flag == "--params" else "kc,dc (or none)"))
    return tuple(out)


def parse_nuisance(text: str | Sequence[str],
                   params: Sequence[ParamSpec] = ()) -> tuple[ParamSpec, ...]:
    """``--nuisance``: ``"kc,dc"`` → the specs, ``"none"`` (or empty) → none; a parameter
    already in ``params`` is left out (it is requested, so reported as such)."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names or [n.lower() for n in names] == ["none"]:
        return ()
    return tuple(s for s in parse_params(names, flag="--nuisance") if s not in params)


RIG_KEYS = frozenset(s.key for s in PARAMETERS.values() if s.rig)
"""The keys of the parameters that are :class:`~rigtwin.twin.params.RigParams` fields."""
ROBOT_KEYS = ("kr_nm_per_rad", "cir_nms_per_rad", "contact_stiffness_n_per_m",
              "contact_damping_ns_per_m", "load_cell_delay_s", "robot_coulomb_nm",
              "robot_stribeck_excess_nm", "robot_stribeck_velocity_rad_s",
              "robot_friction_width_rad_s", "robot_bristle_stiffness_nm_per_rad")
"""The keys whose change needs new twin replays (the robot side and the load cell's delay)."""

STRIBECK_EXCESS = "robot_stribeck_excess_nm"
"""The fitted form of the Stribeck hump: ``Fs − Fc ≥ 0`` [N·m] (so that every iterate has
``Fs ≥ Fc``); ``identified.toml`` carries ``robot_stribeck_nm = Fc + (Fs − Fc)``."""


def rig_overrides(values: Mapping[str, float]) -> dict[str, float]:
    """The :class:`~rigtwin.twin.params.RigParams` overrides of fitted ``values``: rig keys as
    they are, :data:`STRIBECK_EXCESS` as ``robot_stribeck_nm`` (``Fc`` from ``values`` or 0)."""
    out = {k: float(v) for k, v in values.items() if k in RIG_KEYS}
    if STRIBECK_EXCESS in values:
        out["robot_stribeck_nm"] = (float(values.get("robot_coulomb_nm", 0.0))
                                    + float(values[STRIBECK_EXCESS]))
    return out
