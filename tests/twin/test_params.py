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


# ---------------------------------------------------------------- actuator keys (docs/actuator.md)

ACTUATOR = {
    "robot_coulomb_nm": 0.3, "robot_stribeck_nm": 0.45, "robot_stribeck_velocity_rad_s": 0.05,
    "environment_coulomb_nm": 0.4, "environment_stribeck_nm": 0.5,
    "environment_stribeck_velocity_rad_s": 0.1, "controller_period_s": 1e-3,
    "controller_delay_periods": 2, "velocity_average_samples": 4, "robot_torque_limit_nm": 6.0,
}


def test_actuator_keys_are_manifest_keys_and_round_trip() -> None:
    assert set(ACTUATOR) <= MANIFEST_RIG_KEYS
    params = RigParams.from_manifest(ACTUATOR)
    assert params.controller_delay_periods == 2
    assert isinstance(params.velocity_average_samples, int)
    table = params.to_manifest()
    assert {k: table[k] for k in ACTUATOR} == ACTUATOR
    again = RigParams.from_manifest(tomllib.loads(tomli_w.dumps({"rig": table}))["rig"])
    assert again.to_manifest() == table
    flat = {k: v for k, v in params.as_flat_dict().items() if k in ACTUATOR}
    assert RigParams.from_manifest(flat, strict=False) == params


def test_actuator_terms_are_off_by_default_and_left_out_while_off() -> None:
    p = RigParams()
    assert (p.robot_coulomb_nm, p.robot_stribeck_nm, p.controller_period_s,
            p.controller_delay_periods, p.velocity_average_samples,
            p.robot_torque_limit_nm) == (0.0, None, None, 0, 1, None)
    assert not set(ACTUATOR) & set(p.to_manifest())
    assert not set(ACTUATOR) & set(p.as_flat_dict())
    on = RigParams(robot_coulomb_nm=0.2)
    assert on.to_manifest()["robot_coulomb_nm"] == 0.2
    assert "environment_coulomb_nm" not in on.to_manifest()


def test_a_whole_float_delay_is_accepted() -> None:
    """TOML writes ``2.0`` for a float; a whole value is the integer it names."""
    p = RigParams.from_manifest({"controller_period_s": 1e-3, "controller_delay_periods": 2.0,
                                 "velocity_average_samples": 3.0})
    assert p.controller_delay_periods == 2
    assert type(p.controller_delay_periods) is int
    assert type(p.velocity_average_samples) is int


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"robot_coulomb_nm": -0.1},
         r"robot_coulomb_nm = -0\.1 must be a finite friction torque >= 0 N·m .* give 0 to turn "
         r"it off"),
        ({"environment_stribeck_nm": -1.0}, r"environment_stribeck_nm = -1\.0 must be a finite"),
        ({"robot_coulomb_nm": 0.5, "robot_stribeck_nm": 0.3},
         r"robot_stribeck_nm = 0\.3 \(the static breakaway torque Fs\) is below robot_coulomb_nm "
         r"= 0\.5; Fs must be >= Fc: raise robot_stribeck_nm or leave it out"),
        ({"robot_stribeck_nm": 0.5},
         r"robot_stribeck_nm = 0\.5 above robot_coulomb_nm = 0\.0 needs "
         r"robot_stribeck_velocity_rad_s"),
        ({"environment_stribeck_velocity_rad_s": 0.0},
         r"environment_stribeck_velocity_rad_s = 0\.0 must be > 0 rad/s"),
        ({"controller_period_s": 0.0},
         r"controller_period_s = 0\.0 must be > 0 s .* leave it out for a continuous controller"),
        ({"controller_period_s": -1e-3}, r"controller_period_s = -0\.001 must be > 0 s"),
        ({"controller_period_s": 1e-3, "controller_delay_periods": 1.5},
         r"\[rig\]\.controller_delay_periods = 1\.5 is not a whole number; the delay counts whole "
         r"controller periods: round it to an integer >= 0, or change controller_period_s"),
        ({"controller_period_s": 1e-3, "controller_delay_periods": -1},
         r"controller_delay_periods = -1 must be an integer >= 0"),
        ({"controller_delay_periods": "1"},
         r"\[rig\]\.controller_delay_periods must be a whole number, got '1'"),
        ({"controller_delay_periods": True}, r"controller_delay_periods must be a whole number"),
        ({"controller_delay_periods": 2},
         r"controller_delay_periods = 2 counts loop periods and needs controller_period_s"),
        ({"velocity_average_samples": 3},
         r"velocity_average_samples = 3 counts loop periods and needs controller_period_s"),
        ({"controller_period_s": 1e-3, "velocity_average_samples": 0},
         r"velocity_average_samples = 0 must be an integer >= 1"),
        ({"robot_torque_limit_nm": 0.0},
         r"robot_torque_limit_nm = 0\.0 must be > 0 N·m \(current limit × torque constant × "
         r"gear ratio\); leave it out for no limit"),
        ({"robot_friction_width_rad_s": 0.0},
         r"robot_friction_width_rad_s = 0\.0 must be > 0 rad/s \(the width w of the smooth law "
         r"tanh\(ω/w\)\); leave it out for exact stick-slip"),
        ({"environment_bristle_stiffness_nm_per_rad": -5.0},
         r"environment_bristle_stiffness_nm_per_rad = -5\.0 must be > 0 N·m/rad"),
        ({"robot_bristle_stiffness_nm_per_rad": 50.0, "robot_bristle_damping_nms_per_rad": -1.0},
         r"robot_bristle_damping_nms_per_rad = -1\.0 must be >= 0 N·m·s/rad"),
        ({"robot_bristle_damping_nms_per_rad": 0.2},
         r"robot_bristle_damping_nms_per_rad = 0\.2 needs robot_bristle_stiffness_nm_per_rad"),
        ({"robot_friction_width_rad_s": 0.02, "robot_bristle_stiffness_nm_per_rad": 50.0},
         r"robot_friction_width_rad_s and robot_bristle_stiffness_nm_per_rad both given: a motor "
         r"has one friction law"),
    ],
)
def test_bad_actuator_keys_name_the_key_and_the_remedy(table: dict[str, object],
                                                        message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        RigParams.from_manifest(table)


def test_bad_actuator_fields_raise_when_built_directly() -> None:
    with pytest.raises(ParameterError, match=r"controller_delay_periods = 1\.5 must be an integer"):
        RigParams(controller_period_s=1e-3, controller_delay_periods=1.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="robot_coulomb_nm = nan must be a finite"):
        RigParams(robot_coulomb_nm=math.nan)
