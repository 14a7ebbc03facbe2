"""Evaluating a chunk of candidates: N perturbed strikes per profile, then docs/metrics.md
statistics.

For every candidate (``rigtwin.pipeline.sweep.grid.Candidate``):

1. the hyperbolic profile ``ch`` (paper eq. 1, the candidate's ``η``, ``c0``, ``cmax``) is run
   for ``strikes`` strikes with the candidate's :class:`~rigtwin.twin.variation.StrikeVariation`
   (seeded by :func:`~rigtwin.pipeline.sweep.grid.candidate_seed`);
2. its derived constants follow the Table I procedure
(``rigtwin.pipeline.analysis.metrics.derive_constants``):
   ``cp`` = mean damping at the peak displacement over its complete hyperbolic strikes,
   ``cm = (cp + c0)/2``; both are run over the *same* strikes (same seed, common random numbers,
   so the comparison is not blurred by different draws);
3. per profile: mean and std (ddof = 1) of peak force, displacement, velocity and RMS power,
   ``cv``, and ``Cvr`` (paper eqs. 7–8) — ``rigtwin.pipeline.analysis.metrics.summary_table`` on the
   candidate's trials, the definitions used for hardware logs;
4. per profile, what the analysis (``rigtwin.pipeline.sweep.analysis``) needs beyond those
   statistics: ``peak_force_max``, the largest peak force of any strike (complete or not: the
   load cell sees them all), for the force constraint; and the per-strike values behind the
   statistics (``strike_<trial column>`` lists, strike ``k`` at index ``k − 1``, NaN where the
   strike is incomplete or did not collide), for the bootstrap intervals.

Models: ``"paper"`` runs Model 1 through the batched, vectorised integrator
(``rigtwin.twin.paper.simulate_paper_batch``: one call for the chunk's hyperbolic runs, one for its
constants), whose per-strike metrics follow docs/metrics.md on its own grid, with the paper's
protocol (``rigtwin.twin.paper.PAPER_PROTOCOL``, recorded as the fingerprint's ``paper_options``),
the Model 1 ``rigtwin simulate --model paper`` runs. ``"physical"`` and
``"twin"`` run ``twin.get_simulator(name)`` once per candidate and profile for the whole strike
series, and segment and measure it with ``rigtwin.pipeline.analysis.metrics.log_trials``
(docs/metrics.md exactly).

Everything here is deterministic given the configuration and the chunk (no clock, no global
random state), so a chunk gives bit-identical rows in any process, on any worker.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from rigtwin.pipeline.analysis.metrics import (
    METRIC_COLUMNS,
    QUANTITIES,
    SUMMARY_COLUMNS,
    TRIAL_COLUMNS,
    derive_constants,
    log_trials,
    summary_table,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import SweepError
from rigtwin.pipeline.storage.schema import LogMeta
from rigtwin.pipeline.sweep.grid import PARAM_COLUMNS, Candidate, candidate_seed
from rigtwin.twin import SIMULATORS, Model, get_simulator
from rigtwin.twin.damping import PROFILE_KINDS, Constant, DampingProfile, Hyperbolic
from rigtwin.twin.paper import PAPER_PROTOCOL, simulate_paper_batch
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "RESULT_SCHEMA",
    "STAT_COLUMNS",
    "STRIKE_COLUMNS",
    "SweepConfig",
    "evaluate_chunk",
]

STAT_COLUMNS: tuple[str, ...] = SUMMARY_COLUMNS[SUMMARY_COLUMNS.index("n") + 1:]
"""The statistics of one (candidate, profile) row: those of
``rigtwin.pipeline.analysis.metrics.summary_table`` (``<q>_mean``, ``<q>_std``, ``<q>_cv`` per
quantity, then ``cvr``)."""

STRIKE_COLUMNS: dict[str, str] = {q: f"strike_{column}" for q, column in QUANTITIES.items()}
"""Summary quantity → the list column holding its per-strike values (``strike_peak_force_n``, …):
one float per strike, strike ``k`` at index ``k − 1``, NaN where the strike is incomplete (so the
complete values reproduce the row's statistics)."""

SWEEP_FORMAT = 2
"""Bumped whenever a change to this module changes results, so old chunks are not reused."""

_UNITS = {"peak_force": "N", "peak_displacement": "rad", "peak_velocity": "rad/s",
          "rms_power": "W"}


def _unit(column: str) -> str:
    quantity, _, statistic = column.rpartition("_")
    return "1" if column == "cvr" or statistic == "cv" else _UNITS[quantity]


RESULT_SCHEMA = pa.schema(
    [
        pa.field("candidate", pa.int64(), nullable=False,
                 metadata={b"doc": b"index of the design in the grid"}),
        pa.field("candidate_key", pa.string(), nullable=False),
        *(pa.field(c, pa.float64(), nullable=False) for c in PARAM_COLUMNS),
        pa.field("seed", pa.int64(), nullable=False,
                 metadata={b"doc": b"StrikeVariation seed of the candidate"}),
        pa.field("source", pa.string(), nullable=False),
        pa.field("profile", pa.string(), nullable=False),
        pa.field("damping_nms_per_rad", pa.float64(),
                 metadata={b"unit": b"N*m*s/rad", b"doc": b"constant damping; NaN: hyperbolic"}),
        pa.field("strikes", pa.int64(), nullable=False),
        pa.field("n", pa.int64(), nullable=False, metadata={b"doc": b"complete strikes used"}),
        *(
            pa.field(c, pa.float64(), metadata={b"unit": _unit(c).encode()})
            for c in STAT_COLUMNS
        ),
        pa.field("peak_force_max", pa.float64(),
                 metadata={b"unit": b"N", b"doc": b"largest peak force of any strike, complete "
                                                  b"or not; NaN: no collision"}),
        *(
            pa.field(c, pa.list_(pa.float64()), nullable=False,
                     metadata={b"unit": _UNITS[q].encode(),
                               b"doc": b"per strike, strike k at index k-1; NaN: incomplete"})
            for q, c in STRIKE_COLUMNS.items()
        ),
    ],
    metadata={b"rigtwin.schema": b"sweep/2"},
)
"""One row per (candidate, profile); explicit, checked when a chunk is written and read."""


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """Everything besides the candidates that a chunk's results depend on.

    ``rig`` is the campaign's (or docs/rig.md's) parameters, on top of which each candidate sets
    ``c0``, ``cmax`` and the trajectory; ``variation``'s standard deviations apply to every
    candidate (its seed is replaced per candidate). ``paper_dt_s`` is the batched integrator's
    fixed step (Model 1 only); ``sample_rate_hz`` the sampling of the physical and twin runs.
    """

    model: str
    strikes: int
    seed: int = 0
    rig: RigParams = field(default_factory=RigParams)
    variation: StrikeVariation = field(default_factory=StrikeVariation)
    thresholds: SegmentThresholds = field(default_factory=SegmentThresholds)
    campaign: str = "sweep"
    paper_dt_s: float = 1e-3
    sample_rate_hz: float = 1000.0
    common_strikes: bool = False
    """Every candidate sees the same strike draws
    (:func:`~rigtwin.pipeline.sweep.grid.candidate_seed`)."""

    def __post_init__(self) -> None:
        if self.model not in SIMULATORS:
            raise SweepError(
                f"--model {self.model!r} is unknown; choose one of {', '.join(sorted(SIMULATORS))}"
            )
        if isinstance(self.strikes, bool) or not isinstance(self.strikes, int) or self.strikes < 2:
            raise SweepError(
                f"--collisions/--strikes {self.strikes!r}: need a whole number >= 2 (a standard "
                "deviation needs two strikes)"
            )
        if not (self.paper_dt_s > 0 and math.isfinite(self.paper_dt_s)):
            raise SweepError(f"--paper-dt {self.paper_dt_s!r}: the step must be > 0")
        if not (self.sample_rate_hz > 0 and math.isfinite(self.sample_rate_hz)):
            raise SweepError(f"sample_rate_hz {self.sample_rate_hz!r} must be > 0")

    @property
    def source(self) -> str:
        """The ``source`` the rows carry: the model's simulator's ``name``."""
        return SIMULATORS[Model(self.model)].source

    def fingerprint(self) -> dict[str, Any]:
        """What the results depend on, JSON-ready (the content key of each chunk uses it)."""
        variation = asdict(self.variation)
        variation.pop("seed")
        return {
            "format": SWEEP_FORMAT,
            "model": self.model,
            "strikes": self.strikes,
            "seed": self.seed,
            "common_strikes": self.common_strikes,
            "rig": self.rig.as_flat_dict(),
            "variation": variation,
            "thresholds": self.thresholds.as_dict(),
            "paper_dt_s": self.paper_dt_s if self.model == "paper" else None,
            "paper_options": (
                {"impact": PAPER_PROTOCOL.impact, "separation": PAPER_PROTOCOL.separation}
                if self.model == "paper" else None
            ),
            "sample_rate_hz": self.sample_rate_hz if self.model != "paper" else None,
            "code": code_hash(self.model),
        }


_CODE: dict[str, tuple[str, ...]] = {
    "paper": ("rigtwin.twin.paper",),
    "physical": ("rigtwin.twin.physical", "rigtwin.twin.model2"),
    "twin": ("rigtwin.twin.pybullet_twin", "rigtwin.twin.model2", "rigtwin.twin.urdf"),
}
_SHARED_CODE = (
    "rigtwin.twin.damping", "rigtwin.twin.params", "rigtwin.twin.variation",
    "rigtwin.pipeline.analysis.metrics", "rigtwin.pipeline.analysis.segment",
    "rigtwin.pipeline.sweep.evaluate", "rigtwin.pipeline.sweep.grid",
)


@functools.cache
def code_hash(model: str) -> str:
    """SHA-256 (16 hex digits) of the source files a model's results come from.

    Part of every chunk's key, so a chunk computed by an older simulator or metric is not
    reused after the code changed: a resumed sweep never mixes rows of two versions.
    """
    digest = hashlib.sha256()
    for name in (*_CODE.get(model, ()), *_SHARED_CODE):
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        digest.update(name.encode())
        if origin and os.path.isfile(origin):
            with open(origin, "rb") as handle:
                digest.update(handle.read())
    return digest.hexdigest()[:16]


def _variation(config: SweepConfig, candidate: Candidate) -> StrikeVariation:
    return replace(config.variation, seed=_seed(config, candidate))


def _seed(config: SweepConfig, candidate: Candidate) -> int:
    return candidate_seed(config.seed, candidate, common_strikes=config.common_strikes)


def _hyperbolic(candidate: Candidate) -> Hyperbolic:
    return Hyperbolic(c0_nms_per_rad=candidate.c0_nms_per_rad,
                      cmax_nms_per_rad=candidate.cmax_nms_per_rad, eta=candidate.eta)


def _trials_frame(
    config: SweepConfig,
    candidate: Candidate,
    profile: str,
    damping: float,
    metrics: dict[str, np.ndarray],
    onset: np.ndarray,
    complete: np.ndarray,
) -> pd.DataFrame:
    n = len(onset)
    frame = pd.DataFrame({
        "source": config.source,
        "campaign": config.campaign,
        "log": candidate.key,
        "collision": np.arange(1, n + 1, dtype=np.int64),
        "profile": profile,
        "eta": float(candidate.eta),
        "damping_nms_per_rad": float(damping),
        "onset_s": onset.astype(float),
        "complete": complete.astype(bool),
        **{c: metrics[c].astype(float) for c in METRIC_COLUMNS},
    })
    return frame[list(TRIAL_COLUMNS)]


# ---------------------------------------------------------------- Model 1, batched


def _paper_trials(
    config: SweepConfig,
    rigs: Sequence[RigParams],
    profiles: Sequence[Hyperbolic | Constant],
    variations: Sequence[StrikeVariation],
) -> list[tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]]:
    if not profiles:
        return []
    result = simulate_paper_batch(
        list(rigs), list(profiles), n_strikes=config.strikes, variations=list(variations),
        dt_s=config.paper_dt_s, options=PAPER_PROTOCOL, f_on_n=config.thresholds.onset_force_n,
        window_s=config.thresholds.window_s,
    )
    out = []
    for i in range(len(profiles)):
        metrics = {c: np.asarray(getattr(result, c)[i], dtype=float) for c in METRIC_COLUMNS}
        out.append((metrics, np.asarray(result.onset_s[i]), np.asarray(result.complete[i])))
    return out


