"""Actuator terms (docs/actuator.md) the twin tests switch on: every one, or the robot's alone."""

from __future__ import annotations

ROBOT_TERMS: dict[str, float] = {
    "robot_coulomb_nm": 0.3, "robot_stribeck_nm": 0.45, "robot_stribeck_velocity_rad_s": 0.05,
    "controller_period_s": 1e-3, "controller_delay_periods": 1, "velocity_average_samples": 3,
    "robot_torque_limit_nm": 4.0,
}
"""Gearhead friction with a Stribeck hump and the EPOS loop (1 kHz, one period late, velocity
averaged over three samples, limited)."""

EVERY_TERM: dict[str, float] = {
    **ROBOT_TERMS,
    "environment_coulomb_nm": 0.4, "environment_stribeck_nm": 0.5,
    "environment_stribeck_velocity_rad_s": 0.1,
}
"""The robot's terms and the plate's friction."""

SMOOTH_TERMS: dict[str, float] = {
    "robot_coulomb_nm": 0.3, "robot_friction_width_rad_s": 0.03,
    "environment_coulomb_nm": 0.4, "environment_friction_width_rad_s": 0.05,
}
"""The smooth law on both joints: Coulomb levels reached through ``tanh(ω/w)``."""

LUGRE_TERMS: dict[str, float] = {
    "robot_coulomb_nm": 0.3, "robot_stribeck_nm": 0.45, "robot_stribeck_velocity_rad_s": 0.05,
    "robot_bristle_stiffness_nm_per_rad": 60.0, "robot_bristle_damping_nms_per_rad": 0.3,
    "environment_coulomb_nm": 0.4, "environment_bristle_stiffness_nm_per_rad": 100.0,
}
"""The dynamic law on both joints: LuGre with a Stribeck hump on the robot, Dahl's model (no
hump, no bristle damping) on the plate."""
