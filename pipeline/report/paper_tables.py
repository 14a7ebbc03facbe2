"""The paper's published α/β numbers (Hamid et al., Tables II–IV), for side-by-side display.

Table I (cp, cm) lives beside its procedure: ``rigtwin.pipeline.analysis.metrics.PAPER_TABLE_I``.

Values are transcribed from the paper (Hamid et al., cited in docs/rig.md); keys follow
docs/metrics.md (``quantity`` ∈ peak_force, peak_displacement, peak_velocity, rms_power, cvr;
``statistic`` ∈ mean, std, value). A missing key means the paper gives no such number.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["PAPER_TABLE_II", "PAPER_TABLE_III", "PAPER_TABLE_IV"]

PaperAB = Mapping[tuple[float, str, str], tuple[float, float]]

PAPER_TABLE_II: PaperAB = {
    # simulation (Model 1): (eta, quantity, statistic) -> (alpha %, beta %)
    (0.5, "peak_force", "mean"): (-41.984, -58.819),
    (1.0, "peak_force", "mean"): (-55.961, -71.291),
    (1.5, "peak_force", "mean"): (-62.609, -76.466),
    (0.5, "peak_velocity", "mean"): (-23.974, 1.706),
    (1.0, "peak_velocity", "mean"): (-28.165, 3.201),
    (1.5, "peak_velocity", "mean"): (-33.773, 1.094),
    (0.5, "peak_displacement", "mean"): (-5.466, -1.330),
    (1.0, "peak_displacement", "mean"): (-0.622, 0.826),
    (1.5, "peak_displacement", "mean"): (-3.028, -0.652),
    (0.5, "rms_power", "mean"): (-7.150, -28.265),
    (1.0, "rms_power", "mean"): (-7.475, -35.987),
    (1.5, "rms_power", "mean"): (-2.878, -36.754),
}
"""Table II (simulation): magnitudes only."""

PAPER_TABLE_III: PaperAB = {
    # experiment: (eta, quantity, statistic) -> (alpha %, beta %); "std" = "variability of"
    (0.5, "peak_force", "mean"): (-19.942, -22.768),
    (0.5, "peak_force", "std"): (-38.907, -23.202),
    (0.5, "peak_displacement", "mean"): (13.083, -0.361),
    (0.5, "peak_displacement", "std"): (-34.002, -46.057),
    (0.5, "peak_velocity", "mean"): (-5.167, -0.319),
    (0.5, "peak_velocity", "std"): (-19.360, -40.250),
    (0.5, "rms_power", "mean"): (-14.273, -18.563),
    (1.0, "peak_force", "mean"): (-23.092, -28.955),
    (1.0, "peak_force", "std"): (-35.085, -49.715),
    (1.0, "peak_displacement", "mean"): (-14.899, 0.945),
    (1.0, "peak_displacement", "std"): (-37.947, -52.440),
    (1.0, "peak_velocity", "mean"): (-3.481, -0.974),
    (1.0, "peak_velocity", "std"): (-45.420, -53.591),
    (1.0, "rms_power", "mean"): (0.779, -5.555),
    (1.5, "peak_force", "mean"): (-22.984, -27.448),
    (1.5, "peak_force", "std"): (-63.776, -67.122),
    (1.5, "peak_displacement", "mean"): (-16.064, 1.395),
    (1.5, "peak_displacement", "std"): (-35.704, 64.603),
    (1.5, "peak_velocity", "mean"): (-6.012, -0.335),
    (1.5, "peak_velocity", "std"): (-10.109, -24.311),
    (1.5, "rms_power", "mean"): (-7.953, -15.165),
}
"""Table III (experiment). The paper prints +64.603 for β of the peak-displacement variability
at η = 1.5; it is transcribed as printed."""

PAPER_TABLE_IV: PaperAB = {
    (0.5, "cvr", "value"): (-22.238, -20.740),
    (1.0, "cvr", "value"): (-22.334, -38.426),
    (1.5, "cvr", "value"): (-39.395, -35.915),
}
"""Table IV (experiment): the joint's coefficient of variation Cvr (eq. 8)."""
