"""The replay video says what it shows and how fast it plays (one collision of a shipped log)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

import rigtwin
from rigtwin.pipeline import cli
from rigtwin.pipeline.fit.replay import VIDEO_FPS, VIDEO_FRAME_RATE_HZ, VIDEO_SIZE, playback_speed
from rigtwin.pipeline.fit.replay_cli import configure

CAMPAIGN = Path(__file__).resolve().parents[3] / "data" / "campaign" / "campaign.toml"


def test_collision_video_states_its_slow_motion(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    rigtwin.ingest(CAMPAIGN, tmp_path / "ds", logs=["logs/h_eta1.bag"])
    code = cli.main(["replay", str(tmp_path / "ds"), "--log", "logs/h_eta1.bag",
                     "--collision", "2", "--out", str(tmp_path / "r"), "--video"])
    assert code == 0
    factor = VIDEO_FRAME_RATE_HZ["collision"] / VIDEO_FPS
    assert factor > 1
    out = capsys.readouterr().out
    assert f"plays at {factor:g}× slow motion" in out
    doc = json.loads((tmp_path / "r" / "replay.json").read_text(encoding="utf-8"))
    assert doc["video_slow_motion"] == factor
    frames = iio.imread(tmp_path / "r" / doc["video"])
    assert frames.shape[1:3] == (VIDEO_SIZE[1], VIDEO_SIZE[0])  # the size --help states
    assert doc["video_size_px"] == list(VIDEO_SIZE)
    parser = argparse.ArgumentParser()
    configure(parser)
    assert f"{VIDEO_SIZE[0]}×{VIDEO_SIZE[1]} px" in " ".join(parser.format_help().split())
    # beside the render, the robot angle's traces: red (twin) pixels in the lower right panel
    lower_right = frames[0, -VIDEO_SIZE[1] // 2:, VIDEO_SIZE[0] // 2:].astype(int)
    red = (lower_right[..., 0] > 180) & (lower_right[..., 1] < 90) & (lower_right[..., 2] < 90)
    assert red.sum() > 20
    band = frames[0, :30]
    assert (band < 128).any()  # the band holds text
    assert np.mean(band) > 200  # on white


def test_a_whole_log_plays_in_real_time() -> None:
    assert VIDEO_FRAME_RATE_HZ["log"] == VIDEO_FPS
    assert playback_speed(VIDEO_FRAME_RATE_HZ["log"] / VIDEO_FPS) == "real time"
    assert playback_speed(10.0) == "10× slow motion"
