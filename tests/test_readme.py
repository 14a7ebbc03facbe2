"""The README's Python example runs and prints the numbers the README quotes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_python_example_runs_and_matches_the_quoted_numbers(tmp_path: Path) -> None:
    text = README.read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S)
    assert code is not None
    script = tmp_path / "example.py"
    script.write_text(code.group(1), encoding="utf-8")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    printed = dict(re.findall(r"^(\w+)\s+([-\d.e]+)$", out, re.M))
    quoted = dict(re.findall(r"`(\w+) ([-\d.]+)`", text))
    for name in ("peak_force_n", "peak_displacement_rad", "peak_velocity_rad_s", "rms_power_w"):
        value, claim = float(printed[name]), quoted[name]
        digits = len(claim.split(".")[1]) if "." in claim else 0
        assert round(value, digits) == float(claim), (name, value, claim)


@pytest.mark.slow
def test_python_api_example_runs(tmp_path: Path) -> None:
    """The "Python API" section's example, run as a reader would from the checkout (beside a
    link to the shipped campaign): its fit converges without a warning, with the numbers the
    README quotes, and it writes nothing where it runs."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    (tmp_path / "data").symlink_to(README.parent / "data", target_is_directory=True)
    script = tmp_path / "api_example.py"
    script.write_text(code.group(1), encoding="utf-8")
    scratch = tmp_path / "scratch"  # the example's temporary folder lands here, not in /tmp
    scratch.mkdir()
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         check=True, timeout=300, cwd=tmp_path,
                         env={**os.environ, "TMPDIR": str(scratch)}).stdout
    assert "('logs/h_eta0', 'written', 11)" in out
    assert "converged True warnings []" in out
    kr = re.search(r"^kr (\S+) 95 % CI \[(\S+), (\S+)\] nominal (\S+)$", out, re.M)
    assert kr is not None, out
    value, lo, hi = (float(kr.group(i)) for i in (1, 2, 3))
    assert lo < value < hi
    quoted = re.search(r"`kr` (\S+), 95 % interval \[(\S+), (\S+)\]", text)
    assert quoted is not None
    for got, claim in zip((value, lo, hi), quoted.groups(), strict=True):
        assert got == pytest.approx(float(claim), rel=5e-3), (got, claim)
    assert lo < 8.64 < hi  # TRUTH.toml's kr, as the README says
    made = re.search(r"^(\S+index\.html) \(", out, re.M)
    assert made is not None, out
    assert Path(made.group(1)).is_file()
    assert Path(made.group(1)).is_relative_to(scratch)  # a temporary folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["api_example.py", "data", "scratch"]
    assert "12 runs" in out
