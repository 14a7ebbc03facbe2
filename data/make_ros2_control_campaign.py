"""Make data/ros2_control_campaign/: a small EMULATED campaign recorded the way a lab's drivers
record it (docs/logs.md Form 4, docs/channels.md), for the README's "Your rig's logs" and tests.

    python data/make_ros2_control_campaign.py [--out data/ros2_control_campaign] [--seed 7]

- ``logs/h_eta1``: a rosbag2 (sqlite3) as ``ros2_control`` records it: one ``/joint_states`` with
  the robot, the plate and two extra joints in an order that changes, NaN efforts where a joint
  has no effort interface, and ``force_torque_sensor_broadcaster``'s wrench with the cell on z,
  reading tension positive, with a 1.3 N tare offset and NaN on the other axes;
- ``logs/h_eta0.5``: the same kind of recording split over two MCAP storage files;
- ``logs/cp_eta1``: a DAQ folder: each EPOS's own CSV export (``;``, ms, quadrature counts,
  rpm, mA) and an NI TDMS file of the load cell in volts without a start time (own clock).

The manifest maps the bags with the campaign's ``[channels]`` and the DAQ folder with its own
``[log.channels.*]`` tables. Model 2 runs with the plant of data/make_campaign.py.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rigtwin.pipeline.emulation.campaign import Dress, emulate_signals, plant_params, to_recording
from rigtwin.pipeline.emulation.logwriters import (
    driver_typestore,
    ros2_control_topics,
    write_bag,
    write_epos_csv,
    write_tdms_force,
)
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.params import MotorParams, RigParams
from rigtwin.twin.variation import StrikeVariation

NOMINAL = RigParams(environment_motor=MotorParams(gear_ratio=1.0, torque_constant_nm_per_a=0.0525,
                                                  environment_contact_qc=1200))
VOLTS_PER_N = 0.1
TARE_N = 1.3
CP_DAMPING = 0.5

MANIFEST = f"""\
# EMULATED campaign made by `python data/make_ros2_control_campaign.py` (Model 2, not hardware):
# the rig's logs as ros2_control, an EPOS logger and an NI DAQ record them (docs/channels.md).
[campaign]
name = "emulated-ros2-control"
description = "EMULATED: ros2_control bags (one split), an EPOS CSV + NI TDMS folder"

[rig.environment_motor]
counts_per_turn = 500
gear_ratio = 1
torque_constant_nm_per_a = 0.0525
environment_contact_qc = 1200

[channels.robot]
topic = "/joint_states"
joint = "robot_pinion_joint"

[channels.environment]
topic = "/joint_states"
joint = "plate_pinion_joint"

[channels.load_cell]
topic = "/force_torque_sensor_broadcaster/wrench"
field = "wrench.force.z"
scale = -1.0
tare = "auto"

[[log]]
path = "logs/h_eta1"
profile = "hyperbolic"
eta = 1.0

[[log]]
path = "logs/h_eta0.5"
profile = "hyperbolic"
eta = 0.5

[[log]]
path = "logs/cp_eta1"
profile = "peak_constant"
eta = 1.0
damping_nms_per_rad = {CP_DAMPING}

[log.channels.robot]
file = "epos_robot.csv"
delimiter = ";"
time_column = "Time [ms]"
time_unit = "ms"
position_column = "Position [qc]"
velocity_column = "Velocity [rpm]"
effort_column = "Current [mA]"
position_unit = "qc"
velocity_unit = "rpm"
effort_unit = "mA"

[log.channels.environment]
file = "epos_plate.csv"
delimiter = ";"
time_column = "Time [ms]"
time_unit = "ms"
position_column = "Position [qc]"
velocity_column = "Velocity [rpm]"
position_unit = "qc"
velocity_unit = "rpm"

[log.channels.load_cell]
file = "daq.tdms"
group = "Load cell"
channel = "Force"
unit = "V"
scale = {1 / VOLTS_PER_N}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).parent / "ros2_control_campaign")
    parser.add_argument("--collisions", type=int, default=4)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    out: Path = args.out
    if (out / "logs").exists():
        shutil.rmtree(out / "logs")
    (out / "logs").mkdir(parents=True)
    plant = plant_params(NOMINAL)
    ts = driver_typestore(False)
    runs = (("h_eta1", Hyperbolic(eta=1.0)), ("h_eta0.5", Hyperbolic(eta=0.5)),
            ("cp_eta1", Constant(c_nms_per_rad=CP_DAMPING)))
    for k, (name, profile) in enumerate(runs):
        seed = args.seed + 11 * k
        signals = emulate_signals(plant, profile, n_collisions=args.collisions,
                                  variation=StrikeVariation(seed=seed))
        rec = to_recording(signals, plant, Dress(seed=seed, clock_start_s=1.78e9))
        if name == "cp_eta1":
            folder = out / "logs" / name
            folder.mkdir()
            assert rec.robot is not None
            assert rec.environment is not None
            assert rec.load_cell is not None
            qc0 = 2**31 - 2500  # the robot's counter wraps during the recording
            write_epos_csv(folder / "epos_robot.csv", rec.robot, NOMINAL.robot_motor, qc0=qc0)
            write_epos_csv(folder / "epos_plate.csv", rec.environment, NOMINAL.environment_motor,
                           qc0=NOMINAL.environment_motor.environment_contact_qc)
            write_tdms_force(folder / "daq.tdms", rec.load_cell, volts_per_n=VOLTS_PER_N)
        else:
            topics = ros2_control_topics(ts, rec, order_seed=seed, tare_n=TARE_N)
            write_bag(out / "logs" / name, topics, ts=ts,
                      form="rosbag2-sqlite3" if name == "h_eta1" else "rosbag2-mcap",
                      parts=1 if name == "h_eta1" else 2)
        print(f"logs/{name}: peak {float(np.max(signals.force_n)):.1f} N", flush=True)
    (out / "campaign.toml").write_text(MANIFEST)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"{out}: {len(runs)} logs, {size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