def _evaluate_paper(config: SweepConfig, candidates: Sequence[Candidate]) -> list[pd.DataFrame]:
    rigs = [c.rig(config.rig) for c in candidates]
    variations = [_variation(config, c) for c in candidates]
    hyper = _paper_trials(config, rigs, [_hyperbolic(c) for c in candidates], variations)
    trials = [
        _trials_frame(config, c, "hyperbolic", math.nan, *h)
        for c, h in zip(candidates, hyper, strict=True)
    ]
    jobs: list[tuple[int, str, float]] = []
    for i, c in enumerate(candidates):
        constants = _constants(trials[i], c)
        if constants is not None:
            jobs += [(i, "medium_constant", constants[1]), (i, "peak_constant", constants[0])]
    runs = _paper_trials(
        config,
        [rigs[i] for i, _, _ in jobs],
        [Constant(c_nms_per_rad=value) for _, _, value in jobs],
        [variations[i] for i, _, _ in jobs],
    )
    for (i, kind, value), run in zip(jobs, runs, strict=True):
        trials[i] = pd.concat([trials[i], _trials_frame(config, candidates[i], kind, value, *run)],
                              ignore_index=True)
    return trials


def _constants(trials: pd.DataFrame, candidate: Candidate) -> tuple[float, float] | None:
    """``(cp, cm)`` of the candidate (Table I procedure), or ``None`` without a complete strike."""
    hyper = trials[(trials["profile"] == "hyperbolic") & trials["complete"]]
    if hyper.empty or hyper["damping_at_peak_nms_per_rad"].isna().all():
        return None
    table = derive_constants(trials, c0_nms_per_rad=candidate.c0_nms_per_rad,
                             etas=[candidate.eta])
    return float(table["cp_nms_per_rad"].iloc[0]), float(table["cm_nms_per_rad"].iloc[0])


