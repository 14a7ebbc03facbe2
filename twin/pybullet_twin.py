"""The PyBullet twin of the rig: Model 2 (docs/rig.md) stepped on the URDF's one multibody.

Per step (fixed ``dt_s``, semi-implicit Euler as Bullet's Featherstone integrator does it):

1. read the two pinion joints (one ``getJointStates``): θr, θ̇r, θe, θ̇e;
2. the load-cell model: ``δ = r·(θr − θe + ε)``, ``F = max(0, kc·δ + dc·δ̇)`` while ``δ > 0``
   (θ0 of the hyperbolic profile latched to θr on the step where δ turns positive);
3. the robot controller ``τr,cmd = −kr·θr − c(θr)·θ̇r`` and the environment controller
   ``τe,cmd = ke·(θe* − θe) + ce·(θ̇e* − θ̇e) + ĉie·θ̇e*``;
4. one ``setJointMotorControlArray(TORQUE_CONTROL)``: pinion torques ``τr,cmd − cir·θ̇r`` and
   ``τe,cmd − cie·θ̇e`` (controller plus the motor's viscous friction), and the contact force as
   equal and opposite forces on the carriages' prismatic joints (−F on the robot's, +F on the
   plate's); the gear constraints carry them to the pinions (``r·F``). Out of contact the
   carriages are left out of the command: Bullet clears every applied torque after a step, so
   they get none either way;
5. ``stepSimulation``.

docs/rig.md's pitfalls, handled in :func:`connect_rig`: DIRECT client of its own per run
(disconnected in ``finally``, so runs can go in a process pool), or, with
``PyBulletTwin(reuse=True)``, one of this process's cached rigs (:func:`shared_rig`, below);
``URDF_USE_INERTIA_FROM_FILE``; the default velocity motors disabled (``VELOCITY_CONTROL`` with
force 0); linear/angular damping set to 0 with ``changeDynamics`` (which also lifts the joint-speed
cap far above the rig's and disables sleeping, so a robot at rest still feels the first torque); no
collision shapes in the URDF (the contact is ours); each pinion and its rack coupled by a
``JOINT_GEAR`` constraint inside the one body. Bullet's gear constraint is
``q̇_parent + ratio·q̇_child = 0`` (and, with ``erp ≠ 0``, a drift correction on
``q_parent + ratio·q_child``); with the carriage as parent and the pinion as child,
``ratio = −r`` gives ``x = r·θ``. ``erp = 0.2`` removes round-off drift (the test checks
``|x − r·θ|`` stays below 1e-9 m); it is safe here only because both links are in one body.

Replay (``prescribed``): the environment's two joints are reset every step to the recorded
``(θe, θ̇e)`` (and ``(r·θe, r·θ̇e)`` for the carriage) — the plate moves kinematically, as an
infinitely stiff position servo would, and the robot feels ``F`` through its carriage. The
step then reads the robot's pinion alone: the plate's state is the one just set.

Integration. Bullet's multibody step is semi-implicit Euler, ``v⁺ = v + h·a(x, v, t)``,
``x⁺ = x + h·v⁺``: read as leapfrog, the velocity it stores lives half a step behind the position
(``v_{n−½}``), and feeding that velocity to the damping terms (``c·θ̇r``, ``ce·θ̇e``, ``dc·δ̇``, the
friction) makes the whole scheme first order (−2 % peak force at 1 ms). The loop therefore
evaluates the model with the velocity at ``t_n``, ``v_n ≈ v_{n−½} + (h/2)·a_{n−1}`` (``a`` the
previous step's net torque over ``Jr``/``Je``), records that velocity, and starts Bullet's velocity
half a step early (``v_{−½} = v_0 − (h/2)·a_0``). The scheme is then second order: at 1 ms the peak
force is within 0.01 % of the ODE's and the free motion within 1e-4 rad.

Actuator terms (docs/actuator.md, ``rigtwin.twin.actuator``), each off by default and then
costing one test of a local flag per step:

- gearhead friction per motor, ``τf = sgn(ω)·(Fc + (Fs − Fc)·exp(−(ω/vs)²))``, as implicit
  friction on each step (``MotorFriction.step``): the frictionless step's velocity
  ``v* = v_{n−½} + h·τa/J`` is shrunk towards 0 by at most ``h·L/J``, never reversed, so a motor
  whose ``|τa| ≤ Fs`` stays exactly at rest and friction never adds energy; a stuck motor's
  velocity at ``t_n`` is 0 (no half-step kick); the smooth law ``tanh(ω/w)·L(ω)`` linearly
  implicit at the step's mid velocity (``MotorFriction.smooth_step``), and the LuGre law's
  bristle state staggered like the velocity and advanced exactly for the step's ``ω``
  (``MotorFriction.bristle_step``);
- the robot's EPOS loop on steps ``k·T/dt`` (``controller_period_s`` a whole number of steps):
  the command from the sampled state (``HeldCommand``: velocity averaged, delayed, clipped),
  held until the next instant; on the step where the held command jumps the pinion gets half of
  each side's command, so the step's impulse is the exact hold's;
- the torque limit, on the continuous controller's command too.

Rig reuse. Connecting a client and loading the URDF costs as much as half a second of
stepping, which dominates many short runs (identification replays every log at every
evaluation). :func:`shared_rig` keeps, per process, the connected rigs keyed by
``(URDF text, dt, pinion radius)`` — everything :func:`connect_rig` builds from ``params``; the
controller, friction and contact values are not in the rig, they are read by the step loop —
and :func:`reset_rig` puts a reused rig back where a new one starts: every joint at rest at 0,
no torque pending. The run's own start (``set_state``, the θ0 latch and the half-step kick, all
in the step loop) then follows exactly as on a new client; the URDF has no collision shapes and
sleeping is disabled, so Bullet keeps no other state between steps. A test checks that runs on a
reused rig are bitwise identical to runs on new clients. The cache is per process (a forked
worker starts its own) and is released at exit (:func:`release_rigs`).

Default time step ``DEFAULT_DT_S`` = 1 ms, one step per 1 kHz sample: halving it moves the
peak force by ≈ 0.01 % (the convergence test asks < 1 %), and it is the largest step that still
samples at the logs' 1 kHz.
"""

