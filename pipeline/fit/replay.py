"""``rigtwin replay``: drive the twin's plate with a recorded plate motion and compare.

The log is aligned first (``rigtwin.pipeline.analysis.align``): the load cell's delay behind the
encoders and its offset are estimated, and each strike's unseen contact offset ε is measured at its
impact. The twin run is :func:`rigtwin.pipeline.fit.driver.replay_run` (the evaluation
``rigtwin identify`` uses too): the plate follows the log's θe − ε, the twin predicts θr, θ̇r and
``F``. The twin's force is compared through the same sensor model the identification uses,
``F_log(t) = gain·F(t − delay) + offset``.

Outputs in ``--out``: ``replay.json`` (NRMSE of θr, θ̇r and F, peak errors per collision, the
alignment applied, the parameters used), ``replay_overlay.png`` (the span),
``replay_collision_K.png`` (one collision, from its onset), ``index.html`` (the replay in one
sentence, its collisions, figures and video), and with ``--video`` an animation of the twin
(PyBullet's TinyRenderer, headless) beside the traces of the force and the robot's angle
(:data:`VIDEO_SIZE`): MP4 when ``imageio-ffmpeg``
is installed, otherwise GIF (needs no ffmpeg), labelled with what it shows and its speed (a whole
log plays in real time, one collision in slow motion: :data:`VIDEO_FRAME_RATE_HZ`).
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rigtwin.pipeline.analysis.align import (
    CollisionWindow,
    collision_windows,
    force_offset,
    load_cell_delay,
    nrmse,
    params_from_meta,
    profile_from_meta,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import ReplayError
from rigtwin.pipeline.fit.driver import replay_run
from rigtwin.pipeline.fit.outputs import load_identified
from rigtwin.pipeline.fit.replay_settings import (
    VIDEO_FPS,
    VIDEO_FRAME_RATE_HZ,
    VIDEO_RENDER_SIZE,
    VIDEO_SIZE,
    VIDEO_STRIP_PX,
)
from rigtwin.pipeline.report.figures import figure_text
from rigtwin.pipeline.storage.atomic import atomic_output, write_json
from rigtwin.pipeline.storage.dataset import LogRecord, read_logs
from rigtwin.pipeline.storage.outputs import check_output, owned_output
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

__all__ = ["VIDEO_FPS", "VIDEO_FRAME_RATE_HZ", "VIDEO_SIZE", "ReplayResult", "playback_speed",
           "replay", "verdict", "write_replay_page"]

FloatArray = npt.NDArray[np.float64]



@dataclass(frozen=True, kw_only=True, eq=False)
class ReplayResult:
    """What ``rigtwin replay`` computed and wrote."""

    record: LogRecord
    params: RigParams
    run: Signals
    start: int
    stop: int
    windows: tuple[CollisionWindow, ...]
    offsets: tuple[float, ...]
    force_pred_n: FloatArray
    summary: dict[str, Any]
    paths: dict[str, Path]


def _find_log(records: Sequence[LogRecord], log: str, dataset: Path) -> LogRecord:
    hardware = [r for r in records if r.meta.source == "hardware"]
    for r in hardware:
        if log in (r.meta.log, r.meta.key):
            return r
    matches = [r for r in hardware if r.meta.log.rstrip("/").endswith(log.rstrip("/"))]
    if len(matches) == 1:
        return matches[0]
    known = ", ".join(sorted(r.meta.log for r in hardware)) or "none"
    raise ReplayError(f"{dataset}: no hardware log {log!r} (--log); hardware logs: {known}")


def _params(record: LogRecord, params_file: Path | None) -> tuple[RigParams, dict[str, float],
                                                                   str]:
    nominal = params_from_meta(record.meta.params, where=str(record.path))
    if params_file is None:
        return nominal, {}, "the log's nominal parameters (meta.params)"
    rig, sensor = load_identified(params_file)
    try:
        params = RigParams.from_manifest(rig, base=nominal, where=f"{params_file}: [rig]")
    except ParameterError as err:
        raise ReplayError(f"{err}; pass the identified.toml rigtwin identify wrote") from err
    return params, sensor, str(params_file)


def _pct(pred: float, meas: float) -> float:
    return 100.0 * (pred - meas) / meas if meas else math.nan


def replay(
    dataset: Path,
    log: str,
    out: Path,
    *,
    collision: int | None = None,
    params_file: Path | None = None,
    video: bool = False,
    model: str = "twin",
) -> ReplayResult:
    """Replay one hardware log of ``dataset`` (or one collision of it) and write the outputs."""
    dataset = Path(dataset)
    out = Path(out)
    inputs = [dataset] + ([Path(params_file)] if params_file is not None else [])
    check_output(out, "replay", inputs=inputs)  # a folder not ours is refused before the run
    record = _find_log(read_logs(dataset), log, dataset)
    params, sensor, source = _params(record, params_file)
    profile = profile_from_meta(record.meta, params)
    sig = record.signals()
    th = SegmentThresholds.from_mapping(record.meta.thresholds)
    windows = collision_windows(record.meta.log, sig, th)
    if not windows:
        raise ReplayError(f"{record.path}: log {record.meta.log!r} holds no complete collision "
                          "to replay")
    t = sig.t_s
    fs = 1.0 / float(np.median(np.diff(t)))
    estimated_delay = load_cell_delay(windows, params, profile)
    delay = sensor.get("load_cell_delay_s", estimated_delay)
    offset = sensor.get("force_offset_n", force_offset(sig, th))
    gain = sensor.get("force_gain", 1.0)
    if collision is None:
        start, stop = 0, windows[-1].index + len(windows[-1].t_s)
        chosen = list(windows)
    else:
        numbers = [w.collision for w in windows]
        if collision not in numbers:
            raise ReplayError(f"{record.meta.log}: no complete collision {collision} "
                              f"(--collision); complete collisions: {numbers}")
        w = windows[numbers.index(collision)]
        start, stop = w.index, w.index + len(w.t_s)
        chosen = [w]
    frames: list[tuple[float, npt.NDArray[np.uint8]]] = []
    extra: dict[str, Any] = {}
    frame_rate_hz = VIDEO_FRAME_RATE_HZ["collision" if collision is not None else "log"]
    if video:
        extra = {"on_frame": lambda tt, rgb: frames.append((tt, rgb)),
                 "frame_rate_hz": frame_rate_hz, "frame_size": VIDEO_RENDER_SIZE}
    run, offsets = replay_run(sig, windows, params, profile, delay_s=delay, offset_n=offset,
                              start=start, stop=stop, model=model, sample_rate_hz=fs, **extra)
    if collision is not None:
        offsets = [offsets[[w.collision for w in windows].index(collision)]]
    n = stop - start
    t_rel = t[start:stop] - t[start]
    f_true = run.force_n[:n]
    f_pred = gain * np.interp(t_rel - delay, t_rel, f_true) + offset
    summary = _summary(record, sig, run, chosen, start, stop, f_pred, params, source,
                       {"load_cell_delay_s": delay, "load_cell_delay_estimated_s": estimated_delay,
                        "force_offset_n": offset, "force_gain": gain,
                        "contact_offset_rad": dict(zip([str(w.collision) for w in chosen],
                                                       offsets, strict=True))}, model)
    # written into a new folder that replaces ``out`` whole (rigtwin.pipeline.storage.outputs)
    with owned_output(out, "replay", inputs=inputs) as stage:
        paths = _write(stage, record, sig, run, chosen, start, stop, f_pred, summary)
        if video:
            slow_motion = frame_rate_hz / VIDEO_FPS
            paths["video"] = _video(stage, frames, t[start:stop] - t[start],
                                    sig.force_n[start:stop], f_pred, sig.theta_r_rad[start:stop],
                                    run.theta_r_rad[:n], slow_motion=slow_motion,
                                    what=f"{record.meta.log} ({record.meta.profile}, η = "
                                         f"{record.meta.eta:g})")
            summary["video"] = paths["video"].name
            summary["video_slow_motion"] = slow_motion
            summary["video_speed"] = playback_speed(slow_motion)
            summary["video_size_px"] = list(VIDEO_SIZE)
            write_json(stage / "replay.json", summary)
        paths["page"] = write_replay_page(stage, summary, paths)
    paths = {name: out / path.relative_to(stage) for name, path in paths.items()}
    return ReplayResult(record=record, params=params, run=run, start=start, stop=stop,
                        windows=tuple(chosen), offsets=tuple(offsets), force_pred_n=f_pred,
                        summary=summary, paths=paths)


def _summary(record: LogRecord, sig: Signals, run: Signals, chosen: Sequence[CollisionWindow],
             start: int, stop: int, f_pred: FloatArray, params: RigParams, source: str,
             alignment: dict[str, Any], model: str) -> dict[str, Any]:
    n = stop - start
    sl = slice(start, stop)
    rows = []
    for w in chosen:
        a, b = w.index - start, w.index - start + len(w.t_s)
        on = int(np.searchsorted(w.t_s, w.onset_s - 1e-9))
        th_log = sig.theta_r_rad[w.index:w.index + len(w.t_s)]
        th_twin = run.theta_r_rad[a:b]
        disp_log = float(np.nanmax(np.abs(th_log[on:] - th_log[on])))
        disp_twin = float(np.nanmax(np.abs(th_twin[on:] - th_twin[on])))
        vel_log = float(np.nanmax(np.abs(sig.omega_r_rad_s[w.index + on:w.index + len(w.t_s)])))
        vel_twin = float(np.nanmax(np.abs(run.omega_r_rad_s[a + on:b])))
        pk_log = float(np.nanmax(w.force_n))
        pk_twin = float(np.nanmax(f_pred[a:b]))
        rows.append({
            "collision": w.collision, "onset_s": w.t_on_s,
            "peak_force_log_n": pk_log, "peak_force_twin_n": pk_twin,
            "peak_force_error_pct": _pct(pk_twin, pk_log),
            "peak_displacement_log_rad": disp_log, "peak_displacement_twin_rad": disp_twin,
            "peak_displacement_error_pct": _pct(disp_twin, disp_log),
            "peak_velocity_log_rad_s": vel_log, "peak_velocity_twin_rad_s": vel_twin,
            "peak_velocity_error_pct": _pct(vel_twin, vel_log),
            "nrmse_theta_r": nrmse(th_twin, th_log),
            "nrmse_force": nrmse(f_pred[a:b], w.force_n),
        })
    errors = np.array([r["peak_force_error_pct"] for r in rows])
    return {
        "log": record.meta.log, "key": record.meta.key, "campaign": record.meta.campaign,
        "condition": {"profile": record.meta.profile, "eta": record.meta.eta,
                      "damping_nms_per_rad": record.meta.damping_nms_per_rad},
        "collision": chosen[0].collision if len(chosen) == 1 else None,
        "span_s": [float(sig.t_s[start]), float(sig.t_s[stop - 1])],
        "model": model, "params_source": source,
        "params": {k: getattr(params, k) for k in (
            "kr_nm_per_rad", "cir_nms_per_rad", "cie_nms_per_rad", "contact_stiffness_n_per_m",
            "contact_damping_ns_per_m")},
        "alignment": alignment,
        "nrmse": {"theta_r": nrmse(run.theta_r_rad[:n], sig.theta_r_rad[sl]),
                  "omega_r": nrmse(run.omega_r_rad_s[:n], sig.omega_r_rad_s[sl]),
                  "force": nrmse(f_pred, sig.force_n[sl])},
        "nrmse_definition": "RMSE / range of the recorded signal over the replayed span",
        "peak_force_error_pct": {"mean": float(np.mean(errors)),
                                 "mean_abs": float(np.mean(np.abs(errors))),
                                 "max_abs": float(np.max(np.abs(errors)))},
        "collisions": rows,
    }


def _write(out: Path, record: LogRecord, sig: Signals, run: Signals,
           chosen: Sequence[CollisionWindow], start: int, stop: int, f_pred: FloatArray,
           summary: dict[str, Any]) -> dict[str, Path]:
    n = stop - start
    t = sig.t_s[start:stop]
    paths: dict[str, Path] = {}
    fig = Figure(figsize=(9.0, 7.0), dpi=100, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("θr [rad]", sig.theta_r_rad[start:stop], run.theta_r_rad[:n]),
            ("θ̇r [rad/s]", sig.omega_r_rad_s[start:stop], run.omega_r_rad_s[:n]),
            ("F [N]", sig.force_n[start:stop], f_pred))
    for ax, (label, meas, pred) in zip(axes, rows, strict=True):
        ax.plot(t, meas, color="#222222", lw=1.0, label="hardware log")
        ax.plot(t, pred, color="#d62728", lw=1.0, ls="--", label="twin replay")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("log time [s]")
    fig.suptitle(f"Replay of {figure_text(record.meta.log)} ({record.meta.profile}, η = "
                 f"{record.meta.eta:g}): NRMSE F {summary['nrmse']['force']:.3f}, "
                 f"θr {summary['nrmse']['theta_r']:.3f}", fontsize=10)
    path = out / "replay_overlay.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    paths["overlay"] = path
    w = chosen[0]
    a, b = w.index - start, w.index - start + len(w.t_s)
    fig = Figure(figsize=(7.0, 7.0), dpi=100, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t_ms = (w.t_s - w.onset_s) * 1e3
    for ax, (label, meas, pred) in zip(axes, rows, strict=True):
        ax.plot(t_ms, meas[a:b], color="#222222", lw=1.2, label="hardware log")
        ax.plot(t_ms, pred[a:b], color="#d62728", lw=1.2, ls="--", label="twin replay")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time from collision onset [ms]")
    row = summary["collisions"][0]
    fig.suptitle(f"{figure_text(record.meta.log)}, collision {w.collision}: peak force "
                 f"{row['peak_force_log_n']:.2f} N (log) vs {row['peak_force_twin_n']:.2f} N "
                 "(twin)", fontsize=10)
    path = out / f"replay_collision_{w.collision}.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    paths["collision"] = path
    paths["json"] = write_json(out / "replay.json", summary)
    return paths


def verdict(summary: dict[str, Any]) -> str:
    """The replay in one sentence: what was replayed, with which parameters, and how close the
    twin came (peak force, NRMSE)."""
    c = summary["condition"]
    what = (f"collision {summary['collision']} of {summary['log']}"
            if summary.get("collision") is not None
            else f"{len(summary['collisions'])} collisions of {summary['log']}")
    n = summary["nrmse"]
    if len(summary["collisions"]) == 1:
        row = summary["collisions"][0]
        peak = (f"peak force {row['peak_force_twin_n']:.2f} N in the twin against "
                f"{row['peak_force_log_n']:.2f} N logged ({row['peak_force_error_pct']:+.1f} %)")
    else:
        pk = summary["peak_force_error_pct"]
        peak = (f"peak-force error {pk['mean']:+.1f} % on average, at most "
                f"{pk['max_abs']:.1f} % in magnitude")
    return (f"The {summary['model']} model replayed {what} ({c['profile']}, η = {c['eta']:g}) "
            f"with {summary['params_source']}: {peak}; NRMSE of F {n['force']:.3f}, of θr "
            f"{n['theta_r']:.3f}, of θ̇r {n['omega_r']:.3f} (RMSE over the recorded range).")


def write_replay_page(out: Path, summary: dict[str, Any], paths: dict[str, Path]) -> Path:
    """``out/index.html``: the replay's verdict, its collisions, its figures and the video, on
    the page base all rigtwin's pages share (figures embedded, the video linked)."""
    from rigtwin.pipeline.report.page import embedded_figure, esc, render_page, table

    rows = [[str(r["collision"]), f"{r['peak_force_log_n']:.2f}", f"{r['peak_force_twin_n']:.2f}",
             f"{r['peak_force_error_pct']:+.1f}", f"{r['peak_displacement_error_pct']:+.1f}",
             f"{r['peak_velocity_error_pct']:+.1f}", f"{r['nrmse_force']:.3f}",
             f"{r['nrmse_theta_r']:.3f}"] for r in summary["collisions"]]
    parts = [f"<p class='verdict' id='verdict'>{esc(verdict(summary))}</p>",
             table(["collision", "peak force, log [N]", "twin [N]", "error [%]",
                    "peak displacement error [%]", "peak velocity error [%]", "NRMSE(F)",
                    "NRMSE(θr)"], rows, cls="num")]
    if "video" in paths:
        name = esc(paths["video"].name)
        speed = esc(summary.get("video_speed", ""))
        width, height = VIDEO_SIZE
        media = (f"<video src='{name}' controls loop width='{width}'></video>"
                 if paths["video"].suffix == ".mp4"
                 else f"<img src='{name}' alt='replay video' width='{width}' height='{height}'>")
        parts.append(f"<h2>Video</h2><figure>{media}<figcaption>The PyBullet twin driven by the "
                     f"recorded plate motion, beside the force and the robot's angle (log "
                     f"black, twin red dashed; cursor: now); plays at {speed}; "
                     f"{width}×{height} px (<a href='{name}'>{name}</a>).</figcaption></figure>")
    parts.append("<h2>Figures</h2>")
    for key, caption in (("collision", "One collision from its onset: log (black) and twin "
                                       "(red dashed)"),
                         ("overlay", "The replayed span: log (black) and twin (red dashed)")):
        if key in paths:
            parts.append(embedded_figure(paths[key], out, alt=caption, caption_html=esc(caption)))
    parts.append("<p>Files: <a href='replay.json'>replay.json</a> (every number on this page, "
                 "the alignment applied and the parameters used).</p>")
    page = render_page(title=f"rigtwin replay — {summary['log']}",
                       subtitle=f"model {summary['model']} · parameters: "
                                f"{summary['params_source']}", body="\n".join(parts))
    path = out / "index.html"
    with atomic_output(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path


def playback_speed(slow_motion: float) -> str:
    """``real time`` or ``10× slow motion``: how the video plays against the log's clock."""
    if math.isclose(slow_motion, 1.0, rel_tol=1e-6):
        return "real time"
    return f"{slow_motion:g}× slow motion"


def _title_strip(width: int, text: str) -> npt.NDArray[np.uint8]:
    """A white band ``width`` px wide with ``text`` (the video's labels), RGB."""
    fig = Figure(figsize=(width / 100, VIDEO_STRIP_PX / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    fig.text(0.01, 0.5, text, fontsize=7, va="center")
    canvas.draw()  # type: ignore[no-untyped-call]
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[no-untyped-call]


def _video(out: Path, frames: Sequence[tuple[float, npt.NDArray[np.uint8]]], t: FloatArray,
           force_log: FloatArray, force_twin: FloatArray, theta_log: FloatArray,
           theta_twin: FloatArray, *, slow_motion: float, what: str) -> Path:
    """The twin's frames beside the traces of the force and of the robot's angle from its
    first value (log black solid, twin red dashed, as in the figures) with a moving cursor,
    under a band saying what is shown and at what speed it plays (:data:`VIDEO_SIZE`): MP4 with
    imageio-ffmpeg, else GIF."""
    if not frames:
        raise ReplayError("the twin rendered no frame; cannot write a video")
    h, w = frames[0][1].shape[:2]
    strip = _title_strip(2 * w, f"Replay of {what}, plays at {playback_speed(slow_motion)}\n"
                                "left: the PyBullet twin, plate driven by the recorded motion"
                                " · right: force and robot angle, log and twin; cursor: now")
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    top = fig.add_axes((0.16, 0.56, 0.8, 0.4))
    bottom = fig.add_axes((0.16, 0.14, 0.8, 0.4), sharex=top)
    top.plot(t, force_log, color="#222222", lw=0.9, label="log")
    top.plot(t, force_twin, color="#d62728", lw=0.9, ls="--", label="twin")
    bottom.plot(t, 1e3 * (theta_log - theta_log[0]), color="#222222", lw=0.9)
    bottom.plot(t, 1e3 * (theta_twin - theta_twin[0]), color="#d62728", lw=0.9, ls="--")
    top.set_ylabel("F [N]", fontsize=7)
    bottom.set_ylabel("θr − θr(0) [mrad]", fontsize=7)
    bottom.set_xlabel("t [s]", fontsize=7)
    top.tick_params(labelsize=6, labelbottom=False)
    bottom.tick_params(labelsize=6)
    top.legend(fontsize=6, loc="upper right")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    canvas.draw()  # type: ignore[no-untyped-call]
    panel = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[no-untyped-call]
    y0 = int(h - top.transAxes.transform((0, 1))[1])
    y1 = int(h - bottom.transAxes.transform((0, 0))[1])
    images = []
    for tt, rgb in frames:
        x = round(top.transData.transform((tt, 0.0))[0])
        side = panel.copy()
        if 0 <= x < w:
            side[max(y0, 0):min(y1, h), max(x - 1, 0):x + 1] = (31, 119, 180)
        images.append(np.concatenate([strip, np.concatenate([rgb[:h, :w], side[:h]], axis=1)],
                                     axis=0))
    fps = VIDEO_FPS
    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        path = out / "replay.mp4"
        with atomic_output(path) as tmp:
            iio.imwrite(tmp, np.stack(images), extension=".mp4", fps=fps, codec="libx264")
    else:
        path = out / "replay.gif"
        with atomic_output(path) as tmp:
            iio.imwrite(tmp, np.stack(images), extension=".gif", duration=1000.0 / fps, loop=0)
    return path