# ---------------------------------------------------------------- Model 2: ODE or PyBullet


def _run_series(
    config: SweepConfig,
    sim: Any,
    candidate: Candidate,
    rig: RigParams,
    variation: StrikeVariation,
    profile_kind: str,
    profile: DampingProfile,
) -> pd.DataFrame:
    duration = rig.trajectory.duration_for(config.strikes, window_s=config.thresholds.window_s)
    signals = sim(rig, profile, duration_s=duration, variation=variation,
                  sample_rate_hz=config.sample_rate_hz)
    damping = profile.c_nms_per_rad if isinstance(profile, Constant) else None
    meta = LogMeta(
        source=config.source, campaign=config.campaign, log=candidate.key,
        profile=profile_kind, eta=candidate.eta, damping_nms_per_rad=damping,
        params=rig.as_flat_dict(), key=candidate.key, thresholds=config.thresholds.as_dict(),
    )
    trials = log_trials(signals, meta, thresholds=config.thresholds)
    return trials[trials["collision"] <= config.strikes].reset_index(drop=True)


def _evaluate_series(config: SweepConfig, candidates: Sequence[Candidate]) -> list[pd.DataFrame]:
    sim = get_simulator(config.model)
    out = []
    for c in candidates:
        rig, variation = c.rig(config.rig), _variation(config, c)
        trials = _run_series(config, sim, c, rig, variation, "hyperbolic", _hyperbolic(c))
        constants = _constants(trials, c)
        if constants is not None:
            cp, cm = constants
            frames = [trials]
            for kind, value in (("medium_constant", cm), ("peak_constant", cp)):
                frames.append(_run_series(config, sim, c, rig, variation, kind,
                                          Constant(c_nms_per_rad=value)))
            trials = pd.concat(frames, ignore_index=True)
        out.append(trials)
    return out