from __future__ import annotations

import atexit
import importlib
import math
import os
import sys
import time
from array import array
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from tempfile import TemporaryDirectory
from types import ModuleType

import numpy as np
import numpy.typing as npt

from rigtwin.twin.actuator import (
    ControllerLoop,
    FixedStepFriction,
    HeldCommand,
    MotorFriction,
    actuator_info,
    steps_per_period,
)
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2 import DEFAULT_STEP_S, CycleSchedule, initial_state, sample_times
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.urdf import ENV_PINION, ENV_RACK, LINKS, ROBOT_PINION, ROBOT_RACK, rig_urdf
from rigtwin.twin.variation import StrikeVariation


def _import_quietly(name: str) -> ModuleType:
    """Import ``name`` with file descriptor 2 sent to the null device: pybullet's C code prints
    a "pybullet build time" banner on stderr when it loads, once per process, which would
    otherwise reach every command's output once for each of its worker processes."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable stderr: nothing to silence
        return importlib.import_module(name)
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
            return importlib.import_module(name)
        finally:
            os.dup2(saved, 2)
            os.close(null)
    finally:
        os.close(saved)


pybullet = _import_quietly("pybullet")

__all__ = [
    "DEFAULT_DT_S",
    "GEAR_ERP",
    "FrameCallback",
    "PyBulletTwin",
    "RigHandle",
    "connect_rig",
    "release_rigs",
    "render_frame",
    "reset_rig",
    "shared_rig",
    "simulate_twin",
]

DEFAULT_DT_S = DEFAULT_STEP_S
"""The twin's default fixed time step [s] (see the module docstring for why)."""
GEAR_ERP = 0.2
GEAR_MAX_FORCE = 1.0e6

FrameCallback = Callable[[float, npt.NDArray[np.uint8]], None]
"""``callback(t_s, rgb)`` with an ``(height, width, 3)`` uint8 frame."""

