"""Strike-to-strike variation the operator cannot see (not in the commanded trajectory).

On the rig no two strikes are alike: the contact's stiffness changes with where the plate lands,
the environment's drag changes with temperature and lubrication, and the plate's contact surface
sits a fraction of a millimetre differently each cycle, which changes the impact speed. A seeded
:class:`StrikeVariation` draws one multiplier / offset per cycle (``Trajectory.cycle``) so that
simulated campaigns have a spread to measure, reproducibly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["StrikeDraws", "StrikeVariation"]


@dataclass(frozen=True, kw_only=True)
class StrikeVariation:
    """Relative standard deviations (and an offset std) of per-cycle perturbations.

    - ``contact_stiffness_rel_std``: contact stiffness ``kc`` (and ``dc``) × ``(1 + ε)``;
    - ``friction_rel_std``: the environment's drag ``cie`` × ``(1 + ε)`` (the controller's
      feed-forward stays nominal);
    - ``contact_offset_std_rad``: the plate's contact surface shifted by ``ε`` [rad at the
      pinion], ``δ = r·(θr − θe + ε)``: positive strikes earlier and faster.
    """

    contact_stiffness_rel_std: float = 0.05
    friction_rel_std: float = 0.10
    contact_offset_std_rad: float = 0.02
    seed: int = 0

    @classmethod
    def none(cls) -> StrikeVariation:
        """No variation: every strike identical."""
        return cls(contact_stiffness_rel_std=0.0, friction_rel_std=0.0, contact_offset_std_rad=0.0)

    @property
    def is_none(self) -> bool:
        return (
            self.contact_stiffness_rel_std == 0
            and self.friction_rel_std == 0
            and self.contact_offset_std_rad == 0
        )

    def draw(self, n_cycles: int) -> StrikeDraws:
        """Per-cycle perturbations for cycles ``0 … n_cycles`` (index = ``Trajectory.cycle``).

        Multipliers are clipped to [0.5, 1.5] so a draw never makes a parameter negative.
        The same seed gives the same draws whatever ``n_cycles`` is (draws are made per cycle).
        """
        n = n_cycles + 1
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal((n, 3)) if n > 0 else np.zeros((0, 3))
        return StrikeDraws(
            contact_stiffness_factor=np.clip(
                1.0 + self.contact_stiffness_rel_std * z[:, 0], 0.5, 1.5
            ),
            friction_factor=np.clip(1.0 + self.friction_rel_std * z[:, 1], 0.5, 1.5),
            contact_offset_rad=self.contact_offset_std_rad * z[:, 2],
        )


@dataclass(frozen=True, kw_only=True, eq=False)
class StrikeDraws:
    """The drawn per-cycle values; index with ``Trajectory.cycle(t)`` (clipped to the range)."""

    contact_stiffness_factor: npt.NDArray[np.float64]
    friction_factor: npt.NDArray[np.float64]
    contact_offset_rad: npt.NDArray[np.float64]

    def index(self, cycle: int) -> int:
        return min(max(cycle, 0), len(self.friction_factor) - 1)
