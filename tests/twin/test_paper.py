"""Model 1 (twin/paper.py): Table II signs, Fig. 4 shapes, batch vs solve_ivp, options, energy."""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.paper import (
    PAPER_PROTOCOL,
    PaperModel,
    PaperOptions,
    _deriv,
    _rk4,
    simulate_paper,
    simulate_paper_batch,
)
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation

PARAMS = RigParams()
CP = {0.5: 1.0, 1.0: 1.6, 1.5: 2.18}  # Table I
CM = {0.5: 0.6, 1.0: 0.9, 1.5: 1.19}
ETAS = (0.5, 1.0, 1.5)
N_COLLISIONS = 2


def collision_metrics(
    s: Signals, *, f_on: float = 1.0, f_off: float = 0.5, travel: bool = False
) -> np.ndarray:
    """Per collision (docs/metrics.md): rows of (peak force, RMS power) from the 1 kHz signals,
    with ``travel`` also the window's peak displacement and peak velocity."""
    force, n_win = s.force_n, round(0.5 * 1000.0)
    rows, quiet_since, i = [], 0, 0
    while i < len(force):
        if force[i] >= f_on and i - quiet_since >= 100:
            end = i
            while end < len(force) and force[end] >= f_off:
                end += 1
            window = slice(i, i + n_win)
            if i + n_win <= len(force):
                power = s.tau_r_nm[window] * s.omega_r_rad_s[window]
                row = [force[i : end + 1].max(), np.sqrt(np.mean(power**2))]
                if travel:
                    row += [np.abs(s.theta_r_rad[window] - s.theta_r_rad[i]).max(),
                            np.abs(s.omega_r_rad_s[window]).max()]
                rows.append(row)
            i, quiet_since = end, end
            continue
        if force[i] >= f_off:
            quiet_since = i + 1
        i += 1
    return np.array(rows)


@cache
def condition_means(profile_kind: str, eta: float) -> np.ndarray:
    """Mean (peak force, RMS power) of the paper model's collisions in one condition."""
    if profile_kind == "h":
        profile: Hyperbolic | Constant = Hyperbolic(eta=eta)
    else:
        profile = Constant(c_nms_per_rad=(CP if profile_kind == "cp" else CM)[eta])
    duration = PARAMS.trajectory.duration_for(N_COLLISIONS)
    rows = collision_metrics(simulate_paper(PARAMS, profile, duration_s=duration))
    assert len(rows) == N_COLLISIONS
    return rows.mean(axis=0)


@pytest.mark.parametrize("eta", ETAS)
def test_table_ii_signs_peak_force_and_rms_power(eta: float) -> None:
    h, cm, cp = (condition_means(kind, eta) for kind in ("h", "cm", "cp"))
    alpha = 100.0 * (h - cm) / cm
    beta = 100.0 * (h - cp) / cp
    assert np.all(alpha < 0), f"alpha (peak force, rms power) = {alpha}"
    assert np.all(beta < 0), f"beta (peak force, rms power) = {beta}"


def test_fig4a_hyperbolic_peak_flat_while_peak_constant_rises() -> None:
    hyper = np.array([condition_means("h", eta)[0] for eta in ETAS])
    peak_const = np.array([condition_means("cp", eta)[0] for eta in ETAS])
    assert np.ptp(hyper) / hyper.mean() < 0.02, hyper
    assert np.all(np.diff(peak_const) > 0), peak_const
    assert peak_const[-1] / peak_const[0] > 1.3, peak_const


def _exact_strike_peaks(s: Signals, n: int) -> np.ndarray:
    peaks = np.full(n, -np.inf)
    for t0, _t1, peak in s.info["contacts"]:
        strike = PARAMS.trajectory.cycle(t0) - 1
        if 0 <= strike < n:
            peaks[strike] = max(peaks[strike], peak)
    return peaks


def test_every_default_is_the_papers_protocol() -> None:
    """``--model paper`` is one Model 1 whichever command runs it: the options' defaults, the
    reference integrator's, the batched one's and the simulator's are all the protocol."""
    assert PaperOptions() == PAPER_PROTOCOL
    assert PaperModel().options == PAPER_PROTOCOL
    s = simulate_paper(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=1.0)
    assert (s.info["impact"], s.info["separation"]) == ("none", "position")
    batch = simulate_paper_batch(PARAMS, [Constant(c_nms_per_rad=1.0)], n_strikes=1)
    assert batch.options == PAPER_PROTOCOL


