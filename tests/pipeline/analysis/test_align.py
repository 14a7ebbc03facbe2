"""Alignment: windows, noise levels, load-cell delay, contact offsets, pairing with twin runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigtwin.pipeline.analysis.align import (
    collision_windows,
    contact_offset,
    force_offset,
    load_cell_delay,
    noise_levels,
    pair_runs,
    params_from_meta,
    window_delays,
    xcorr_delay,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.schema import LogMeta
from rigtwin.twin.damping import make_profile
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import PhysicalModel
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import NOMINAL, PLANT, delayed, noisy

ODE = PhysicalModel(rtol=1e-7, atol=1e-9)
PROFILE = make_profile("hyperbolic", eta=1.0, params=PLANT)


@pytest.fixture(scope="module")
def clean() -> Signals:
    return ODE(PLANT, PROFILE, duration_s=PLANT.trajectory.duration_for(3))


def _meta(log: str, source: str = "hardware") -> LogMeta:
    return LogMeta(source=source, campaign="c", log=log, profile="hyperbolic", eta=1.0,
                   damping_nms_per_rad=None, params=NOMINAL.as_flat_dict(), key=log)


def test_noise_levels_recover_white_noise_and_floor_quantised_signals() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(5000) / 1000.0
    smooth = 4.7 + 4.97 * np.sin(2 * np.pi * t)
    q_e = 2 * math.pi / 2000
    sig = Signals(t_s=t, theta_r_rad=np.zeros_like(t), omega_r_rad_s=smooth * 0,
                  theta_e_rad=np.round(smooth / q_e) * q_e,
                  omega_e_rad_s=smooth, force_n=rng.normal(0.0, 0.05, len(t)),
                  tau_r_nm=t * 0, damping_nms_per_rad=t * 0)
    nz = noise_levels(sig)
    assert nz.force_n == pytest.approx(0.05, rel=0.1)
    # a robot that never moves: the encoder's resolution, not zero
    assert nz.theta_r_rad == pytest.approx(2 * math.pi / (4 * 500 * 81) / math.sqrt(12))
    assert nz.theta_e_rad >= q_e / math.sqrt(12) * 0.99


def test_force_offset_is_the_median_out_of_contact() -> None:
    t = np.arange(6) / 1000.0
    zeros = np.zeros_like(t)
    force = np.array([0.1, 0.3, np.nan, 20.0, 0.2, 0.4])  # NaN and the contact sample left out
    sig = Signals(t_s=t, theta_r_rad=zeros, omega_r_rad_s=zeros, theta_e_rad=zeros,
                  omega_e_rad_s=zeros, force_n=force, tau_r_nm=zeros, damping_nms_per_rad=zeros)
    assert force_offset(sig, SegmentThresholds()) == pytest.approx(0.25)
    always_pressed = Signals(t_s=t, theta_r_rad=zeros, omega_r_rad_s=zeros, theta_e_rad=zeros,
                             omega_e_rad_s=zeros, force_n=zeros + 5.0, tau_r_nm=zeros,
                             damping_nms_per_rad=zeros)
    assert force_offset(always_pressed, SegmentThresholds()) == 0.0


def test_xcorr_delay_sub_sample() -> None:
    t = np.arange(200) / 1000.0
    pulse = np.exp(-(((t - 0.08) / 0.01) ** 2))
    later = np.exp(-(((t - 0.08 - 0.0023) / 0.01) ** 2))
    assert xcorr_delay(pulse, later, 1e-3) == pytest.approx(0.0023, abs=2e-4)
    assert xcorr_delay(later, pulse, 1e-3) == pytest.approx(-0.0023, abs=2e-4)


def test_collision_windows_cover_onset_and_skip_cut_short(clean: Signals) -> None:
    windows = collision_windows("x", clean)
    assert [w.collision for w in windows] == [1, 2, 3]
    for w in windows:
        assert w.onset_s == pytest.approx(0.03, abs=1.5e-3)
        assert w.duration_s == pytest.approx(0.53, abs=2e-3)
        assert w.force_n[0] < 0.5
    cut = Signals(**{k: v[: windows[-1].index + 200] for k, v in clean.columns().items()})
    assert [w.collision for w in collision_windows("x", cut)] == [1, 2]


def test_load_cell_delay_from_the_encoders_despite_wrong_nominal_gains(clean: Signals) -> None:
    rng = np.random.default_rng(2)
    sig = delayed(noisy(clean, rng), 0.0015)
    windows = collision_windows("x", sig)
    # nominal kr, cir are 13 % off the plant's: the regression fits them along with the lag
    profile = make_profile("hyperbolic", eta=1.0, params=NOMINAL)
    delay = load_cell_delay(windows, NOMINAL, profile)
    assert delay == pytest.approx(0.0015, abs=3e-4)
    each = window_delays(windows, NOMINAL, profile)
    assert len(each) == 3
    assert np.mean(each) == pytest.approx(0.0015, abs=5e-4)


def test_contact_offset_recovers_the_unseen_per_strike_offset() -> None:
    variation = StrikeVariation(contact_stiffness_rel_std=0.0, friction_rel_std=0.0,
                                contact_offset_std_rad=0.02, seed=3)
    duration = PLANT.trajectory.duration_for(4)
    sig = ODE(PLANT, PROFILE, duration_s=duration, variation=variation)
    draws = variation.draw(PLANT.trajectory.cycle(duration))
    windows = collision_windows("x", noisy(sig, np.random.default_rng(3)))
    assert len(windows) == 4
    for w in windows:
        truth = draws.contact_offset_rad[draws.index(PLANT.trajectory.cycle(w.t_on_s))]
        assert contact_offset(w, 0.0, params=PLANT) == pytest.approx(truth, abs=3e-3)


def test_pair_runs_pairs_by_condition_and_number(clean: Signals) -> None:
    hardware = delayed(clean, 0.002)
    pairs = pair_runs([(_meta("hw"), hardware)], [(_meta("run", "twin"), clean)])
    assert [p.hardware.collision for p in pairs] == [1, 2, 3]
    assert [p.twin.collision for p in pairs] == [1, 2, 3]
    for p in pairs:
        assert p.delay_s == pytest.approx(0.0, abs=1.5e-3)  # onsets aligned already
    other = _meta("run", "twin")
    other = LogMeta(**{**other.__dict__, "profile": "peak_constant", "damping_nms_per_rad": 1.0})
    assert pair_runs([(_meta("hw"), hardware)], [(other, clean)]) == []


def test_params_from_meta_reads_flat_and_nested_layouts() -> None:
    p = RigParams(kr_nm_per_rad=9.5)
    assert params_from_meta(p.as_flat_dict()) == p
    nested = params_from_meta(p.to_manifest())
    assert nested.kr_nm_per_rad == 9.5
    assert nested.Jr_kgm2 == pytest.approx(p.Jr_kgm2)
    with pytest.raises(PipelineError, match=r"log x: the recorded rig parameters are invalid"):
        params_from_meta({"kr_nm_per_rad": "eight"}, where="log x")
