"""``rigtwin simulate`` and simulated runs → dataset entries (pipeline/simulation/runs.py)."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from rigtwin.pipeline.analysis.metrics import PAPER_TABLE_I, summary_table, trials_table
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.simulation.runs import (
    Condition,
    condition_seed,
    run_conditions,
    run_protocol,
    run_spec,
)
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals


def simulate_cli(argv):
    """``rigtwin simulate …`` through the real dispatcher (rigtwin.pipeline.cli.main)."""
    return main(["simulate", *argv])


class FakeSimulator:
    """A stand-in with the Simulator protocol: one rectangular strike per cycle, force ∝ damping."""

    name = "fake"

    def __init__(self):
        self.calls = 0

    def __call__(self, params, profile, *, duration_s, variation=None, sample_rate_hz=1000.0,
                 prescribed=None):
        self.calls += 1
        t = np.arange(round(duration_s * sample_rate_hz)) / sample_rate_hz
        phase = (t * params.trajectory.frequency_hz) % 1.0
        contact = (phase >= 0.75) & (phase < 0.8)
        theta = np.where(contact, -0.1, 0.0)
        force = np.where(contact, 10.0 + profile.damping(-0.1, 0.0), 0.0)
        zeros = np.zeros_like(t)
        return Signals(t_s=t, theta_r_rad=theta, omega_r_rad_s=zeros, theta_e_rad=zeros,
                       omega_e_rad_s=zeros, force_n=force, tau_r_nm=zeros,
                       damping_nms_per_rad=zeros, info={"model": "fake", "arr": np.ones(2)})


def test_run_spec_names_seeds_and_keys():
    params = RigParams()
    spec = run_spec(("hyperbolic", 0.5, None), params, model="physical", seed=3)
    assert spec.log == "physical/hyperbolic_eta0.5"
    assert spec.source == "physical"
    assert spec.duration_s == pytest.approx(params.trajectory.duration_for(10))
    const = run_spec(("peak_constant", 0.5, 1.0132), params, model="physical", seed=3)
    assert const.log == "physical/peak_constant_eta0.5_c1.0132"
    # a different, reproducible sub-seed per condition
    assert spec.seed == condition_seed(3, Condition(profile="hyperbolic", eta=0.5))
    assert spec.variation.seed == spec.seed
    assert len({spec.seed, const.seed, run_spec(("hyperbolic", 1.0, None), params,
                                                model="physical", seed=3).seed}) == 3
    # the derived damping does not change the draws; common strikes share them across profiles
    assert const.seed == run_spec(("peak_constant", 0.5, 1.02), params, model="physical",
                                  seed=3).seed
    paired = [run_spec((p, eta, d), params, model="physical", seed=3,
                       common_strikes=True)
              for p, eta, d in [("hyperbolic", 0.5, None), ("peak_constant", 0.5, 1.0),
                                ("medium_constant", 0.5, 0.6), ("hyperbolic", 1.0, None)]]
    assert len({s.seed for s in paired[:3]}) == 1
    assert paired[3].seed != paired[0].seed
    assert paired[0].key != spec.key
    assert paired[0].meta({}).run["paired"] is True
    assert spec.key == run_spec(("hyperbolic", 0.5, None), params, model="physical", seed=3).key
    assert spec.key != run_spec(("hyperbolic", 0.5, None), params, model="physical", seed=4).key
    assert spec.key != run_spec(("hyperbolic", 0.5, None), params.with_overrides(kr_nm_per_rad=7.0),
                                model="physical", seed=3).key
    meta = spec.meta({"dt_s": 1e-4})
    assert meta.params == params.as_flat_dict()
    assert meta.run["model"] == "physical"
    assert meta.run["seed"] == spec.seed
    assert meta.run["info"] == {"dt_s": 1e-4}
    assert meta.thresholds == SegmentThresholds().as_dict()
    with pytest.raises(PipelineError, match="n_collisions"):
        run_spec(("hyperbolic", 0.5, None), params, model="physical", n_collisions=0)
    with pytest.raises(PipelineError, match="unknown simulator 'bogus'"):
        run_spec(("hyperbolic", 0.5, None), params, model="bogus")


def test_run_conditions_writes_once(tmp_path):
    sim = FakeSimulator()
    conditions = [("hyperbolic", 1.0, None), ("peak_constant", 1.0, 2.0)]
    first = run_conditions(conditions, RigParams(), simulator=sim, n_collisions=3,
                           dataset=tmp_path, campaign="c1")
    assert [r.written for r in first] == [True, True]
    assert sim.calls == 2
    again = run_conditions(conditions, RigParams(), simulator=sim, n_collisions=3,
                           dataset=tmp_path, campaign="c1")
    assert [r.written for r in again] == [False, False]
    assert sim.calls == 2  # read back, not simulated again
    records = read_logs(tmp_path)
    assert sorted(r.meta.log for r in records) == [
        "fake/hyperbolic_eta1", "fake/peak_constant_eta1_c2"
    ]
    assert all(r.meta.source == "fake" and r.meta.campaign == "c1" for r in records)
    assert records[0].meta.run["info"]["arr"] == [1.0, 1.0]
    trials = trials_table(records)
    assert len(trials) == 6
    assert trials["complete"].all()


def test_protocol_derives_constants_from_hyperbolic_runs():
    sim = FakeSimulator()
    result = run_protocol(simulator=sim, n_collisions=2)
    assert [r.meta.profile for r in result.runs[:4]] == ["hyperbolic"] * 4
    assert [r.meta.eta for r in result.runs[:4]] == [0.0, 0.5, 1.0, 1.5]
    k = result.constants.set_index("eta")
    # the fake robot sits at θ = −0.1 rad at the peak while θ0 = 0: ch = c0 + 4.8·(1 − e^(−0.1η))
    for eta in (0.0, 0.5, 1.0, 1.5):
        cp = 0.2 + 4.8 * (1 - np.exp(-0.1 * eta))
        assert k.loc[eta, "cp_nms_per_rad"] == pytest.approx(cp)
        assert k.loc[eta, "cm_nms_per_rad"] == pytest.approx((cp + 0.2) / 2)
        assert k.loc[eta, "paper_cp_nms_per_rad"] == PAPER_TABLE_I[eta][0]
    constants = {(r.meta.profile, r.meta.eta): r.meta.damping_nms_per_rad for r in result.runs[4:]}
    assert constants[("peak_constant", 1.5)] == round(k.loc[1.5, "cp_nms_per_rad"], 4)
    assert constants[("medium_constant", 1.5)] == round(k.loc[1.5, "cm_nms_per_rad"], 4)
    assert len(result.runs) == 12
    assert len(result.trials()) == 24


def test_cli_physical_protocol_writes_twelve_logs_once(tmp_path, capsys):
    dataset = tmp_path / "A"
    assert simulate_cli(["--model", "physical", "--collisions", "3",
                         "--dataset", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "Table I" in out
    assert "12 written" in out
    records = read_logs(dataset)
    assert len(records) == 12
    assert {r.meta.source for r in records} == {"physical"}
    assert {(r.meta.profile, r.meta.eta) for r in records} == {
        (p, e) for p in ("hyperbolic", "medium_constant", "peak_constant")
        for e in (0.0, 0.5, 1.0, 1.5)
    }
    trials = trials_table(records)
    assert trials.groupby("log").size().eq(3).all()
    assert trials["complete"].all()
    assert simulate_cli(["--model", "physical", "--collisions", "3",
                         "--dataset", str(dataset)]) == 0
    assert "0 written" in capsys.readouterr().out
    assert len(read_logs(dataset)) == 12


def test_cli_twin_protocol(tmp_path, capsys):
    dataset = tmp_path / "B"
    assert simulate_cli(["--collisions", "3", "--workers", "2", "--dataset", str(dataset)]) == 0
    records = read_logs(dataset)
    assert len(records) == 12
    assert {r.meta.source for r in records} == {"twin"}
    summary = summary_table(trials_table(records))
    assert summary["n"].eq(3).all()
    capsys.readouterr()
    # serially: same keys
    assert simulate_cli(["--collisions", "3", "--dataset", str(dataset)]) == 0
    assert "0 written" in capsys.readouterr().out


def test_cli_paper_model_source(tmp_path):
    dataset = tmp_path / "P"
    assert simulate_cli(["--model", "paper", "--collisions", "2", "--dataset", str(dataset)]) == 0
    assert {r.meta.source for r in read_logs(dataset)} == {"paper_model"}


def test_cli_campaign(tmp_path, capsys):
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(textwrap.dedent("""
        [campaign]
        name = "mini"

        [rig]
        kr_nm_per_rad = 7.0

        [rig.trajectory]
        frequency_hz = 1.0

        [segmentation]
        window_s = 0.4

        [[log]]
        path = "logs/h1"
        profile = "hyperbolic"
        eta = 1.0

        [[log]]
        path = "logs/h1b"
        profile = "hyperbolic"
        eta = 1.0

        [[log]]
        path = "logs/cp1"
        profile = "peak_constant"
        eta = 1.0
        damping_nms_per_rad = 1.6
    """))
    for name in ("h1", "h1b", "cp1"):  # the manifest checks that its logs exist
        (tmp_path / "logs" / name).mkdir(parents=True)
    dataset = tmp_path / "C"
    argv = ["--model", "twin", "--campaign", str(manifest), "--collisions", "2",
            "--dataset", str(dataset)]
    assert simulate_cli(argv) == 0
    records = read_logs(dataset)
    assert sorted(r.meta.log for r in records) == ["twin/hyperbolic_eta1",
                                                   "twin/peak_constant_eta1_c1.6"]
    assert {r.meta.campaign for r in records} == {"mini"}
    assert all(r.meta.params["kr_nm_per_rad"] == 7.0 for r in records)
    assert all(r.meta.thresholds["window_s"] == 0.4 for r in records)
    assert "campaign 'mini'" in capsys.readouterr().out


def test_cli_bad_input(tmp_path, capsys):
    assert simulate_cli(["--campaign", str(tmp_path / "missing.toml"), "--dataset",
                         str(tmp_path / "D")]) == 2
    assert "rigtwin: error:" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        simulate_cli(["--collisions", "0", "--dataset", str(tmp_path / "D")])
    with pytest.raises(SystemExit):
        simulate_cli(["--model", "bogus", "--dataset", str(tmp_path / "D")])


@pytest.mark.slow
def test_one_strike_summary_says_so_and_pybullet_is_silent(tmp_path):
    """``--collisions 1`` prints its force without a spread (never ``nan``), and PyBullet's
    banner, which its C code prints on stderr when it loads, reaches neither stream."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "rigtwin.pipeline.cli", "simulate", "--collisions", "1",
         "--workers", "2", "--quiet", "--dataset", str(tmp_path / "ds")],
        capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [line for line in done.stdout.splitlines() if "hyperbolic" in line]
    assert len(rows) == 4, done.stdout
    assert all("one strike: no spread" in line for line in rows), done.stdout
    assert "nan" not in done.stdout.lower()
    assert "pybullet build time" not in done.stdout + done.stderr