@pytest.mark.parametrize(
    "options",
    [PAPER_PROTOCOL, PaperOptions(separation="force"),
     PaperOptions(impact="plastic", separation="force")],
    ids=["protocol", "force", "plastic-force"],
)
def test_batch_matches_solve_ivp(options: PaperOptions) -> None:
    """Per strike, the batched RK4 gives the reference's exact peak force and, over the window,
    its RMS power, peak displacement and peak velocity (the ones the separation rule moves)."""
    profiles = [Hyperbolic(eta=1.0), Constant(c_nms_per_rad=1.6),
                Hyperbolic(eta=0.5, cmax_nms_per_rad=4.0)]
    rigs = [PARAMS, PARAMS, RigParams(kr_nm_per_rad=0.8 * PARAMS.kr_nm_per_rad)]
    variation = StrikeVariation(seed=3)
    batch = simulate_paper_batch(
        rigs, profiles, n_strikes=N_COLLISIONS, variations=variation, options=options
    )
    assert batch.complete.all()
    assert batch.options == options
    for i, profile in enumerate(profiles):
        s = simulate_paper(
            rigs[i],
            profile,
            duration_s=rigs[i].trajectory.duration_for(N_COLLISIONS),
            variation=variation,
            options=options,
        )
        assert s.info["separation"] == options.separation
        ref = _exact_strike_peaks(s, N_COLLISIONS)
        np.testing.assert_allclose(batch.peak_force_n[i], ref, rtol=5e-3)
        rows = collision_metrics(s, travel=True)
        assert len(rows) == N_COLLISIONS
        np.testing.assert_allclose(batch.rms_power_w[i], rows[:, 1], rtol=2e-2)
        np.testing.assert_allclose(batch.peak_displacement_rad[i], rows[:, 2], rtol=2e-2)
        np.testing.assert_allclose(batch.peak_velocity_rad_s[i], rows[:, 3], rtol=2e-2)


def test_batch_separation_rules_differ_as_the_references_do() -> None:
    """Contact until the surfaces are level carries the robot about twice as far as contact until
    the force falls to 0, in the batched integrator as in the reference."""
    profile = Constant(c_nms_per_rad=1.6)
    travel = {}
    for rule in ("position", "force"):
        options = PaperOptions(separation=rule)  # type: ignore[arg-type]
        batch = simulate_paper_batch(PARAMS, [profile], n_strikes=1, options=options)
        s = simulate_paper(PARAMS, profile, duration_s=PARAMS.trajectory.duration_for(1),
                           options=options)
        reference = collision_metrics(s, travel=True)[0, 2]
        assert batch.peak_displacement_rad[0, 0] == pytest.approx(reference, rel=2e-2)
        travel[rule] = reference
    assert travel["position"] > 1.5 * travel["force"]


@pytest.mark.parametrize(
    ("impact", "separation"), list(itertools.product(("none", "plastic"), ("force", "position")))
)
def test_every_option_combination_runs(impact: str, separation: str) -> None:
    options = PaperOptions(impact=impact, separation=separation)  # type: ignore[arg-type]
    s = PaperModel(options=options)(PARAMS, Hyperbolic(eta=1.0), duration_s=1.3)
    assert s.info["impact"] == impact
    assert np.all(np.isfinite(s.force_n))
    assert s.force_n.max() > 1.0
    batch = simulate_paper_batch(
        PARAMS, [Hyperbolic(eta=1.0)], n_strikes=1, options=options, dt_s=1e-3
    )
    assert np.isfinite(batch.peak_force_n).all()


def test_simulator_protocol_and_signals() -> None:
    model = PaperModel()
    assert model.name == "paper_model"
    s = model(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=1.0, sample_rate_hz=500.0)
    assert len(s) == 501
    np.testing.assert_allclose(s.t_s[1], 0.002)
    assert model.options == PAPER_PROTOCOL
    assert s.force_n.min() < -1.0  # position separation: the coupling pulls before it ends
    free = s.force_n == 0
    # eq. 5 in tau_r_nm
    expect = (s.damping_nms_per_rad + PARAMS.cir_nms_per_rad) * s.omega_r_rad_s
    expect += PARAMS.kr_nm_per_rad * s.theta_r_rad
    np.testing.assert_allclose(s.tau_r_nm, expect)
    assert free[:300].all()  # robot untouched before the first strike (≈ 0.7 s)
    assert np.all(s.theta_r_rad[:300] == 0.0)


def test_force_separation_never_pulls_and_ends_the_contact_first() -> None:
    profile = Constant(c_nms_per_rad=1.0)
    by_force = PaperModel(options=PaperOptions(separation="force"))(PARAMS, profile,
                                                                    duration_s=1.0)
    by_position = PaperModel()(PARAMS, profile, duration_s=1.0)
    assert by_force.force_n.min() >= -1e-9
    [(start_f, end_f, peak_f)] = by_force.info["contacts"]
    [(start_p, end_p, peak_p)] = by_position.info["contacts"]
    assert start_f == pytest.approx(start_p, abs=1e-9)
    assert peak_f == pytest.approx(peak_p, rel=1e-9)
    assert end_f < end_p


