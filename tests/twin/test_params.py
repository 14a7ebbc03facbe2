"""Rig parameters: paper defaults, manifest overrides, TOML round trip."""

from __future__ import annotations

import math
import tomllib

import pytest
import tomli_w
from hypothesis import given
from hypothesis import strategies as st

from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import MANIFEST_RIG_KEYS, MotorParams, RigParams, Trajectory


def test_paper_inertias() -> None:
    p = RigParams()
    assert p.Jr_kgm2 == pytest.approx(0.013770, rel=1e-4)
    assert p.Je_kgm2 == pytest.approx(0.020560, rel=1e-4)


def test_inertia_override_wins_over_parts() -> None:
    p = RigParams.from_manifest({"robot_inertia_kgm2": 0.08})
    assert p.Jr_kgm2 == 0.08


def test_manifest_keys_are_those_of_logs_md() -> None:
    assert "kr_nm_per_rad" in MANIFEST_RIG_KEYS
    assert "cie_feedforward_nms_per_rad" not in MANIFEST_RIG_KEYS
    with pytest.raises(ParameterError, match=r"unknown key 'cie_feedforward_nms_per_rad'"):
        RigParams.from_manifest({"cie_feedforward_nms_per_rad": 0.3})


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"kr": 8.0}, r"\[rig\]: unknown key 'kr'; known keys are"),
        ({"kr_nm_per_rad": "8"}, r"\[rig\]\.kr_nm_per_rad must be a number"),
        ({"kr_nm_per_rad": True}, r"must be a number"),
        ({"kr_nm_per_rad": -1.0}, r"must be >= 0"),
        ({"trajectory": {"period_s": 1.0}}, r"\[rig\]\.trajectory: unknown key 'period_s'"),
        ({"trajectory": 3}, r"\[rig\]\.trajectory must be a table"),
        ({"robot_motor": {"counts_per_turn": 500.5}}, r"counts_per_turn must be an integer"),
        ({"c0_nms_per_rad": 6.0}, r"cmax_nms_per_rad = 5.0 is below c0_nms_per_rad"),
        ({"trajectory": {"frequency_hz": 0}}, r"frequency_hz must be > 0"),
    ],
)
def test_bad_overrides_name_the_key(table: dict[str, object], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        RigParams.from_manifest(table)


positive = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False)


@given(kr=positive, cir=positive, kc=positive, l0=st.floats(-10, 10), f=positive,
       cpt=st.integers(1, 10_000), qc=st.integers(-(2**31), 2**31 - 1))
def test_overrides_round_trip_through_toml(
    kr: float, cir: float, kc: float, l0: float, f: float, cpt: int, qc: int
) -> None:
    params = RigParams.from_manifest(
        {
            "kr_nm_per_rad": kr,
            "cir_nms_per_rad": cir,
            "contact_stiffness_n_per_m": kc,
            "trajectory": {"l0_rad": l0, "frequency_hz": f},
            "robot_motor": {"counts_per_turn": cpt},
            "environment_motor": {"environment_contact_qc": qc},
        }
    )
    text = tomli_w.dumps({"rig": params.to_manifest()})
    again = RigParams.from_manifest(tomllib.loads(text)["rig"])
    assert again.to_manifest() == params.to_manifest()
    assert again.Jr_kgm2 == params.Jr_kgm2
    assert again.trajectory == params.trajectory
    assert again.robot_motor == params.robot_motor


def test_trajectory_and_cycles() -> None:
    tr = Trajectory()
    assert tr.theta(0.0) == pytest.approx(4.7)
    assert tr.omega(0.0) == pytest.approx(4.97 * 2 * math.pi)
    assert tr.cycle(0.1) == 0
    assert tr.cycle(0.7) == 1  # the first strike is near t = 0.7 s
    assert tr.cycle(1.7) == 2
    assert tr.duration_for(10) > 9.7 + 0.5


@given(theta=st.floats(-100, 100), omega=st.floats(-1e3, 1e3), tau=st.floats(-50, 50),
       gear=st.sampled_from([1.0, 81.0, 3.5]), cpt=st.integers(1, 4096))
def test_motor_conversions_invert(theta: float, omega: float, tau: float, gear: float,
                                  cpt: int) -> None:
    m = MotorParams(counts_per_turn=cpt, gear_ratio=gear)
    assert m.qc_to_rad(m.rad_to_qc(theta)) == pytest.approx(theta, abs=1e-9)
    assert m.rpm_to_rad_s(m.rad_s_to_rpm(omega)) == pytest.approx(omega, abs=1e-9)
    assert m.ma_to_nm(m.nm_to_ma(tau)) == pytest.approx(tau, abs=1e-9)


def test_one_turn_of_the_motor_is_one_gear_step_of_the_pinion() -> None:
    m = MotorParams(counts_per_turn=500, gear_ratio=81)
    assert m.qc_to_rad(4 * 500 * 81) == pytest.approx(2 * math.pi)
    assert m.rpm_to_rad_s(81 * 60) == pytest.approx(2 * math.pi)