_CONTROLLED = (ROBOT_PINION, ROBOT_RACK, ENV_PINION, ENV_RACK)
_PINIONS = (ROBOT_PINION, ENV_PINION)
_UNUSED = (0.0,) * len(_CONTROLLED)
"""The target positions, velocities and gains ``setJointMotorControlArray`` reads before it
knows that ``TORQUE_CONTROL`` ignores them (the step loop passes its arguments positionally)."""


@dataclass(frozen=True, kw_only=True)
class RigHandle:
    """A connected PyBullet client holding the rig (see :func:`connect_rig`)."""

    client: int
    body: int
    gears: tuple[int, int]
    dt_s: float

    def disconnect(self) -> None:
        pybullet.disconnect(physicsClientId=self.client)


def connect_rig(params: RigParams | None = None, *, dt_s: float = DEFAULT_DT_S,
                urdf_path: Path | None = None) -> RigHandle:
    """A new DIRECT client with the rig loaded and every docs/rig.md pitfall handled.

    ``urdf_path`` loads that file instead of rendering ``params`` (the tests load the shipped
    ``urdf/rig.urdf``). The caller must :meth:`RigHandle.disconnect`.
    """
    params = params or RigParams()
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ParameterError(f"dt_s = {dt_s!r} must be finite and > 0")
    client = pybullet.connect(pybullet.DIRECT)
    try:
        if urdf_path is None:
            with TemporaryDirectory(prefix="rigtwin-") as tmp:
                path = Path(tmp) / "rig.urdf"
                path.write_text(rig_urdf(params), encoding="utf-8")
                body = _load(path, client)
        else:
            body = _load(urdf_path, client)
        pybullet.setGravity(0.0, 0.0, -9.81, physicsClientId=client)
        pybullet.setPhysicsEngineParameter(fixedTimeStep=dt_s, numSubSteps=0,
                                           physicsClientId=client)
        n = pybullet.getNumJoints(body, physicsClientId=client)
        pybullet.setJointMotorControlArray(body, list(range(n)), pybullet.VELOCITY_CONTROL,
                                           forces=[0.0] * n, physicsClientId=client)
        for link in range(-1, n):
            pybullet.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0,
                                    jointDamping=0.0, maxJointVelocity=1.0e4,
                                    activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING,
                                    physicsClientId=client)
        gears = []
        for rack, pinion in ((ROBOT_RACK, ROBOT_PINION), (ENV_RACK, ENV_PINION)):
            gear = pybullet.createConstraint(body, rack, body, pinion, pybullet.JOINT_GEAR,
                                             [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                             physicsClientId=client)
            pybullet.changeConstraint(gear, gearRatio=-params.pinion_radius_m,
                                      maxForce=GEAR_MAX_FORCE, erp=GEAR_ERP,
                                      physicsClientId=client)
            gears.append(gear)
    except BaseException:
        pybullet.disconnect(physicsClientId=client)
        raise
    return RigHandle(client=client, body=body, gears=(gears[0], gears[1]), dt_s=dt_s)


def _load(path: Path, client: int) -> int:
    body = pybullet.loadURDF(str(path), useFixedBase=True,
                             flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    names = [pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode()
             for j in range(pybullet.getNumJoints(body, physicsClientId=client))]
    if tuple(names) != LINKS:
        raise ParameterError(f"{path}: joints {names} are not the rig's {list(LINKS)}")
    return int(body)


SHARED_RIGS_MAX = 4
"""How many rigs :func:`shared_rig` keeps connected per process (least recently used go)."""

_SHARED: OrderedDict[tuple[str, float, float], RigHandle] = OrderedDict()
_SHARED_PID: list[int] = [os.getpid()]


def shared_rig(params: RigParams | None = None, *, dt_s: float = DEFAULT_DT_S) -> RigHandle:
    """This process's connected rig for ``params`` and ``dt_s``, reset (:func:`reset_rig`).

    Made by :func:`connect_rig` on first use and kept (see "Rig reuse" in the module
    docstring); the caller must not disconnect it (:func:`release_rigs` does). A forked child
    does not use its parent's clients: it starts a cache of its own.
    """
    params = params or RigParams()
    if _SHARED_PID[0] != os.getpid():  # forked: the handles are the parent's
        _SHARED.clear()
        _SHARED_PID[0] = os.getpid()
    key = (rig_urdf(params), float(dt_s), float(params.pinion_radius_m))
    rig = _SHARED.get(key)
    if rig is not None and not pybullet.isConnected(physicsClientId=rig.client):
        del _SHARED[key]
        rig = None
    if rig is None:
        rig = connect_rig(params, dt_s=dt_s)
        _SHARED[key] = rig
        while len(_SHARED) > SHARED_RIGS_MAX:
            _, old = _SHARED.popitem(last=False)
            old.disconnect()
    else:
        _SHARED.move_to_end(key)
    reset_rig(rig)
    return rig


def _drop_shared(rig: RigHandle) -> None:
    """Forget (and disconnect) a shared rig whose run failed half-way."""
    for key, held in list(_SHARED.items()):
        if held is rig:
            del _SHARED[key]
    if pybullet.isConnected(physicsClientId=rig.client):
        rig.disconnect()


def release_rigs() -> None:
    """Disconnect every rig :func:`shared_rig` holds in this process (also run at exit)."""
    if _SHARED_PID[0] == os.getpid():
        for rig in _SHARED.values():
            if pybullet.isConnected(physicsClientId=rig.client):
                rig.disconnect()
    _SHARED.clear()
    _SHARED_PID[0] = os.getpid()


atexit.register(release_rigs)


def reset_rig(rig: RigHandle) -> None:
    """Put a used rig back where :func:`connect_rig` leaves a new one: every joint at rest at
    0, no torque pending on the controlled joints."""
    n = pybullet.getNumJoints(rig.body, physicsClientId=rig.client)
    movable = [j for j in range(n) if pybullet.getJointInfo(
        rig.body, j, physicsClientId=rig.client)[2] != pybullet.JOINT_FIXED]
    pybullet.resetJointStatesMultiDof(rig.body, movable, [[0.0]] * len(movable),
                                      [[0.0]] * len(movable), physicsClientId=rig.client)
    pybullet.setJointMotorControlArray(rig.body, list(_CONTROLLED), pybullet.TORQUE_CONTROL,
                                       forces=[0.0] * len(_CONTROLLED),
                                       physicsClientId=rig.client)


def set_state(rig: RigHandle, r_m: float, theta_r: float, omega_r: float,
              theta_e: float, omega_e: float) -> None:
    """Put both pinions and their racks at ``(θ, θ̇)`` and ``(r·θ, r·θ̇)``."""
    pybullet.resetJointStatesMultiDof(
        rig.body, list(_CONTROLLED),
        [[theta_r], [r_m * theta_r], [theta_e], [r_m * theta_e]],
        [[omega_r], [r_m * omega_r], [omega_e], [r_m * omega_e]],
        physicsClientId=rig.client,
    )


def render_frame(rig: RigHandle, *, width: int = 480, height: int = 270) -> npt.NDArray[np.uint8]:
    """One TinyRenderer image of the rig seen from the side, ``(height, width, 3)`` uint8."""
    view = pybullet.computeViewMatrix([0.34, -1.2, 0.34], [0.34, 0.0, 0.02], [0.0, 0.0, 1.0])
    proj = pybullet.computeProjectionMatrixFOV(40.0, width / height, 0.05, 5.0)
    _, _, rgba, _, _ = pybullet.getCameraImage(
        width, height, viewMatrix=view, projectionMatrix=proj,
        renderer=pybullet.ER_TINY_RENDERER, physicsClientId=rig.client,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()


class PyBulletTwin:
    """The PyBullet twin as a :class:`rigtwin.twin.signals.Simulator` (``source = "twin"``).

    ``dt_s`` is the fixed step; the sample period must be a whole number of steps. Frames for a
    video: pass ``on_frame`` (called with ``(t_s, rgb)``) and ``frame_rate_hz``; rendering
    happens only on those sample steps, never in the plain step loop.

    ``reuse=True`` runs on this process's cached rig for the run's URDF and step
    (:func:`shared_rig`, reset before each run) instead of a new client per run: the same
    signals, bit for bit, without the client's set-up cost.
    """

    name = "twin"

    def __init__(self, *, dt_s: float = DEFAULT_DT_S, reuse: bool = False) -> None:
        self.dt_s = dt_s
        self.reuse = reuse
        self.last_loop_wall_s: float | None = None
        """Wall time of the last run's step loop [s] (for the benchmark; kept out of
        ``Signals.info`` so that identical runs give identical metadata)."""

    def __call__(
        self,
        params: RigParams,
        profile: Hyperbolic | Constant,
        *,
        duration_s: float,
        variation: StrikeVariation | None = None,
        sample_rate_hz: float = 1000.0,
        prescribed: PrescribedMotion | None = None,
        initial: tuple[float, float, float, float] | None = None,
        dt_s: float | None = None,
        on_frame: FrameCallback | None = None,
        frame_rate_hz: float = 30.0,
        frame_size: tuple[int, int] = (480, 270),
    ) -> Signals:
        """Simulate ``duration_s`` of Model 2 in PyBullet, sampled at ``sample_rate_hz``.

        ``initial`` overrides docs/rig.md's start ``(θr, θ̇r, θe, θ̇e)``.
        """
        dt = self.dt_s if dt_s is None else dt_s
        if not (dt > 0 and math.isfinite(dt)):
            raise ParameterError(f"dt_s = {dt!r} must be finite and > 0")
        t = sample_times(duration_s, sample_rate_hz)
        stride_f = 1.0 / (sample_rate_hz * dt)
        stride = round(stride_f)
        if stride < 1 or abs(stride_f - stride) > 1e-6 * stride_f:
            raise ParameterError(
                f"sample period 1/{sample_rate_hz} Hz is not a whole number of twin steps of "
                f"{dt} s; choose dt_s = 1/(k·sample_rate_hz)"
            )
        if params.controller_period_s is not None:  # before connecting: a clear error, no rig
            steps_per_period(params.controller_period_s, dt, what="twin")
        frame_every = 0
        if on_frame is not None:
            frame_every = max(1, round(sample_rate_hz / frame_rate_hz))
        rig = shared_rig(params, dt_s=dt) if self.reuse else connect_rig(params, dt_s=dt)
        failed = True
        try:
            started = time.perf_counter()
            cols = _step_loop(rig, params, profile, len(t), stride,
                              CycleSchedule.build(params, variation, duration_s),
                              initial_state(params, prescribed, initial), prescribed,
                              on_frame, frame_every, frame_size)
            self.last_loop_wall_s = time.perf_counter() - started
            failed = False
        finally:
            if not self.reuse:
                rig.disconnect()
            elif failed:
                _drop_shared(rig)
        return Signals(
            t_s=t, theta_r_rad=cols[0], omega_r_rad_s=cols[1], theta_e_rad=cols[2],
            omega_e_rad_s=cols[3], force_n=cols[4], tau_r_nm=cols[5], damping_nms_per_rad=cols[6],
            info={"model": "twin", "engine": "pybullet", "dt_s": dt, "gear_erp": GEAR_ERP,
                  "replay": prescribed is not None, "steps": (len(t) - 1) * stride + 1,
                  **actuator_info(params, replay=prescribed is not None)},
        )


def _step_loop(
    rig: RigHandle,
    params: RigParams,
    profile: Hyperbolic | Constant,
    n_samples: int,
    stride: int,
    schedule: CycleSchedule,
    start: tuple[float, float, float, float],
    prescribed: PrescribedMotion | None,
    on_frame: FrameCallback | None,
    frame_every: int,
    frame_size: tuple[int, int],
) -> list[npt.NDArray[np.float64]]:
    """The lean step loop: plain floats and ``math``, one read and one command per step.

    Everything that does not change during the run is decided before it: which actuator terms
    are on (each off term costs one test of a local flag per step; a friction law, whichever it
    is, one call of its :class:`FixedStepFriction` step), the constants, the pybullet functions.
    Those get every argument positionally: pybullet looks each keyword it accepts up by name in
    the call's keywords, which for ``setJointMotorControlArray`` cost more than the rest of the
    step's Python (the target and gain sequences it then reads are ignored under
    ``TORQUE_CONTROL``; :data:`_UNUSED` fills them).
    """
    client, body, dt = rig.client, rig.body, rig.dt_s
    r = params.pinion_radius_m
    kr, cir = params.kr_nm_per_rad, params.cir_nms_per_rad
    ke, ce, cff = params.ke_nm_per_rad, params.ce_nms_per_rad, params.cie_ff_nms_per_rad
    traj = params.trajectory
    l0, amp, w = traj.l0_rad, traj.amplitude_rad, 2.0 * math.pi * traj.frequency_hz
    w_dt = w * dt
    if isinstance(profile, Hyperbolic):
        c0, span, eta = profile.c0_nms_per_rad, (
            profile.cmax_nms_per_rad - profile.c0_nms_per_rad), profile.eta
    else:
        c0, span, eta = profile.c_nms_per_rad, 0.0, 0.0
    set_state(rig, r, *start)

    # per-cycle values switch on precomputed steps (cycle boundaries)
    switch_steps = [round(s / dt) for s in schedule.starts_s[1:]] + [-1]
    values = list(schedule.values)
    v = values.pop(0)
    kc, dc, cie, eps = v.kc_n_per_m * r, v.dc_ns_per_m * r, v.cie_nms_per_rad, v.offset_rad
    next_switch = switch_steps.pop(0)

    n_steps = (n_samples - 1) * stride + 1
    replay_th: list[float] = []
    replay_om: list[float] = []
    if prescribed is not None:
        ts = np.arange(n_steps) * dt
        replay_th = np.interp(ts, prescribed.t_s, prescribed.theta_e_rad).tolist()
        replay_om = np.interp(ts, prescribed.t_s, prescribed.omega_e_rad_s).tolist()
    reset = pybullet.resetJointStatesMultiDof
    env_joints = [ENV_PINION, ENV_RACK]

    # the seven signals, one float64 column each, filled in place: the step's float objects are
    # freed at once instead of kept (a list of them costs four times the memory, and its growth
    # costs every step)
    columns = [array("d", [0.0]) * n_samples for _ in range(7)]
    c_thr, c_wr, c_the, c_we, c_force, c_tau, c_damping = columns

    get_state, get_states = pybullet.getJointState, pybullet.getJointStates
    command, step = pybullet.setJointMotorControlArray, pybullet.stepSimulation
    torque, pinions, controlled = pybullet.TORQUE_CONTROL, list(_PINIONS), list(_CONTROLLED)
    unused, unused2 = _UNUSED, _UNUSED[:2]
    sin, cos, exp = math.sin, math.cos, math.exp
    theta0 = 0.0
    touching = False
    sample = 0
    countdown = 0
    replay = prescribed is not None
    # velocity at t_n from Bullet's half-step velocity (see "Integration" in the module docstring)
    kick_r, kick_e = 0.5 * dt / params.Jr_kgm2, (0.0 if replay else 0.5 * dt / params.Je_kgm2)
    net_r = net_e = 0.0

    # actuator terms (off: each is one flag test per step)
    fr_r, fr_e = MotorFriction.of(params, "robot"), MotorFriction.of(params, "environment")
    fric_r, fric_e = fr_r.is_on, fr_e.is_on and not replay
    friction_r = FixedStepFriction(fr_r, h_over_j=dt / params.Jr_kgm2, dt_s=dt,
                                   omega0_rad_s=start[1])
    friction_e = FixedStepFriction(fr_e, h_over_j=dt / params.Je_kgm2, dt_s=dt,
                                   omega0_rad_s=start[3])
    step_r, step_e = friction_r.step, friction_e.step
    loop = ControllerLoop.of(params)
    sampled, limit = loop.sampled, loop.torque_limit_nm
    limited = limit is not None and not sampled  # a sampled loop clips its own commands
    actuated_r = fric_r or sampled
    held = HeldCommand(loop, kr, profile)
    per_tick = 0 if loop.period_s is None else steps_per_period(loop.period_s, dt, what="twin")
    next_tick = 0
    u_now = u_prev = jump = 0.0
    for i in range(n_steps):
        if i == next_switch:
            v = values.pop(0)
            kc, dc, cie, eps = (v.kc_n_per_m * r, v.dc_ns_per_m * r, v.cie_nms_per_rad,
                                v.offset_rad)
            next_switch = switch_steps.pop(0)
        if replay:  # the plate is where it was just put: only the robot is read
            the, ve_half = replay_th[i], replay_om[i]
            reset(body, env_joints, [[the], [r * the]], [[ve_half], [r * ve_half]], client)
            thr, vr_half, _, _ = get_state(body, ROBOT_PINION, client)
        else:
            (thr, vr_half, _, _), (the, ve_half, _, _) = get_states(body, pinions, client)
        wr = vr_half + kick_r * net_r
        we = ve_half + kick_e * net_e
        gap = thr - the + eps
        force = 0.0
        if gap > 0.0:
            if not touching:
                touching = True
                theta0 = thr
            force = kc * gap + dc * (wr - we)
            if force < 0.0:
                force = 0.0
        else:
            touching = False
        if sampled:
            if i == next_tick:
                next_tick += per_tick
                u_now, c = held.tick(thr, wr, theta0)
                if i == 0:
                    u_prev = u_now
            # the held command jumps at t_n: the step's impulse takes half of each side
            jump = 0.5 * (u_prev - u_now)
            u_prev = tau_r = u_now
        else:
            swing = thr - theta0
            if swing < 0.0:
                swing = -swing
            c = c0 + span * (1.0 - exp(-eta * swing))
            tau_r = -kr * thr - c * wr
            if limited:
                tau_r = loop.clip(tau_r)
        phase = w_dt * i
        target_w = amp * w * cos(phase)
        tau_e = ke * (l0 + amp * sin(phase) - the) + ce * (target_w - we) + cff * target_w
        drive_r = tau_r - cir * wr
        drive_e = tau_e - cie * we
        net_r = drive_r - r * force
        net_e = drive_e + r * force
        if actuated_r:
            if fric_r:
                if i == 0:  # the staggered start, with the continuous model's friction
                    tf, stuck, vr_half = friction_r.first(wr, net_r, kick_r)
                else:
                    tf, stuck = step_r(vr_half, net_r + jump, wr)
                drive_r -= tf
                net_r = 0.0 if stuck else net_r - tf
            drive_r += jump
        if fric_e:
            if i == 0:
                tf, stuck, ve_half = friction_e.first(we, net_e, kick_e)
            else:
                tf, stuck = step_e(ve_half, net_e, we)
            drive_e -= tf
            net_e = 0.0 if stuck else net_e - tf
        if countdown == 0:
            c_thr[sample], c_wr[sample], c_the[sample], c_we[sample] = thr, wr, the, we
            c_force[sample], c_tau[sample], c_damping[sample] = force, tau_r, c
            if i == 0:  # start Bullet's staggered velocity half a step early
                set_state(rig, r, thr, vr_half if fric_r else wr - kick_r * net_r,
                          the, ve_half if fric_e else we - kick_e * net_e)
            if frame_every and sample % frame_every == 0 and on_frame is not None:
                on_frame(i * dt, render_frame(rig, width=frame_size[0], height=frame_size[1]))
            sample += 1
            countdown = stride
        countdown -= 1
        if force:  # else the racks get no force: Bullet clears every joint's torque each step
            command(body, controlled, torque, unused, unused, [drive_r, -force, drive_e, force],
                    unused, unused, client)
        else:
            command(body, pinions, torque, unused2, unused2, [drive_r, drive_e], unused2, unused2,
                    client)
        step(client)
    return [np.frombuffer(column, dtype=np.float64) for column in columns]


simulate_twin = PyBulletTwin()
"""The twin at its default time step, as a ``Simulator``."""