def test_variation_offset_changes_strike_and_kc_does_not() -> None:
    duration = PARAMS.trajectory.duration_for(1)
    base = simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=duration)
    kc_only = StrikeVariation(contact_stiffness_rel_std=0.3, friction_rel_std=0.0,
                              contact_offset_std_rad=0.0, seed=1)  # fmt: skip
    same = simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=duration, variation=kc_only)
    np.testing.assert_array_equal(base.force_n, same.force_n)
    offset = StrikeVariation(contact_stiffness_rel_std=0.0, friction_rel_std=0.0,
                             contact_offset_std_rad=0.05, seed=1)  # fmt: skip
    moved = simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=duration, variation=offset)
    assert moved.info["contacts"][0][0] != pytest.approx(base.info["contacts"][0][0], abs=1e-4)


def test_prescribed_plate_motion_replays() -> None:
    s = simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=1.3)
    motion = PrescribedMotion(t_s=s.t_s, theta_e_rad=s.theta_e_rad, omega_e_rad_s=s.omega_e_rad_s)
    replay = simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=1.3, prescribed=motion)
    np.testing.assert_allclose(replay.theta_e_rad, s.theta_e_rad)
    assert replay.force_n.max() > 1.0


def test_bad_input_raises() -> None:
    with pytest.raises(ParameterError, match="impact"):
        PaperOptions(impact="elastic")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="separation"):
        PaperOptions(separation="time")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="duration_s"):
        simulate_paper(PARAMS, Hyperbolic(eta=1.0), duration_s=0.0)
    with pytest.raises(ParameterError, match="no trials"):
        simulate_paper_batch(PARAMS, [], n_strikes=1)
    with pytest.raises(ParameterError, match="params has 1 entries, need 2"):
        simulate_paper_batch([PARAMS], [Hyperbolic(), Hyperbolic()], n_strikes=1)


@settings(max_examples=25, deadline=None)
@given(
    eta=st.floats(0.0, 3.0),
    constant=st.one_of(st.none(), st.floats(0.0, 5.0)),
    theta=st.floats(-1.0, 1.0),
    omega=st.floats(-20.0, 20.0),
    theta0=st.floats(-0.5, 0.5),
)
def test_undriven_free_robot_never_gains_energy(
    eta: float, constant: float | None, theta: float, omega: float, theta0: float
) -> None:
    """Eq. 6 (robot rows) with no drive and no contact: E = ½Jr·θ̇r² + ½kr·θr² never rises."""
    profile = Hyperbolic(eta=eta) if constant is None else Constant(c_nms_per_rad=constant)
    hyper = isinstance(profile, Hyperbolic)
    k = {
        "cbase": np.array([profile.c0_nms_per_rad if hyper else profile.c_nms_per_rad]),
        "span": np.array([profile.cmax_nms_per_rad - profile.c0_nms_per_rad if hyper else 0.0]),
        "eta": np.array([eta if hyper else 0.0]),
        "th0": np.array([theta0]),
        "cir": np.array([PARAMS.cir_nms_per_rad]),
        "kr": np.array([PARAMS.kr_nm_per_rad]),
        "ke": np.array([0.0]),
        "cee": np.array([0.0]),
        "eps": np.array([-1e3]),  # plate far away: no contact
        "inv_Jr": np.array([1.0 / PARAMS.Jr_kgm2]),
        "inv_Je": np.array([1.0 / PARAMS.Je_kgm2]),
    }
    zero = np.zeros(1)
    y = np.array([[theta], [omega], [0.0], [0.0]])
    no_contact = np.zeros(1, dtype=bool)

    def energy(state: np.ndarray) -> float:
        th, om = state[0, 0], state[1, 0]
        return 0.5 * PARAMS.Jr_kgm2 * om**2 + 0.5 * PARAMS.kr_nm_per_rad * th**2

    # the power the robot rows exchange is −(c + cir)·θ̇r² ≤ 0 at every state
    d = _deriv(y, no_contact, zero, k, hyper)
    power = PARAMS.Jr_kgm2 * y[1, 0] * d[1, 0] + PARAMS.kr_nm_per_rad * y[0, 0] * d[0, 0]
    assert power <= 1e-12
    energies = [energy(y)]
    for _ in range(400):
        y = _rk4(y, 2.5e-4, no_contact, (zero, zero, zero), k, hyper)
        energies.append(energy(y))
    assert np.all(np.diff(energies) <= 1e-12 * (1.0 + energies[0]))


@pytest.mark.parametrize("rate_hz", [1000.0, 250.0])
def test_sampled_force_preserves_every_contacts_exact_peak(rate_hz: float) -> None:
    """The inception jump falls between samples; the sampled force still carries each contact's
    exact peak (in the sample whose bin holds it), so metrics on it are not read low."""
    variation = StrikeVariation(seed=4)
    duration = PARAMS.trajectory.duration_for(3)
    s = simulate_paper(PARAMS, Constant(c_nms_per_rad=2.18), duration_s=duration,
                       variation=variation, sample_rate_hz=rate_hz)
    contacts = s.info["contacts"]
    assert len(contacts) >= 3
    for t0, t1, peak in contacts:
        inside = (s.t_s >= t0 - 0.5 / rate_hz) & (s.t_s <= t1 + 0.5 / rate_hz)
        assert s.force_n[inside].max() == pytest.approx(peak, rel=1e-12)
