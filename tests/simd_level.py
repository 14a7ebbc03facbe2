"""Print numpy's highest SIMD dispatch level that this machine has (empty if none above the
baseline): the level ``make test-simd`` switches off with ``NPY_DISABLE_CPU_FEATURES``."""

from __future__ import annotations


def highest_level() -> str:
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as umath  # type: ignore[no-redef]
    found = [name for name in umath.__cpu_dispatch__ if umath.__cpu_features__.get(name)]
    groups = [name for name in found if name.startswith("X86_V")]  # numpy 2's x86-64 levels
    return (groups or found or [""])[-1]


if __name__ == "__main__":
    print(highest_level())
