"""Model 2's environment equation solved exactly: the plate's θe under its controller and a force.

Model 2's environment equation (docs/rig.md) is linear,
``Je·θ̈e + (ce + cie)·θ̇e + ke·θe = ke·θe* + (ce + ĉie)·θ̇e* + r·F``, so for a given contact force
it is solved exactly (zero-order-hold discretisation, one IIR filter) rather than stepped: a
millisecond per log, where a twin run of a whole log costs a quarter of a second (the
identification solves it for every evaluation, ``rigtwin.pipeline.fit.evaluator``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
from scipy import linalg, signal

from rigtwin.twin.actuator import MotorFriction
from rigtwin.twin.params import RigParams

__all__ = ["PlateInput", "environment_response", "plate_friction"]

FloatArray = npt.NDArray[np.float64]


def environment_response(
    t_s: FloatArray,
    force_n: FloatArray,
    params: RigParams,
    *,
    cie_nms_per_rad: float,
    initial: tuple[float, float],
) -> FloatArray:
    """θe of Model 2's environment under its controller, pushed by the contact force ``force_n``.

    ``Je·θ̈e = ke·(θe* − θe) + ce·(θ̇e* − θ̇e) + ĉie·θ̇e* − cie·θ̇e + r·F`` (docs/rig.md) is linear with
    one input torque ``u = ke·θe* + (ce + ĉie)·θ̇e* + r·F``. It is discretised exactly for an
    input held over each sample period at its mid-period value (``θe*``, ``θ̇e*`` evaluated at
    ``t + dt/2``, ``F`` the mean of the period's two samples; holding the period's first value
    instead would delay ``u`` by half a period, 0.5 ms, which at the plate's 30 rad/s is 15 mrad
    of θe and biases ``cie``): one second-order IIR filter for the forced part plus the free
    response from ``initial = (θe, θ̇e)`` at ``t_s[0]``. (:class:`PlateInput` keeps ``u`` for
    several values of ``cie``.)
    """
    return PlateInput(t_s, force_n, params).response(cie_nms_per_rad, initial)


class PlateInput:
    """The input torque ``u`` of :func:`environment_response` over ``t_s`` for one contact
    force: the response to it at any ``cie`` (the identification varies ``cie`` for one force)
    costs only the filters."""

    def __init__(self, t_s: FloatArray, force_n: FloatArray, params: RigParams) -> None:
        t = np.asarray(t_s, dtype=float)
        self.n = n = len(t)
        self.params = params
        if n < 2:
            self.dt, self.u = 0.0, np.zeros(n)
            return
        self.dt = dt = float(t[1] - t[0])
        ke, ce = params.ke_nm_per_rad, params.ce_nms_per_rad
        traj = params.trajectory
        w = 2.0 * math.pi * traj.frequency_hz
        tm = t + 0.5 * dt
        target = traj.l0_rad + traj.amplitude_rad * np.sin(w * tm)
        target_w = traj.amplitude_rad * w * np.cos(w * tm)
        f = np.nan_to_num(np.asarray(force_n, dtype=float))
        f_mid = np.empty(n)
        f_mid[:-1] = 0.5 * (f[:-1] + f[1:])
        f_mid[-1] = f[-1]
        self.u = (ke * target + (ce + params.cie_ff_nms_per_rad) * target_w
                  + params.pinion_radius_m * f_mid)

    def forced(self, cie_nms_per_rad: float, torque_nm: FloatArray) -> FloatArray:
        """θe [rad] forced by ``torque_nm`` alone (held over each sample period, from rest): the
        part of :meth:`response` that an input term contributes, the model being linear."""
        p = self.params
        b, a, _ = _discretised(p.Je_kgm2, p.ke_nm_per_rad, p.ce_nms_per_rad + cie_nms_per_rad,
                               self.dt)
        return np.asarray(signal.lfilter(b, a, torque_nm), dtype=float)

    def response(self, cie_nms_per_rad: float, initial: tuple[float, float],
                 friction_nm: FloatArray | None = None) -> FloatArray:
        """θe [rad] with the plate's damping ``cie_nms_per_rad``, from ``initial`` (θe, θ̇e);
        ``friction_nm``: the drive's friction torque over each sample period
        (:func:`plate_friction`), taken from the input."""
        n = self.n
        if n < 2:
            return np.full(n, initial[0])
        p = self.params
        b, a, inv = _discretised(p.Je_kgm2, p.ke_nm_per_rad, p.ce_nms_per_rad + cie_nms_per_rad,
                                 self.dt)
        forced = signal.lfilter(b, a, self.u if friction_nm is None else self.u - friction_nm)
        x0 = np.asarray(initial, dtype=float)
        past = [float((inv @ x0)[0]), float((inv @ inv @ x0)[0])]
        zi = signal.lfiltic([1.0], a, past)
        free, _ = signal.lfilter([1.0], a, np.zeros(n), zi=zi)
        return np.asarray(forced + free, dtype=float)


def plate_friction(omega_e_rad_s: FloatArray, friction: MotorFriction) -> FloatArray:
    """The plate drive's friction over each sample period [N·m], for :meth:`PlateInput.response`,
    evaluated on a recorded plate velocity (the mean of each period's two samples' values):
    the smooth law ``tanh(ω/w)·L(ω)``, or ``sgn(ω)·L(ω)`` for the stick-slip and the LuGre laws
    (LuGre's steady sliding; the plate, driven along its trajectory, slides but for its brief
    reversals). docs/actuator.md, "Identification"."""
    w = np.nan_to_num(np.asarray(omega_e_rad_s, dtype=float))
    level = friction.level_array(w)
    shape = (np.tanh(w / friction.width_rad_s) if friction.width_rad_s is not None
             else np.sign(w))
    tf = shape * level
    out = np.empty(len(tf))
    out[:-1] = 0.5 * (tf[:-1] + tf[1:])
    out[-1:] = tf[-1:]
    return out


@functools.lru_cache(maxsize=256)
def _discretised(Je: float, ke: float, c: float, dt: float) -> tuple[FloatArray, FloatArray,
                                                                     FloatArray]:
    """``(b, a, Ad⁻¹)``: the transfer function θe/u of ``Je·θ̈ + c·θ̇ + ke·θ = u`` discretised
    exactly for a held input at period ``dt``, ``(b1·z + b2)/(z² + a1·z + a2)``."""
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0], M[1, 1], M[1, 2] = -ke / Je, -c / Je, 1.0 / Je
    E = linalg.expm(M * dt)
    Ad, Bd = E[:2, :2], E[:2, 2]
    a = np.array([1.0, -float(np.trace(Ad)), float(np.linalg.det(Ad))])
    b = np.array([0.0, float(Bd[0]), float(Ad[0, 1] * Bd[1] - Ad[1, 1] * Bd[0])])
    return b, a, np.linalg.inv(Ad)
