"""The README's Python example runs and prints the numbers the README quotes."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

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
