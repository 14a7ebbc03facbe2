"""Per-collision metrics, summary, α/β and Table I on signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from rigtwin.pipeline.analysis.metrics import (
    COMPARISON_COLUMNS,
    CONSTANTS_COLUMNS,
    SUMMARY_COLUMNS,
    TRIAL_COLUMNS,
    comparison_table,
    derive_constants,
    log_trials,
    summary_table,
    trials_table,
)
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.dataset import read_logs, write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

RATE_HZ = 1000.0
KR, CIR, C0, CMAX = 8.0, 0.8, 0.2, 5.0


def signals(n: int, *, force=None, theta=None, omega=None) -> Signals:
    zeros = np.zeros(n)
    return Signals(
        t_s=np.arange(n) / RATE_HZ,
        theta_r_rad=zeros if theta is None else np.asarray(theta, float),
        omega_r_rad_s=zeros if omega is None else np.asarray(omega, float),
        theta_e_rad=zeros,
        omega_e_rad_s=zeros,
        force_n=zeros if force is None else np.asarray(force, float),
        tau_r_nm=zeros,
        damping_nms_per_rad=zeros,
    )


def meta(profile="hyperbolic", eta=0.5, damping=None, *, log="run", params=None, **extra):
    params = RigParams().as_flat_dict() if params is None else params
    return LogMeta(
        source=extra.pop("source", "test"),
        campaign=extra.pop("campaign", "c"),
        log=log,
        profile=profile,
        eta=eta,
        damping_nms_per_rad=damping,
        params=params,
        key=content_key(log, profile, eta, damping),
        **extra,
    )


def rect(n, start, stop, value=5.0):
    f = np.zeros(n)
    f[start:stop] = value
    return f


def test_trial_columns_and_identifiers():
    n = 2000
    f = rect(n, 300, 350) + rect(n, 1000, 1050)
    rows = log_trials(signals(n, force=f), meta("peak_constant", 1.0, 1.6, log="logs/cp"))
    assert list(rows.columns) == list(TRIAL_COLUMNS)
    assert rows["collision"].tolist() == [1, 2]
    assert rows["onset_s"].tolist() == pytest.approx([0.3, 1.0])
    assert rows["complete"].tolist() == [True, True]
    assert set(rows["log"]) == {"logs/cp"}
    assert rows["damping_nms_per_rad"].tolist() == [1.6, 1.6]
    hyper = log_trials(signals(n, force=f), meta())
    assert hyper["damping_nms_per_rad"].isna().all()


def test_peak_force_is_over_contact_only():
    n = 2000
    f = np.zeros(n)
    f[500:521] = np.concatenate([np.linspace(0, 12, 11), np.linspace(12, 0, 11)[1:]])  # triangle
    f[550:560] = 20.0  # after the 20 ms release but within 0.1 s: no onset, not in [t_on, t_off]
    (row,) = log_trials(signals(n, force=f), meta()).to_dict("records")
    assert row["peak_force_n"] == 12.0
    assert row["onset_s"] == pytest.approx(0.501)  # the first sample ≥ 1 N (1.2 N)


def test_displacement_velocity_power_of_a_linear_ramp():
    # θr = θa + b·(t − t_on) from the onset on, logged θ̇r = b: constant damping c.
    n, i_on, b, theta_a, c = 2000, 400, -0.8, 0.1, 1.6
    t = np.arange(n) / RATE_HZ
    theta = np.where(np.arange(n) >= i_on, theta_a + b * (t - t[i_on]), theta_a)
    omega = np.where(np.arange(n) >= i_on, b, 0.0)
    f = rect(n, i_on, i_on + 40)
    (row,) = log_trials(
        signals(n, force=f, theta=theta, omega=omega), meta("peak_constant", 1.0, c)
    ).to_dict("records")
    window = 500  # samples t_on … t_on + 0.499 s
    assert row["peak_displacement_rad"] == pytest.approx(abs(b) * (window - 1) / RATE_HZ)
    assert row["peak_velocity_rad_s"] == pytest.approx(abs(b))
    # P_k = τ_k·b with τ_k = (c + cir)·b + kr·(θa + b·k·dt) = A' + B'·k;  P_k = A + B·k
    dt = 1 / RATE_HZ
    A = ((c + CIR) * b + KR * theta_a) * b
    B = KR * b * dt * b
    N = window
    mean_sq = A * A + A * B * (N - 1) + B * B * (N - 1) * (2 * N - 1) / 6
    assert row["rms_power_w"] == pytest.approx(math.sqrt(mean_sq), rel=1e-9)
    assert row["damping_at_peak_nms_per_rad"] == c


def test_rms_power_constant_velocity_hyperbolic_latched_theta0():
    # θr held at θ1 ≠ 0 (θ0 latches θr(t_on) = θ1, so c = c0), θ̇r logged constant w.
    n, theta1, w = 1500, 0.3, 2.0
    f = rect(n, 200, 260)
    sig = signals(n, force=f, theta=np.full(n, theta1), omega=np.full(n, w))
    (row,) = log_trials(sig, meta("hyperbolic", 1.0)).to_dict("records")
    assert row["rms_power_w"] == pytest.approx(abs(((C0 + CIR) * w + KR * theta1) * w))
    assert row["peak_displacement_rad"] == 0.0
    assert row["damping_at_peak_nms_per_rad"] == pytest.approx(C0)


def test_damping_at_peak_hyperbolic():
    n, i_on, eta = 1500, 300, 1.5
    t = np.arange(n) / RATE_HZ
    theta = np.full(n, 0.25)  # left over from an earlier strike: θ0 = 0.25
    ramp = 0.25 - 0.6 * np.sin(np.pi * (t - t[i_on]) / 0.4)  # dips by 0.6 rad, back at +0.4 s
    theta[i_on : i_on + 400] = ramp[i_on : i_on + 400]
    (row,) = log_trials(
        signals(n, force=rect(n, i_on, i_on + 30), theta=theta), meta("hyperbolic", eta)
    ).to_dict("records")
    assert row["peak_displacement_rad"] == pytest.approx(0.6)
    assert row["damping_at_peak_nms_per_rad"] == pytest.approx(
        C0 + (CMAX - C0) * (1 - math.exp(-eta * 0.6))
    )


def test_nominal_parameters_come_from_meta():
    n, w = 1500, 1.0
    params = RigParams(kr_nm_per_rad=0.0, cir_nms_per_rad=0.5).as_flat_dict()
    sig = signals(n, force=rect(n, 200, 260), theta=np.full(n, 1.0), omega=np.full(n, w))
    (row,) = log_trials(sig, meta("medium_constant", 0.5, 0.6, params=params)).to_dict("records")
    assert row["rms_power_w"] == pytest.approx((0.6 + 0.5) * w * w)


def test_logged_velocity_is_used_and_nan_falls_back_to_derivative():
    n = 1500
    t = np.arange(n) / RATE_HZ
    theta = -0.5 * t  # true velocity −0.5
    sig = signals(n, force=rect(n, 200, 260), theta=theta, omega=np.full(n, 3.0))
    (row,) = log_trials(sig, meta()).to_dict("records")
    assert row["peak_velocity_rad_s"] == pytest.approx(3.0)
    sig = signals(n, force=rect(n, 200, 260), theta=theta, omega=np.full(n, math.nan))
    (row,) = log_trials(sig, meta()).to_dict("records")
    assert row["peak_velocity_rad_s"] == pytest.approx(0.5)


def test_log_thresholds_are_used():
    n = 1500
    sig = signals(n, force=rect(n, 200, 260, 1.5))
    assert len(log_trials(sig, meta())) == 1
    assert len(log_trials(sig, meta(thresholds={"onset_force_n": 2.0}))) == 0


def test_unknown_profile_names_the_log():
    n = 1500
    with pytest.raises(PipelineError, match=r"'logs/x'.*unknown profile"):
        log_trials(signals(n, force=rect(n, 200, 260)), meta("bogus", log="logs/x"))


def test_trials_from_dataset_records_equal_bare_signals(tmp_path):
    n = 2500
    f = rect(n, 300, 350) + rect(n, 1300, 1350) + rect(n, 2200, 2250)
    sig = signals(n, force=f, theta=np.linspace(0, -1, n), omega=np.full(n, -0.4))
    m = meta("peak_constant", 1.5, 2.18)
    write_log(tmp_path, m, table_from_signals(sig, m))
    from_file = trials_table(read_logs(tmp_path))
    bare = trials_table([(sig, m)])
    pd.testing.assert_frame_equal(from_file, bare)
    assert bare["complete"].tolist() == [True, True, False]
    assert trials_table([]).columns.tolist() == list(TRIAL_COLUMNS)


# ------------------------------------------------------------------ tables from constructed rows


def trial_rows(source, profile, eta, peak_forces, *, complete=None, damping=None, disp=None,
               vel=None, power=None, at_peak=None):
    k = len(peak_forces)
    return pd.DataFrame(
        {
            "source": source,
            "campaign": "c",
            "log": f"{profile}_{eta}",
            "collision": np.arange(1, k + 1),
            "profile": profile,
            "eta": float(eta),
            "damping_nms_per_rad": math.nan if damping is None else damping,
            "onset_s": np.arange(k, dtype=float),
            "complete": [True] * k if complete is None else complete,
            "peak_force_n": peak_forces,
            "peak_displacement_rad": disp if disp is not None else [1.0] * k,
            "peak_velocity_rad_s": vel if vel is not None else [2.0] * k,
            "rms_power_w": power if power is not None else [3.0] * k,
            "damping_at_peak_nms_per_rad": at_peak if at_peak is not None else [0.2] * k,
        },
        columns=list(TRIAL_COLUMNS),
    )


def test_summary_statistics_and_cvr():
    trials = trial_rows(
        "twin", "hyperbolic", 0.5, [1.0, 2.0, 3.0, 99.0],
        complete=[True, True, True, False],
        disp=[1.0, 1.0, 4.0, 99.0],   # mean 2, std √3
        vel=[2.0, 4.0, 6.0, 99.0],    # mean 4, std 2
    )
    s = summary_table(trials)
    assert list(s.columns) == list(SUMMARY_COLUMNS)
    (row,) = s.to_dict("records")
    assert row["n"] == 3
    assert row["peak_force_mean"] == pytest.approx(2.0)
    assert row["peak_force_std"] == pytest.approx(1.0)
    assert row["peak_force_cv"] == pytest.approx(0.5)
    assert row["peak_displacement_cv"] == pytest.approx(math.sqrt(3) / 2)
    assert row["peak_velocity_cv"] == pytest.approx(0.5)
    assert row["rms_power_std"] == 0.0
    assert row["cvr"] == pytest.approx(0.5 + 0.5 + math.sqrt(3) / 2)
    assert math.isnan(row["damping_nms_per_rad"])


def test_summary_groups_by_source_profile_eta():
    trials = pd.concat(
        [
            trial_rows("twin", "hyperbolic", 0.5, [1.0, 3.0]),
            trial_rows("twin", "peak_constant", 0.5, [4.0, 6.0], damping=1.0),
            trial_rows("hardware", "hyperbolic", 0.5, [2.0, 2.0]).assign(campaign="a"),
            trial_rows("hardware", "hyperbolic", 0.5, [5.0, 5.0]).assign(campaign="b"),
            trial_rows("twin", "hyperbolic", 1.0, [7.0], complete=[False]),
        ],
        ignore_index=True,
    )
    s = summary_table(trials).set_index(["source", "profile", "eta"])
    assert len(s) == 4
    assert s.loc[("hardware", "hyperbolic", 0.5), "n"] == 4
    assert s.loc[("hardware", "hyperbolic", 0.5), "campaign"] == "a;b"
    assert s.loc[("hardware", "hyperbolic", 0.5), "peak_force_mean"] == pytest.approx(3.5)
    assert s.loc[("twin", "peak_constant", 0.5), "damping_nms_per_rad"] == 1.0
    incomplete = s.loc[("twin", "hyperbolic", 1.0)]
    assert incomplete["n"] == 0
    assert math.isnan(incomplete["peak_force_mean"])


def test_comparison_alpha_beta():
    trials = pd.concat(
        [
            trial_rows("twin", "hyperbolic", 1.0, [6.0, 10.0]),       # mean 8, std 2√2
            trial_rows("twin", "medium_constant", 1.0, [9.0, 11.0], damping=0.9),  # 10, √2
            trial_rows("twin", "peak_constant", 1.0, [12.0, 20.0], damping=1.6),   # 16, 4√2
        ],
        ignore_index=True,
    )
    c = comparison_table(summary_table(trials))
    assert list(c.columns) == list(COMPARISON_COLUMNS)
    assert c["quantity"].tolist() == [
        "peak_force", "peak_force", "peak_displacement", "peak_displacement",
        "peak_velocity", "peak_velocity", "rms_power", "rms_power", "cvr",
    ]
    assert c["statistic"].tolist() == ["mean", "std"] * 4 + ["value"]
    rows = c.set_index(["quantity", "statistic"])
    mean = rows.loc[("peak_force", "mean")]
    assert (mean["hyperbolic"], mean["medium_constant"], mean["peak_constant"]) == (8, 10, 16)
    assert mean["alpha_pct"] == pytest.approx(-20.0)
    assert mean["beta_pct"] == pytest.approx(-50.0)
    std = rows.loc[("peak_force", "std")]
    assert std["alpha_pct"] == pytest.approx(100.0)
    assert std["beta_pct"] == pytest.approx(-50.0)
    cvr = rows.loc[("cvr", "value")]
    # cv: h = 2√2/8, cm = √2/10, cp = 4√2/16 (displacement and velocity are constant: cv 0)
    h, cm, cp = math.sqrt(2) / 4, math.sqrt(2) / 10, math.sqrt(2) / 4
    assert cvr["alpha_pct"] == pytest.approx(100 * (h - cm) / cm)
    assert cvr["beta_pct"] == pytest.approx(100 * (h - cp) / cp)
    # zero spread in the references (rms_power std 0): α, β undefined, not infinite
    assert math.isnan(rows.loc[("rms_power", "std"), "alpha_pct"])


def test_comparison_missing_constant_leaves_blank():
    trials = pd.concat(
        [
            trial_rows("twin", "hyperbolic", 0.5, [1.0, 2.0]),
            trial_rows("twin", "peak_constant", 0.5, [2.0, 4.0], damping=1.0),
            trial_rows("twin", "peak_constant", 1.5, [2.0, 4.0], damping=2.0),  # no hyperbolic
        ],
        ignore_index=True,
    )
    c = comparison_table(summary_table(trials))
    assert set(c["eta"]) == {0.5}
    assert c["alpha_pct"].isna().all()
    assert c.loc[0, "beta_pct"] == pytest.approx(-50.0)


def test_derive_constants_table_i():
    trials = pd.concat(
        [
            trial_rows("twin", "hyperbolic", 0.5, [1.0] * 3, at_peak=[0.9, 1.1, 7.0],
                       complete=[True, True, False]),
            trial_rows("twin", "hyperbolic", 1.5, [1.0] * 2, at_peak=[2.0, 2.4]),
            trial_rows("twin", "peak_constant", 0.5, [1.0] * 2, at_peak=[9.0, 9.0], damping=1.0),
        ],
        ignore_index=True,
    )
    k = derive_constants(trials, c0_nms_per_rad=0.2)
    assert list(k.columns) == list(CONSTANTS_COLUMNS)
    assert k["eta"].tolist() == [0.5, 1.5]
    assert k["n"].tolist() == [2, 2]
    assert k["cp_nms_per_rad"].tolist() == pytest.approx([1.0, 2.2])
    assert k["cm_nms_per_rad"].tolist() == pytest.approx([0.6, 1.2])
    assert k["paper_cp_nms_per_rad"].tolist() == [1.0, 2.18]
    assert k["paper_cm_nms_per_rad"].tolist() == [0.6, 1.19]
    with pytest.raises(PipelineError, match="eta = 1 "):
        derive_constants(trials, etas=[0.5, 1.0])
    with pytest.raises(PipelineError, match="no complete hyperbolic"):
        derive_constants(trials[trials["profile"] != "hyperbolic"], etas=[0.5])
