"""The rig's URDF: one multibody, generated from :class:`RigParams` (docs/rig.md, "Model 2").

Layout (x along the racks, the plate approaching from +x, pinion axes along +y):

======  ================  ==========  ==============================================
index   link              joint       what it carries
======  ================  ==========  ==============================================
-1      ``base``          (fixed)     rail and bearing blocks, massless for dynamics
0       ``robot_pinion``  revolute    ``Irm + Ip`` about its axis
1       ``robot_rack``    prismatic   carriage, ``mr − m_cell``
2       ``load_cell``     fixed       the 3D-printed part with the 50 N cell, ``m_cell``
3       ``env_pinion``    revolute    ``Iem + Ip``
4       ``env_rack``      prismatic   carriage, ``me − m_plate``
5       ``plate``         fixed       the aluminium plate, ``m_plate``
======  ================  ==========  ==============================================

Each pinion sits under its rack's pitch line (at height ``r``), so a positive rotation about +y
drives the rack towards +x: ``x = r·θ``. The twin couples each pinion to its rack with a
``JOINT_GEAR`` constraint (inside this one body); the inertia seen at the pinion is then
``J = I_pinion_link + (m_carriage + m_part)·r²``, i.e. docs/rig.md's ``Jr`` and ``Je``. The
load-cell face and the plate's face coincide when ``θe = θr`` (both joints at zero touch). No link
has a collision shape: the plate–cell contact is the twin's own model, and PyBullet must not add
one.

The shipped ``urdf/rig.urdf`` is :func:`rig_urdf` of the default parameters (a test keeps them
identical). The twin does not read the shipped file: it renders the URDF of the run's own
parameters (so inertia overrides take effect) into a temporary file. :func:`shipped_urdf_path`
returns the repository's file when the package runs from a checkout and otherwise writes the
default rendering to the user's temporary directory, so an installed wheel needs no package data.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = [
    "ENV_PINION",
    "ENV_RACK",
    "LINKS",
    "LOAD_CELL",
    "LOAD_CELL_MASS_KG",
    "PLATE",
    "PLATE_MASS_KG",
    "REPO_URDF_PATH",
    "ROBOT_PINION",
    "ROBOT_RACK",
    "LinkSpec",
    "link_specs",
    "rig_urdf",
    "shipped_urdf_path",
]

ROBOT_PINION, ROBOT_RACK, LOAD_CELL, ENV_PINION, ENV_RACK, PLATE = range(6)
LINKS: tuple[str, ...] = (
    "robot_pinion", "robot_rack", "load_cell", "env_pinion", "env_rack", "plate",
)
"""Link (and joint) names in PyBullet index order."""

LOAD_CELL_MASS_KG = 0.2
"""The 3D-printed part with its cell; the robot carriage gets ``mr − LOAD_CELL_MASS_KG``."""
PLATE_MASS_KG = 0.8
"""A 200 × 150 × 10 mm aluminium plate (≈ 0.81 kg); the carriage gets ``me − PLATE_MASS_KG``."""

ENV_PINION_X_M = 0.30
"""x of the environment pinion; the plate face sits at ``ENV_PINION_X_M − _PLATE_REACH_M``."""
_CELL_FACE_M = 0.05   # x of the load-cell face at θr = 0 (robot carriage frame at x = 0)
_PLATE_REACH_M = ENV_PINION_X_M - _CELL_FACE_M
_PINION_MASS_KG = 0.8  # a steel pinion of Ip = 6.4e-4 kg·m² as a 40 mm disc: m = 2·Ip/r²

REPO_URDF_PATH = Path(__file__).resolve().parent.parent / "urdf" / "rig.urdf"
"""``urdf/rig.urdf`` of a source checkout (absent in an installed wheel)."""


@dataclass(frozen=True, kw_only=True)
class LinkSpec:
    """Mass [kg] and principal inertias about the link's centre of mass [kg·m²] of one link."""

    name: str
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]


