"""The rig's URDF: shipped file, masses and inertias, the inertia seen at each pinion, the gears."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet
import pytest

from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.pybullet_twin import RigHandle, connect_rig, render_frame, set_state
from rigtwin.twin.urdf import (
    ENV_PINION,
    ENV_RACK,
    LINKS,
    LOAD_CELL,
    PLATE,
    REPO_URDF_PATH,
    ROBOT_PINION,
    ROBOT_RACK,
    link_specs,
    rig_urdf,
    shipped_urdf_path,
)

PARAMS = RigParams()
DT = 1e-3


@pytest.fixture
def rig() -> Iterator[RigHandle]:
    handle = connect_rig(PARAMS, dt_s=DT, urdf_path=shipped_urdf_path())
    try:
        yield handle
    finally:
        handle.disconnect()


def test_shipped_urdf_is_the_default_rendering() -> None:
    assert REPO_URDF_PATH.is_file()
    assert shipped_urdf_path() == REPO_URDF_PATH
    assert REPO_URDF_PATH.read_text(encoding="utf-8") == rig_urdf(PARAMS), (
        "urdf/rig.urdf is stale: regenerate with `python -m rigtwin.twin.urdf > urdf/rig.urdf`"
    )


def test_links_masses_and_inertias_from_file(rig: RigHandle) -> None:
    n = pybullet.getNumJoints(rig.body, physicsClientId=rig.client)
    names = [pybullet.getJointInfo(rig.body, j, physicsClientId=rig.client)[12].decode()
             for j in range(n)]
    assert tuple(names) == LINKS
    for j, spec in enumerate(link_specs(PARAMS)):
        info = pybullet.getDynamicsInfo(rig.body, j, physicsClientId=rig.client)
        assert info[0] == pytest.approx(spec.mass_kg, rel=1e-6), spec.name
        assert info[2] == pytest.approx(spec.inertia_kgm2, rel=1e-6), spec.name
    mass = [pybullet.getDynamicsInfo(rig.body, j, physicsClientId=rig.client)[0]
            for j in range(n)]
    assert mass[ROBOT_RACK] + mass[LOAD_CELL] == pytest.approx(8.2, rel=0.01)
    assert mass[ENV_RACK] + mass[PLATE] == pytest.approx(12.4, rel=0.01)
    for pinion, rotor in ((ROBOT_PINION, 1.01e-5), (ENV_PINION, 8.01e-5)):
        axial = pybullet.getDynamicsInfo(rig.body, pinion, physicsClientId=rig.client)[2][1]
        assert axial == pytest.approx(rotor + 6.4e-4, rel=0.01)


def test_no_collision_shapes(rig: RigHandle) -> None:
    for link in range(-1, len(LINKS)):
        assert pybullet.getCollisionShapeData(rig.body, link, physicsClientId=rig.client) == ()


@pytest.mark.parametrize(("pinion", "expected"), [(ROBOT_PINION, 0.013770), (ENV_PINION, 0.020560)])
def test_inertia_seen_at_the_pinion(rig: RigHandle, pinion: int, expected: float) -> None:
    """``J = τ / θ̈`` from rest under a known torque, the gear constraint carrying the rack."""
    assert pytest.approx(expected, rel=1e-3) == (PARAMS.Jr_kgm2 if pinion == ROBOT_PINION
                                                  else PARAMS.Je_kgm2)
    torque, steps = 0.02, 300
    for _ in range(steps):
        pybullet.setJointMotorControlArray(rig.body, [pinion], pybullet.TORQUE_CONTROL,
                                           forces=[torque], physicsClientId=rig.client)
        pybullet.stepSimulation(physicsClientId=rig.client)
    omega = pybullet.getJointState(rig.body, pinion, physicsClientId=rig.client)[1]
    measured = torque * steps * DT / omega
    assert measured == pytest.approx(expected, rel=0.01)


def test_no_hidden_damping_or_motors(rig: RigHandle) -> None:
    """Default velocity motors off and PyBullet's 0.04 link damping zeroed: a coasting rig keeps
    its speed (getDynamicsInfo does not report the damping, so the test watches its effect)."""
    set_state(rig, PARAMS.pinion_radius_m, 0.0, -3.0, 4.0, 20.0)
    for _ in range(1000):
        pybullet.stepSimulation(physicsClientId=rig.client)
    states = pybullet.getJointStates(rig.body, [ROBOT_PINION, ENV_PINION],
                                     physicsClientId=rig.client)
    assert states[0][1] == pytest.approx(-3.0, rel=1e-9)
    assert states[1][1] == pytest.approx(20.0, rel=1e-9)
    assert states[1][0] == pytest.approx(4.0 + 20.0 * 1000 * DT, rel=1e-9)


def test_gear_keeps_rack_at_r_theta(rig: RigHandle) -> None:
    """Bullet's gear: ``q̇_rack + ratio·q̇_pinion = 0`` with ``ratio = −r`` ⇒ ``x = r·θ``."""
    r = PARAMS.pinion_radius_m
    set_state(rig, r, 0.3, -2.0, 4.0, 25.0)
    worst = 0.0
    for i in range(2000):
        tau = 0.5 * math.sin(0.01 * i)
        pybullet.setJointMotorControlArray(
            rig.body, [ROBOT_PINION, ROBOT_RACK, ENV_PINION, ENV_RACK], pybullet.TORQUE_CONTROL,
            forces=[tau, 3.0 * tau, -tau, 5.0], physicsClientId=rig.client)
        pybullet.stepSimulation(physicsClientId=rig.client)
        states = pybullet.getJointStates(rig.body, [0, 1, 3, 4], physicsClientId=rig.client)
        for rack, pinion in ((1, 0), (3, 2)):
            worst = max(worst, abs(states[rack][0] - r * states[pinion][0]),
                        abs(states[rack][1] - r * states[pinion][1]))
    assert worst < 1e-9


def test_render_frame_shows_the_rig(rig: RigHandle) -> None:
    frame = render_frame(rig, width=160, height=90)
    assert frame.shape == (90, 160, 3)
    assert frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # not a blank image


def test_inertia_override_lands_on_the_pinion() -> None:
    params = RigParams(robot_inertia_kgm2=0.08)
    specs = link_specs(params)
    assert specs[ROBOT_PINION].inertia_kgm2[1] == pytest.approx(0.08 - 8.2 * 0.04**2)
    with pytest.raises(ParameterError, match="robot_inertia_kgm2"):
        link_specs(RigParams(robot_inertia_kgm2=0.01))
    with pytest.raises(ParameterError, match="load-cell part"):
        link_specs(RigParams(robot_mass_kg=0.1))
