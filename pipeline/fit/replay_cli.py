"""``rigtwin replay``'s command line; the replay itself is
:func:`rigtwin.pipeline.fit.replay.replay`, imported when the command runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from rigtwin.pipeline.errors import ReplayError
from rigtwin.pipeline.fit.replay_settings import VIDEO_FPS, VIDEO_FRAME_RATE_HZ, VIDEO_SIZE
from rigtwin.pipeline.flags import count
from rigtwin.twin import REPLAYING

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET",
                        help="Parquet dataset holding the hardware log")
    parser.add_argument("--log", required=True, metavar="PATH",
                        help="the hardware log: its manifest path (as ingested) or content key")
    parser.add_argument("--collision", type=count(1, 1_000_000), default=None, metavar="K",
                        help="replay only collision K (1-based); default: the whole log")
    parser.add_argument("--params", type=Path, default=None, metavar="TOML",
                        help="identified.toml from rigtwin identify (default: the log's nominal "
                             "parameters)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder (replay.json, the figures, the video)")
    parser.add_argument("--video", action="store_true",
                        help="also render the twin beside the traces of the force and the "
                             f"robot's angle, {VIDEO_SIZE[0]}×{VIDEO_SIZE[1]} px (MP4 with "
                             "imageio-ffmpeg, else GIF); a whole log plays in real time, one "
                             f"collision in {VIDEO_FRAME_RATE_HZ['collision'] / VIDEO_FPS:g}× "
                             "slow motion")
    parser.add_argument("--model", default="twin", choices=list(REPLAYING),
                        help="the model replayed (default: the PyBullet twin)")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.fit.replay import replay

    if args.video and args.model != "twin":
        raise ReplayError("--video renders the PyBullet twin: use it with --model twin")
    result = replay(args.dataset, args.log, args.out, collision=args.collision,
                    params_file=args.params, video=args.video, model=args.model)
    s = result.summary
    pk = s["peak_force_error_pct"]
    print(f"replay: {s['log']} ({len(result.windows)} collision(s)), NRMSE θr "
          f"{s['nrmse']['theta_r']:.4f}, θ̇r {s['nrmse']['omega_r']:.4f}, F "
          f"{s['nrmse']['force']:.4f}; peak force error mean {pk['mean']:+.2f} %, max |·| "
          f"{pk['max_abs']:.2f} %")
    for name, path in sorted(result.paths.items()):
        speed = f", plays at {s['video_speed']}" if name == "video" else ""
        print(f"replay: wrote {path} ({name}{speed})")
    return 0