def _box_inertia(mass: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (
        mass * (sy * sy + sz * sz) / 12.0,
        mass * (sx * sx + sz * sz) / 12.0,
        mass * (sx * sx + sy * sy) / 12.0,
    )


def _pinion_inertia(axial: float, name: str) -> tuple[float, float, float]:
    if not (axial > 0 and math.isfinite(axial)):
        raise ParameterError(
            f"{name}: the inertia at the pinion leaves {axial!r} kg·m² for the pinion and rotor; "
            "raise the inertia override or lower the moving mass"
        )
    return (axial / 2.0, axial, axial / 2.0)


_CARRIAGE_BOX = (0.30, 0.06, 0.05)
_CELL_BOX = (0.03, 0.05, 0.05)
_ENV_CARRIAGE_BOX = (0.30, 0.06, 0.05)
_PLATE_BOX = (0.01, 0.20, 0.15)


def link_specs(params: RigParams) -> tuple[LinkSpec, ...]:
    """Mass and inertia of every link, in index order, so that ``Jr``/``Je`` match ``params``.

    The axial inertia of each pinion link is ``J − m·r²`` (``= Irm + Ip`` with the defaults), so
    a campaign's ``robot_inertia_kgm2`` / ``environment_inertia_kgm2`` overrides land there.
    """
    r = params.pinion_radius_m
    mr, me = params.robot_mass_kg, params.environment_mass_kg
    if mr <= LOAD_CELL_MASS_KG or me <= PLATE_MASS_KG:
        raise ParameterError(
            f"robot_mass_kg = {mr} must exceed the load-cell part ({LOAD_CELL_MASS_KG} kg) and "
            f"environment_mass_kg = {me} the plate ({PLATE_MASS_KG} kg)"
        )
    m_rc, m_ec = mr - LOAD_CELL_MASS_KG, me - PLATE_MASS_KG
    return (
        LinkSpec(name=LINKS[0], mass_kg=_PINION_MASS_KG,
                 inertia_kgm2=_pinion_inertia(params.Jr_kgm2 - mr * r * r, "robot_inertia_kgm2")),
        LinkSpec(name=LINKS[1], mass_kg=m_rc, inertia_kgm2=_box_inertia(m_rc, *_CARRIAGE_BOX)),
        LinkSpec(name=LINKS[2], mass_kg=LOAD_CELL_MASS_KG,
                 inertia_kgm2=_box_inertia(LOAD_CELL_MASS_KG, *_CELL_BOX)),
        LinkSpec(name=LINKS[3], mass_kg=_PINION_MASS_KG,
                 inertia_kgm2=_pinion_inertia(params.Je_kgm2 - me * r * r,
                                              "environment_inertia_kgm2")),
        LinkSpec(name=LINKS[4], mass_kg=m_ec, inertia_kgm2=_box_inertia(m_ec, *_ENV_CARRIAGE_BOX)),
        LinkSpec(name=LINKS[5], mass_kg=PLATE_MASS_KG,
                 inertia_kgm2=_box_inertia(PLATE_MASS_KG, *_PLATE_BOX)),
    )


def _f(x: float) -> str:
    return f"{x:.9g}"


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(spec: LinkSpec) -> str:
    ixx, iyy, izz = spec.inertia_kgm2
    return (
        f'    <inertial>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(spec.mass_kg)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0"'
        f' izz="{_f(izz)}"/>\n'
        f"    </inertial>\n"
    )


def _visual(geometry: str, xyz: tuple[float, float, float], material: str,
            rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> str:
    return (
        f'    <visual>\n      <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>\n'
    )


def _box(sx: float, sy: float, sz: float) -> str:
    return f'<box size="{_v(sx, sy, sz)}"/>'


def _link(spec: LinkSpec, *visuals: str) -> str:
    return f'  <link name="{spec.name}">\n{_inertial(spec)}{"".join(visuals)}  </link>\n'


def _joint(name: str, kind: str, parent: str, xyz: tuple[float, float, float],
           axis: tuple[float, float, float] | None = None) -> str:
    out = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
    out += f'    <child link="{name}"/>\n    <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
    if axis is not None:
        out += f'    <axis xyz="{_v(*axis)}"/>\n'
        # lower > upper: PyBullet creates no joint-limit constraint (the rig has none either)
        out += '    <limit lower="1" upper="-1" effort="1e6" velocity="1e3"/>\n'
    return out + "  </joint>\n"


_MATERIALS = {
    "frame": "0.35 0.35 0.38 1", "steel": "0.15 0.15 0.17 1", "robot": "0.13 0.38 0.75 1",
    "cell": "0.90 0.45 0.10 1", "env": "0.55 0.57 0.60 1", "aluminium": "0.85 0.87 0.90 1",
}


def rig_urdf(params: RigParams | None = None) -> str:
    """The URDF text of the rig for ``params`` (default: the paper's values)."""
    params = params or RigParams()
    specs = link_specs(params)
    r = params.pinion_radius_m
    cx, cy, cz = _CARRIAGE_BOX
    pinion_geom = f'<cylinder radius="{_f(r)}" length="0.03"/>'
    about_y = (math.pi / 2.0, 0.0, 0.0)
    rack_z = cz / 2.0 + 0.005  # carriage body above the rack's pitch line
    rack = _box(cx, 0.02, 0.01)
    materials = "".join(
        f'  <material name="{k}"><color rgba="{v}"/></material>\n' for k, v in _MATERIALS.items()
    )
    base = (
        '  <link name="base">\n'
        '    <inertial>\n      <mass value="0"/>\n'
        '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n'
        + _visual(_box(0.9, 0.30, 0.02), (0.15, 0.0, -r - 0.03), "frame")
        + _visual(_box(0.05, 0.03, 0.06), (0.0, 0.035, -0.01), "frame")
        + _visual(_box(0.05, 0.03, 0.06), (ENV_PINION_X_M, 0.035, -0.01), "frame")
        + "  </link>\n"
    )
    cell_x = _CELL_FACE_M - _CELL_BOX[0] / 2.0
    plate_x = -_PLATE_REACH_M + _PLATE_BOX[0] / 2.0
    return (
        '<?xml version="1.0"?>\n'
        "<!-- Generated by twin/urdf.py (rig_urdf) from the paper's parameters; "
        "regenerate with `python -m rigtwin.twin.urdf > urdf/rig.urdf`. -->\n"
        '<robot name="collision_rig">\n'
        + materials
        + base
        + _joint(LINKS[0], "revolute", "base", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
        + _link(specs[0], _visual(pinion_geom, (0.0, 0.0, 0.0), "steel", about_y))
        + _joint(LINKS[1], "prismatic", "base", (0.0, 0.0, r), (1.0, 0.0, 0.0))
        + _link(specs[1], _visual(rack, (-cx / 2.0 + 0.02, 0.0, 0.005), "steel"),
                _visual(_box(cx, cy, cz), (-cx / 2.0 + 0.02, 0.0, rack_z + 0.005), "robot"))
        + _joint(LINKS[2], "fixed", "robot_rack", (cell_x, 0.0, rack_z + 0.005))
        + _link(specs[2], _visual(_box(*_CELL_BOX), (0.0, 0.0, 0.0), "cell"))
        + _joint(LINKS[3], "revolute", "base", (ENV_PINION_X_M, 0.0, 0.0), (0.0, 1.0, 0.0))
        + _link(specs[3], _visual(pinion_geom, (0.0, 0.0, 0.0), "steel", about_y))
        + _joint(LINKS[4], "prismatic", "base", (ENV_PINION_X_M, 0.0, r), (1.0, 0.0, 0.0))
        + _link(specs[4],
                _visual(rack, (_ENV_CARRIAGE_BOX[0] / 2.0 - 0.03, 0.0, 0.005), "steel"),
                _visual(_box(*_ENV_CARRIAGE_BOX),
                        (_ENV_CARRIAGE_BOX[0] / 2.0 - 0.03, 0.0, rack_z + 0.005), "env"),
                _visual(_box(-plate_x - 0.03 + 0.005, 0.03, 0.02),
                        ((plate_x - 0.03) / 2.0, 0.0, rack_z + 0.005), "env"))
        + _joint(LINKS[5], "fixed", "env_rack", (plate_x, 0.0, rack_z + 0.005))
        + _link(specs[5], _visual(_box(*_PLATE_BOX), (0.0, 0.0, 0.0), "aluminium"))
        + "</robot>\n"
    )


def shipped_urdf_path() -> Path:
    """Path of the URDF of the default parameters: ``urdf/rig.urdf`` of a checkout, else a copy
    rendered into the temporary directory (an installed wheel ships no data files)."""
    if REPO_URDF_PATH.is_file():
        return REPO_URDF_PATH
    path = Path(tempfile.gettempdir()) / "rigtwin" / "rig.urdf"
    text = rig_urdf()
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{id(text)}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return path


if __name__ == "__main__":
    print(rig_urdf(), end="")
