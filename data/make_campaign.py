"""Make the emulated campaign in data/campaign/: manifest, logs in all four forms, TRUTH.toml.

    python data/make_campaign.py [--out data/campaign] [--collisions 11] [--seed 2026]
                                 [--etas 0,0.5,1,1.5] [--plant KEY=VALUE ...]
                                 [--variation stiffness=S,drag=D,offset=E]

The paper's protocol (η ∈ {0, 0.5, 1, 1.5} × hyperbolic, peak constant, medium constant), one
log per condition, the forms mixed across conditions, each log made from Model 2 with plant
parameters that differ from the manifest's nominal ones and actuator terms the manifest does not
know (gearhead friction, the EPOS loop; see pipeline/emulation/campaign.py).
The constant dampings come from the emulated hyperbolic runs by the Table I procedure.
``--etas`` picks fewer conditions (a small campaign); ``--plant KEY=VALUE`` makes another plant:
a key of ``PLANT_FACTORS`` sets its factor against the nominal value, a key of
``PLANT_ACTUATOR`` its actuator term, ``none`` turning it off (a continuous controller without
``controller_period_s``, no torque limit); ``--variation`` sets the strike-to-strike variation
(``rigtwin sweep``'s grammar); the defaults make the shipped campaign. TRUTH.toml
records the true plant and each log's hidden dressing (clock offsets, counter start, seeds) for
the tests of identification and ingest; campaign.toml holds only what an operator would know.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rigtwin.pipeline.emulation.campaign import (
    PLANT_ACTUATOR,
    PLANT_FACTORS,
    Dress,
    emulate_signals,
    peak_constant,
    plant_params,
    to_recording,
)
from rigtwin.pipeline.emulation.logwriters import (
    write_csv_trio,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.sweep.grid import parse_variation
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.params import MotorParams, RigParams
from rigtwin.twin.variation import StrikeVariation

ETAS = (0.0, 0.5, 1.0, 1.5)
FORMS = ("csv", "rosbag2-sqlite3", "ros1", "rosbag2-mcap", "mcap")
SHORT = {"hyperbolic": "h", "peak_constant": "cp", "medium_constant": "cm"}
NOMINAL = RigParams(environment_motor=MotorParams(gear_ratio=1.0, torque_constant_nm_per_a=0.0525,
                                                  environment_contact_qc=1200))


def _write(form: str, base: Path, name: str, signals: Any, plant: RigParams, i: int,
           seed: int) -> tuple[str, dict[str, Any]]:
    rng = np.random.default_rng(seed)
    truth: dict[str, Any] = {"form": form, "seed": seed}
    if form == "csv":
        pc_start = float(np.round(rng.uniform(2000, 90000), 3))
        delay = float(np.round(rng.uniform(0.0, 0.3), 4))
        daq_start = float(np.round(rng.uniform(0.0, 5.0), 4))
        dress = Dress(seed=seed, clock_start_s=pc_start, stamp_jitter_s=150e-6,
                      load_cell_start_delay_s=delay, quantise_encoders=False)
        rec = to_recording(signals, plant, dress)
        # the DAQ clock reads daq_start at its first sample: t_pc = t_daq + offset
        offset = pc_start + delay - daq_start
        qc0 = 2**31 - 4000 if i % 2 == 0 else int(rng.integers(-50000, 50000))
        write_csv_trio(base / name, rec, NOMINAL, robot_qc0=qc0, daq_offset_s=offset,
                       comment=f"rigtwin emulated log (EMULATED DATA), seed {seed}")
        truth.update(daq_clock_offset_s=offset, robot_qc0=qc0, pc_clock_start_s=pc_start)
        return name, truth
    lc_rate = 2000.0 if form == "ros1" else 1000.0
    dress = Dress(seed=seed, load_cell_rate_hz=lc_rate)
    rec = to_recording(signals, plant, dress)
    truth.update(load_cell_rate_hz=lc_rate, stamp_jitter_s=dress.stamp_jitter_s)
    if form == "rosbag2-sqlite3":
        write_rosbag2(base / name, rec, compress=True)
    elif form == "rosbag2-mcap":
        write_rosbag2(base / name, rec, storage="mcap", compress=True)
    elif form == "mcap":
        name += ".mcap"
        write_mcap(base / name, rec, compress=True)
    else:
        name += ".bag"
        write_ros1(base / name, rec, compress=True)
    return name, truth


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "campaign")
    parser.add_argument("--collisions", type=int, default=11)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--etas", default=",".join(f"{e:g}" for e in ETAS))
    parser.add_argument("--plant", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--variation", default="", metavar="SPEC",
                        help="stiffness=S,drag=D,offset=E (default: StrikeVariation's)")
    args = parser.parse_args(argv)
    etas = tuple(float(e) for e in args.etas.split(","))
    factors: dict[str, float] = dict(PLANT_FACTORS)
    actuator: dict[str, float | int | None] = dict(PLANT_ACTUATOR)
    for item in args.plant:
        key, _, value = item.partition("=")
        if key in factors:
            factors[key] = float(value)
        elif key in PLANT_ACTUATOR:
            actuator[key] = None if value == "none" else (
                int(value) if isinstance(PLANT_ACTUATOR[key], int) else float(value))
        else:
            parser.error(f"--plant {item}: the key must be one of "
                         f"{', '.join([*PLANT_FACTORS, *PLANT_ACTUATOR])}")
    out: Path = args.out
    if (out / "logs").exists():  # regenerate the logs; README.md and the rest stay
        shutil.rmtree(out / "logs")
    (out / "logs").mkdir(parents=True)
    plant = plant_params(NOMINAL, factors=factors,
                         actuator={k: v for k, v in actuator.items() if v is not None})
    variation = replace(parse_variation(args.variation), seed=args.seed)
    entries: list[dict[str, Any]] = []
    truth_logs: list[dict[str, Any]] = []
    cp: dict[float, float] = {}
    i = 0
    for kind in ("hyperbolic", "peak_constant", "medium_constant"):
        for eta in etas:
            seed = args.seed + 17 * i
            var = StrikeVariation(contact_stiffness_rel_std=variation.contact_stiffness_rel_std,
                                  friction_rel_std=variation.friction_rel_std,
                                  contact_offset_std_rad=variation.contact_offset_std_rad,
                                  seed=seed)
            damping: float | None = None
            if kind == "hyperbolic":
                profile: Hyperbolic | Constant = Hyperbolic(
                    c0_nms_per_rad=NOMINAL.c0_nms_per_rad,
                    cmax_nms_per_rad=NOMINAL.cmax_nms_per_rad, eta=eta)
            else:
                damping = cp[eta] if kind == "peak_constant" else round(
                    (cp[eta] + NOMINAL.c0_nms_per_rad) / 2, 2)
                profile = Constant(c_nms_per_rad=damping)
            signals = emulate_signals(plant, profile, n_collisions=args.collisions,
                                      variation=var)
            peak = float(signals.force_n.max())
            if not peak < 0.9 * NOMINAL.load_cell_range_n:
                raise SystemExit(f"peak force {peak:.1f} N leaves the load cell's range")
            if kind == "hyperbolic":
                assert isinstance(profile, Hyperbolic)
                cp[eta] = round(float(np.mean(peak_constant(signals, profile))), 2)
            form = FORMS[i % len(FORMS)]
            name, truth = _write(form, out / "logs", f"{SHORT[kind]}_eta{eta:g}", signals,
                                 plant, i, seed)
            entry: dict[str, Any] = {"path": f"logs/{name}", "profile": kind, "eta": eta}
            if damping is not None:
                entry["damping_nms_per_rad"] = damping
            entries.append(entry)
            truth_logs.append({"path": f"logs/{name}", **truth,
                               "variation_seed": seed, "peak_force_n": round(peak, 3)})
            print(f"{entry['path']:28s} {form:16s} peak {peak:5.1f} N"
                  + (f" damping {damping}" if damping is not None else ""), flush=True)
            i += 1

    rig = {k: float(f"{v:.10g}") for k, v in NOMINAL.to_manifest().items()
           if k not in ("trajectory", "robot_motor", "environment_motor")}
    manifest = {
        "campaign": {"name": "emulated-damping",
                     "description": "EMULATED rig logs made by data/make_campaign.py from "
                                    "Model 2 (not hardware); see TRUTH.toml"},
        "rig": {**rig,
                "trajectory": vars(NOMINAL.trajectory),
                "robot_motor": {k: v for k, v in vars(NOMINAL.robot_motor).items()
                                if k != "environment_contact_qc"},
                "environment_motor": vars(NOMINAL.environment_motor)},
        "log": entries,
    }
    header = ("# EMULATED campaign: made by `python data/make_campaign.py` from Model 2 "
              "(twin/physical.py).\n# Nominal parameters below; the plant that made the logs "
              "differs (TRUTH.toml).\n")
    (out / "campaign.toml").write_text(header + tomli_w.dumps(manifest))
    truth = {
        "about": "TRUE plant parameters of the EMULATED campaign (not known to the pipeline; "
                 "for identification and ingest tests only)",
        "plant": {k: float(f"{getattr(plant, k):.10g}") for k in PLANT_FACTORS}
        | {"cie_feedforward_nms_per_rad": plant.cie_ff_nms_per_rad}
        | {k: getattr(plant, k) for k in PLANT_ACTUATOR if getattr(plant, k) is not None},
        "factors_vs_nominal": factors,
        "variation": {"contact_stiffness_rel_std": variation.contact_stiffness_rel_std,
                      "friction_rel_std": variation.friction_rel_std,
                      "contact_offset_std_rad": variation.contact_offset_std_rad},
        "constants": {"peak_constant": {f"{k:g}": v for k, v in cp.items()},
                      "medium_constant": {f"{k:g}": round((v + NOMINAL.c0_nms_per_rad) / 2, 2)
                                          for k, v in cp.items()}},
        "log": truth_logs,
    }
    (out / "TRUTH.toml").write_text("# TRUTH of the EMULATED campaign: what the pipeline must "
                                    "find, never an input to it.\n" + tomli_w.dumps(truth))
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"{out}: {len(entries)} logs, {size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