# ---------------------------------------------------------------- rows


def _per_strike(config: SweepConfig, trials: pd.DataFrame) -> dict[str, Any]:
    """``peak_force_max`` and the :data:`STRIKE_COLUMNS` lists of one profile's trials."""
    forces = trials["peak_force_n"].to_numpy(dtype=float)
    finite = forces[np.isfinite(forces)]
    out: dict[str, Any] = {"peak_force_max": float(finite.max()) if finite.size else math.nan}
    done = trials[trials["complete"].astype(bool)]
    position = done["collision"].to_numpy(dtype=np.int64) - 1
    for q, column in STRIKE_COLUMNS.items():
        values = np.full(config.strikes, math.nan)
        values[position] = done[QUANTITIES[q]].to_numpy(dtype=float)
        out[column] = values.tolist()
    return out


def _rows(config: SweepConfig, candidate: Candidate, trials: pd.DataFrame) -> list[dict[str, Any]]:
    summary = summary_table(trials) if len(trials) else pd.DataFrame()
    by_profile = {row["profile"]: row for row in summary.to_dict("records")}
    rows = []
    for profile in PROFILE_KINDS:
        found = by_profile.get(profile)
        mine = trials[trials["profile"] == profile] if len(trials) else trials
        row: dict[str, Any] = {
            "candidate": candidate.index,
            "candidate_key": candidate.key,
            **candidate.params(),
            "seed": _seed(config, candidate),
            "source": config.source,
            "profile": profile.value,
            "damping_nms_per_rad": math.nan if found is None else found["damping_nms_per_rad"],
            "strikes": config.strikes,
            "n": 0 if found is None else int(found["n"]),
        }
        for column in STAT_COLUMNS:
            row[column] = math.nan if found is None else float(found[column])
        row.update(_per_strike(config, mine))
        rows.append(row)
    return rows


def evaluate_chunk(config: SweepConfig, candidates: Sequence[Candidate]) -> pa.Table:
    """The result rows (:data:`RESULT_SCHEMA`) of ``candidates``: three per candidate.

    A candidate whose hyperbolic strikes never collide completely (e.g. a trajectory that does
    not reach the robot) keeps its rows, with ``n = 0`` and NaN statistics, and its constants
    are not run.
    """
    if config.model == "paper":
        trials = _evaluate_paper(config, candidates)
    else:
        trials = _evaluate_series(config, candidates)
    rows = [r for c, t in zip(candidates, trials, strict=True) for r in _rows(config, c, t)]
    columns = {name: [row[name] for row in rows] for name in RESULT_SCHEMA.names}
    table = pa.Table.from_pydict(columns, schema=RESULT_SCHEMA)
    meta = dict(RESULT_SCHEMA.metadata or {})
    meta[b"rigtwin.sweep"] = json.dumps(config.fingerprint(), sort_keys=True).encode()
    return table.replace_schema_metadata(meta)
