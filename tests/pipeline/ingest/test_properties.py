"""Hypothesis: the unit conversions invert, the int32 unwrap is exact across wraps, and the CSV
reader drops exactly the comment and blank lines a line-by-line reading drops."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rigtwin.pipeline.emulation.logwriters import wrap_int32
from rigtwin.pipeline.ingest.convert import unwrap_int32
from rigtwin.pipeline.ingest.csvtrio import without_comments
from rigtwin.twin.params import MotorParams

motors = st.builds(
    MotorParams,
    counts_per_turn=st.integers(1, 100_000),
    gear_ratio=st.floats(0.01, 1000.0),
    torque_constant_nm_per_a=st.floats(1e-4, 10.0),
)
values = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(motors, values)
def test_conversions_invert(motor: MotorParams, x: float) -> None:
    tol = 1e-9 * max(1.0, abs(x))
    assert abs(motor.qc_to_rad(motor.rad_to_qc(x)) - x) <= tol
    assert abs(motor.rpm_to_rad_s(motor.rad_s_to_rpm(x)) - x) <= tol
    assert abs(motor.ma_to_nm(motor.nm_to_ma(x)) - x) <= tol


@settings(max_examples=300, deadline=None)
@given(st.integers(-(2**31), 2**31 - 1),
       st.lists(st.integers(-(2**31) + 1, 2**31 - 1), min_size=0, max_size=200))
def test_unwrap_int32_is_exact(start: int, steps: list[int]) -> None:
    """Any true motion whose steps stay below 2³¹ counts, seen through a wrapping int32 counter
    (forward and backward wraps), unwraps to exactly the true counts."""
    true = np.cumsum(np.array([start, *steps], dtype=object)).astype(object)
    shown = wrap_int32(np.array([int(v) % 2**32 - (2**32 if int(v) % 2**32 >= 2**31 else 0)
                                 for v in true], dtype=np.int64))
    got = unwrap_int32(shown)
    assert [int(v) for v in got] == [int(v) for v in true]


def test_unwrap_forward_and_backward_wrap() -> None:
    counts = np.array([2**31 - 2, 2**31 - 1, -(2**31), -(2**31) + 5, 2**31 - 3], dtype=np.int64)
    assert unwrap_int32(counts).tolist() == [2**31 - 2, 2**31 - 1, 2**31, 2**31 + 5, 2**31 - 3]


def _line_by_line(data: bytes) -> tuple[bytes, list[int]]:
    """What ``without_comments`` must return: the plain reading, one line at a time."""
    lines = data.removeprefix(b"\xef\xbb\xbf").splitlines(keepends=True)
    kept = [(i + 1, line) for i, line in enumerate(lines)
            if not line.lstrip().startswith(b"#") and line.strip()]
    return b"".join(line for _, line in kept), [n for n, _ in kept]


@settings(max_examples=300, deadline=None)
@given(st.booleans(), st.lists(st.sampled_from(
    [b"1", b"a,", b"#", b" ", b"\t", b"\n", b"\r", b"\r\n", b"\x0b", b"\x0c", b"x#", b"\xef"]),
    max_size=40), st.integers(1, 9))
def test_comment_lines_are_dropped_as_line_by_line(bom: bool, parts: list[bytes],
                                                   block: int) -> None:
    """Also when the file is read a few bytes at a time (blocks cut lines and \\r\\n pairs)."""
    data = (b"\xef\xbb\xbf" if bom else b"") + b"".join(parts)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.csv"
        path.write_bytes(data)
        assert without_comments(path) == _line_by_line(data)
        assert without_comments(path, block_bytes=block) == _line_by_line(data)
