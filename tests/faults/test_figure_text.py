"""A log folder named with matplotlib math text (``$…$``) is drawn as written, never parsed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from rigtwin.pipeline.report.figures import Trace, figure_text, force_trace_figure, overlay_figure

HOSTILE = r"hardware (logs/$\frac{$_eta1 #0)"  # an unbalanced math group: a parse error


def _trace(label: str) -> Trace:
    t_s = np.linspace(0.0, 0.05, 50)
    wave = np.sin(60.0 * t_s)
    return Trace(source="hardware", label=label, t_s=t_s, force_n=wave, theta_r_rad=wave,
                 omega_r_rad_s=wave, omega_e_rad_s=0.5 * wave)


def test_the_hostile_name_breaks_math_text_unescaped(tmp_path: Path) -> None:
    """Negative control: the name above does crash matplotlib when not escaped."""
    fig = Figure()
    fig.suptitle(HOSTILE)
    with pytest.raises(ValueError, match="ParseSyntaxException"):
        fig.savefig(tmp_path / "raw.png")


def test_figures_with_a_math_text_log_name_draw(tmp_path: Path) -> None:
    trace = _trace(HOSTILE)
    assert force_trace_figure(trace, tmp_path / "trace.png").stat().st_size > 0
    assert overlay_figure([trace], tmp_path / "overlay.png",
                          title=f"overlay of {HOSTILE}").stat().st_size > 0
    fig = Figure()
    text = fig.suptitle(figure_text(HOSTILE))
    fig.savefig(tmp_path / "escaped.png")
    assert text.get_text() == HOSTILE.replace("$", r"\$")
