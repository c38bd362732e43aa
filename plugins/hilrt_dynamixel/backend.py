"""The ``dynamixel`` backend: two Manipulator-H arms on Dynamixel PRO buses, on the wall clock.

One episode::

    await backend.prepare(plan)      # connect (first time), torque on, move both arms to the start pose
    await Runtime(backend.arms, backend.clock, cfg.runtime).execute(plan)
    trail = await backend.finish()   # no ball tracker yet: an empty trail (logged once)

Each side either opens a serial ``port`` or, with ``emulate: true``, starts a
:class:`~hilrt_dynamixel.emulator.ServoBusEmulator` on a pseudo-terminal and opens that, so the whole stack
(driver, wall-clock runtime) runs as it would on the robot.

``prepare`` is the seed's pick-from-stand step simplified: a straight line in joint space from the present
pose to the plan's start, at ``prepare_speed`` rad/s for the joint that moves furthest, one exchange per
250 Hz tick, then a wait until every joint is within ``prepare_tolerance``.
"""

from __future__ import annotations

import asyncio
import logging
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hilrt.config import ConfigError, ExperimentConfig
from hilrt.dropped import logged
from hilrt.learn.operator import Operator
from hilrt.motion import robot_model as rm
from hilrt.plugins import NotBuiltError
from hilrt.runtime import WallClock
from hilrt.runtime.closing import Closes
from hilrt.types import SIDES, BallTrail, Fault, Perturbation, WaypointPlan
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.arm import DynamixelArm
from hilrt_dynamixel.calibration import Calibration, home_check
from hilrt_dynamixel.cycle import PickError, PickFailed, PickResult, ball_held, check_stand, pick_with_retries
from hilrt_dynamixel.driver import DynamixelBus
from hilrt_dynamixel.emulator import ServoBusEmulator
from hilrt_dynamixel.estop_guard import MotionStopped, guarded
from hilrt_dynamixel.faults import parse_faults
from hilrt_dynamixel.flight import FlightCapture, flight_failure
from hilrt_dynamixel.hand import HandGuided, HandPlayback, HandTrajectory, load_hand_trajectory
from hilrt_dynamixel.servo_model import ModelFactory, first_order_factory
from hilrt_dynamixel.trial import trial_swing
from hilrt_dynamixel.twin import TwinProcess, move_through

log = logging.getLogger("hilrt.dynamixel")
ESTOP_KEYS = ("space", "e")
"""Terminal keys that e-stop the robot (the operator's prompts say "space e-stops")."""


class PrepareError(RuntimeError):
    """A fault while moving to the start pose; ``fault_kind`` is the first fault's kind (``bus_timeout``,
    ``hardware_error``, …) so the rollout is a failed rollout naming it."""

    def __init__(self, message: str, fault_kind: str = "prepare") -> None:
        super().__init__(message)
        self.fault_kind = fault_kind


class OperatorStop(RuntimeError):
    """The operator chose to stop (answered 's' to a prompt that cannot be skipped)."""


class SideOptions(BaseModel):
    """One arm's bus (a serial ``port``, or ``emulate: true`` for an emulator on a pty) and its calibration."""

    model_config = ConfigDict(extra="forbid")
    port: str | None = None
    emulate: bool = False
    faults: list[str] = Field(
        default_factory=list,
        description="faults of the emulated bus (hilrt_dynamixel.faults): drop:P crc:P short:P late:ID:MS "
        "silent:ID hwerror:ID:BIT noise:BYTES_PER_S, each optionally @SECONDS after start",
    )

    @field_validator("faults")
    @classmethod
    def _faults(cls, v: list[str]) -> list[str]:
        parse_faults(v)  # FaultSpecError is a ValueError: pydantic reports it with the key's path
        return v

    @model_validator(mode="after")
    def _faults_need_emulator(self) -> SideOptions:
        if self.faults and not self.emulate:
            raise ValueError(
                "faults are injected by the emulator: set emulate: true (a real bus has its own)"
            )
        return self

    directions: list[int] = Field(
        default_factory=lambda: [1] * rm.N_JOINTS,
        description="per joint 1 or -1: servo angle = direction · model angle + offset",
    )
    offsets: list[float] = Field(
        default_factory=lambda: [0.0] * rm.N_JOINTS,
        description="per joint, rad: the servo angle at model zero",
    )
    home: list[float] | None = Field(
        None,
        description="model-frame pose (rad, joint1..6) the arm rests in before a run; `--dry-run` checks "
        "the present pose against it; default: backend.home (left) mirrored for the right arm",
    )

    @field_validator("directions")
    @classmethod
    def _directions(cls, v: list[int]) -> list[int]:
        if len(v) != rm.N_JOINTS or any(d not in (1, -1) for d in v):
            raise ValueError(f"directions: {rm.N_JOINTS} values, each 1 or -1")
        return v

    @field_validator("offsets", "home")
    @classmethod
    def _six(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and len(v) != rm.N_JOINTS:
            raise ValueError(f"{rm.N_JOINTS} values (joint1..6), rad")
        return v

    def calibration(self) -> Calibration:
        return Calibration.of(self.directions, self.offsets)


class DynamixelOptions(BaseModel):
    """Options of ``backend: {name: dynamixel, …}``."""

    model_config = ConfigDict(extra="forbid")
    left: SideOptions = Field(default_factory=lambda: SideOptions(port="/dev/ttyUSB0"))
    right: SideOptions = Field(default_factory=lambda: SideOptions(port="/dev/ttyUSB1"))
    baud: int = Field(3_000_000, description="bus bit rate (one of the servos' rates; emulators run at it)")
    ids: list[int] = Field(default_factory=lambda: [1, 2, 3, 4, 5, 6], description="ids of joints 1..6")
    return_delay: int = Field(0, ge=0, le=254, description="Return Delay Time to program, 2 µs units")
    timeout: float = Field(0.01, gt=0.0, le=1.0, description="wait for the replies of one request, s")
    retries: int = Field(1, ge=0, le=5, description="extra attempts after a timeout or a bad CRC")
    home: list[float] = Field(
        default_factory=lambda: [0.0] * rm.N_JOINTS,
        description="left arm's rest pose, rad (mirrored for the right unless backend.right.home is set)",
    )
    home_tolerance: float = Field(0.1, gt=0.0, description="rad: `--dry-run` flags joints further from home")
    write_limits: bool = Field(
        True, description="program Velocity Limit and Min/Max Position Limit from the robot model at connect"
    )
    first_throw_speed: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="time scale of the first throw (0.5: at half speed, a trial swing that is not told to the "
        "optimiser as a throw); 1: no trial swing",
    )
    prepare_speed: float = Field(0.5, gt=0.0, le=2.0, description="rad/s of the move to the start pose")
    prepare_tolerance: float = Field(0.02, gt=0.0, description="rad: start pose reached")
    prepare_timeout: float = Field(3.0, gt=0.0, description="s allowed beyond the move's nominal time")
    emulator_tau: float = Field(0.02, gt=0.0, description="emulated servo time constant, s")
    emulator_hand: Path | None = Field(
        None,
        description="a demonstration file the emulated arms are moved along 'by hand' while limp (after "
        "limp(): kinesthetic teaching on the emulator, hilrt_dynamixel.hand); relative to the cwd",
    )
    emulator_hand_delay: float = Field(
        4.0,
        ge=0.0,
        description="s from limp() to the hand's first motion (after the recorder's 3 s countdown)",
    )
    prompts: bool | None = Field(
        None,
        description="ask the operator before the first motion and at each step that needs a person (terminal "
        "and bus, hilrt.learn.operator); default: on for real ports and the twin",
    )
    assume_yes: bool = Field(False, description="answer every operator prompt 'enter' (hilrt run --yes)")
    without_ball: bool = Field(
        False,
        description="allow real servos with no ball tracking (driver and timing checks; rewards measure nothing)",
    )
    emulator_process: bool = Field(
        False, description="run each emulator in its own process (no GIL shared with the control loop)"
    )
    twin: bool = Field(
        False,
        description="digital twin: both buses are an emulator in physics mode (PyBullet robot, ball, stand, "
        "hoop) in its own process; left/right are ignored (docs/twin.md)",
    )
    physics: dict[str, Any] = Field(
        default_factory=dict, description="twin: options of the simulated world (pybullet backend's fields)"
    )
    stand: tuple[float, float, float] | None = Field(
        None,
        description="ball centre on its stand, robot frame, m (default: hilrt.motion.pick.default_stand); checked "
        "against the arms' reach and the pick's collisions when the backend starts",
    )
    gui: bool = Field(False, description="twin: open PyBullet's window on the twin (needs a display)")
    flight_timeout: float = Field(
        3.0, gt=0.0, le=30.0, description="s after the plan ends to watch the ball's flight with the camera"
    )
    pick: bool | None = Field(
        None,
        description="pick the ball from its stand before each throw (seed §4.3); default: on for the twin and "
        "real ports, off for the plain emulator (no ball)",
    )
    pick_retries: int = Field(
        2, ge=0, le=10, description="pick attempts after a failed one before the operator is asked"
    )
    pick_settle: float = Field(0.3, ge=0.0, le=5.0, description="s held after the lift before the check")
    pick_speed: float = Field(
        1.5,
        gt=0.0,
        le=3.0,
        description="twin: peak joint speed of the pick's empty moves (half with the ball), rad/s",
    )

    @field_validator("physics")
    @classmethod
    def _physics(cls, v: dict[str, Any]) -> dict[str, Any]:
        # The twin's process builds the simulated world from these; a wrong key or value is named here, at
        # validate time, rather than when that process starts (it would fail there with no config path).
        from pydantic import ValidationError

        from hilrt_pybullet.options import PyBulletOptions

        try:
            PyBulletOptions(**v)
        except ValidationError as e:
            err = e.errors()[0]
            where = ".".join(str(x) for x in err["loc"])
            raise ValueError(f"{where}: {err['msg']}") from None
        return v

    @field_validator("baud")
    @classmethod
    def _baud(cls, v: int) -> int:
        if v not in ct.BAUD_RATES.values():
            rates = ", ".join(str(r) for r in ct.BAUD_RATES.values())
            raise ValueError(f"{v} bps is not a Dynamixel PRO rate; use one of {rates}")
        return v

    @field_validator("home")
    @classmethod
    def _home(cls, v: list[float]) -> list[float]:
        if len(v) != rm.N_JOINTS:
            raise ValueError(f"{rm.N_JOINTS} values (joint1..6), rad")
        return v

    def home_pose(self, side: str) -> np.ndarray:
        """The model-frame rest pose of one arm, shape (6,)."""
        own = getattr(self, side).home
        if own is not None:
            return np.asarray(own, dtype=float)
        left = np.asarray(self.home, dtype=float)
        return left if side == "left" else rm.mirror(left)

    @field_validator("ids")
    @classmethod
    def _ids(cls, v: list[int]) -> list[int]:
        if len(v) != rm.N_JOINTS or len(set(v)) != len(v) or not all(0 <= i <= 252 for i in v):
            raise ValueError(f"ids: {rm.N_JOINTS} distinct ids in 0..252, one per joint")
        return v


class DynamixelBackend(Closes):
    """The dual-arm robot on two Dynamixel buses (see the module docstring).

    Attributes:
        emulators: side → emulator, for sides with ``emulate: true`` (tests inject faults through them).
        buses: side → :class:`~hilrt_dynamixel.driver.DynamixelBus`.
    """

    name = "dynamixel"
    realtime = True

    def __init__(self, options: DynamixelOptions, experiment: ExperimentConfig, seed: int = 0) -> None:
        self.options = options
        self.experiment = experiment
        self.clock = WallClock.from_config(experiment.runtime)
        self.period = 1.0 / experiment.runtime.rate_hz
        real = [] if options.twin else [side for side in SIDES if not getattr(options, side).emulate]
        if real and not options.without_ball and experiment.sensors.camera is None:
            # Moving the real robot through a whole experiment whose rewards measure nothing would waste the
            # hardware and report a run that learnt from no data.
            raise NotBuiltError(
                "the real-robot task needs the ball's trail from a camera (sensors.camera, sensors.tracker), and "
                "none is configured to feed the camera into the tracker (real ports: "
                + ", ".join(f"{s} {getattr(options, s).port}" for s in real)
                + "). To exercise the servos and the control loop without a ball, set backend.without_ball: true; "
                "configs/hil_loop.yaml runs the same experiment on emulated servos, configs/hil_hoop.yaml on the twin."
            )
        self.emulators: dict[str, ServoBusEmulator] = {}
        self.hands: dict[str, list[HandGuided]] = {}
        self._hand_paths: dict[str, list[HandTrajectory]] | None = None
        self.emulator_procs: list[subprocess.Popen[str]] = []
        self.buses: dict[str, DynamixelBus] = {}
        self.arms: dict[str, DynamixelArm] = {}  # type: ignore[assignment]
        if options.stand is not None:
            problems = check_stand(np.asarray(options.stand, dtype=float), experiment.robot)
            if problems:
                raise ConfigError(f"backend.stand: {problems[0]}")
        self.pick_enabled = options.pick if options.pick is not None else bool(options.twin or real)
        self.twin: TwinProcess | None = None
        if options.twin:
            self.twin = TwinProcess(experiment, gui=options.gui, return_delay=250, baud=options.baud)
            if options.emulator_hand is not None:
                self._set_twin_hand(options.emulator_hand, options.emulator_hand_delay)
        for side in SIDES:
            so: SideOptions = getattr(options, side)
            if self.twin is not None:
                port = self.twin.paths[side]
            elif so.emulate and options.emulator_process:
                port = self._spawn_emulator(so.faults)
            elif so.emulate:
                # The emulated arm rests at home with servos mounted as the model says (identity
                # calibration): a config whose directions/offsets disagree reads a pose away from home.
                emu = ServoBusEmulator(
                    options.ids,
                    positions=options.home_pose(side),
                    tau=options.emulator_tau,
                    return_delay=250,
                    baud=options.baud,
                    faults=so.faults,
                    seed=seed,
                    model_factory=self._hand_factory(side),
                ).start()
                self.emulators[side] = emu
                port = emu.path
            elif so.port:
                port = so.port
            else:
                raise ValueError(f"backend.{side}: set port or emulate: true")
            bus = DynamixelBus(port, options.baud, options.timeout, options.retries)
            self.buses[side] = bus
            self.arms[side] = DynamixelArm(
                side,
                bus,
                options.ids,
                self.clock,
                options.return_delay,
                calibration=so.calibration(),
                write_limits=options.write_limits,
            )
        self._warned_no_tracker = False
        self.camera: Any = None
        self.tracker: Any = None
        self._flight: FlightCapture | None = None
        self._failure: Fault | None = None
        self._perturbation: Perturbation | None = None
        self._rng = np.random.default_rng(seed)
        if experiment.sensors.camera is not None:
            self._open_camera()
        self.prompts = options.prompts if options.prompts is not None else bool(real)
        # The twin stands in for the robot: the same prompts (answered by a person, the bus or --yes).
        self.prompts = options.prompts if options.prompts is not None else bool(real or options.twin)
        self.real_ports = bool(real)
        self._operator: Operator | None = None
        self._estop_keys: list[Callable[[], object]] = []
        self._estop: Any = None
        self._operator_bus: Any = None
        self._first_motion_confirmed = False
        self._trial_done = False
        self.pick_log: list[PickResult] = []
        self.trial_duration: float | None = None
        self._connected_loop: asyncio.AbstractEventLoop | None = None

    def _open_camera(self) -> None:
        """The configured camera (``sensors.camera``; ``twin_rgbd`` renders this backend's twin; on the twin any
        other camera, e.g. the robot's ``kinect_v2``, is replaced by ``twin_rgbd``) and tracker
        (``sensors.tracker``, default ``hsv``), through the plugin manager."""
        from hilrt.plugins import PluginManager

        pm = PluginManager.default()
        cam = self.experiment.sensors.camera
        trk = self.experiment.sensors.tracker
        assert cam is not None
        name, options = cam.name, cam.options
        if self.twin is not None and name != "twin_rgbd":
            # The twin stands in for the robot and its Kinect: the robot's camera is the twin's rendered one.
            log.info("twin: sensors.camera %r is the twin's rendered camera (twin_rgbd, default pose)", name)
            name, options = "twin_rgbd", {}
        try:
            self.camera = pm.create("camera", name, options, experiment=self.experiment, backend=self)
            name, opts = (trk.name, trk.options) if trk is not None else ("hsv", {})
            self.tracker = pm.create("tracker", name, opts, experiment=self.experiment)
        except Exception:
            self.close()
            raise

    # -- perturbations (the twin models what varies between real throws) ---------------------------------
    def reseed(self, seed: int) -> None:
        """Seed the next rollout's random draws (camera noise)."""
        self._rng = np.random.default_rng(seed)

    def perturb(self, perturbation: Perturbation | None) -> None:
        """Vary the next rollout (None: as configured). On the twin: the ball's place in the cradles at the
        start, the servos' position gain, bus latency (every reply of both buses that much later), the ball's
        contact stiffness, damping and friction; on any camera: noise on every observed ball position."""
        self._perturbation = perturbation
        if self.twin is not None:
            f = perturbation or Perturbation()
            self.twin.control.call(
                "perturb",
                kp_scale=f.servo_gain,
                reply_delay=f.latency,
                contact=[f.contact_stiffness, f.contact_damping, f.friction],
            )

    def perturb_ignored(self, cfg: object) -> list[str]:
        """The ``perturb:`` keys this backend does not model (real servos: everything but camera noise; the
        twin: missed ticks, which its wall clock makes itself)."""
        keys = (
            ("missed_ticks",)
            if self.twin is not None
            else ("ball_offset", "servo_gain", "latency", "contact", "missed_ticks")
        )
        return [k for k in keys if getattr(cfg, k, 0.0)]

    def rollout_failure(self) -> Fault | None:
        """Why the last rollout gave no throw to score (the camera saw no flight), once; None otherwise."""
        f, self._failure = self._failure, None
        return f

    async def _start_capture(self, plan: WaypointPlan) -> None:
        from hilrt.motion.kinematics import hold_point

        await self._stop_capture()
        self._failure = None
        self.throw_t0 = self.clock.now()
        if self.camera is None:
            self._flight = None
            return
        noise = self._perturbation.camera_noise if self._perturbation is not None else 0.0
        fps = float(getattr(getattr(self.camera, "options", None), "fps", 30.0))
        self._flight = FlightCapture(self.camera, self.tracker, self.clock, fps, noise=noise, rng=self._rng)
        self._start_xyz = hold_point(
            np.asarray(plan.start("left"), float),
            np.asarray(plan.start("right"), float),
            self.experiment.robot,
        )
        self._flight.start()
        self.throw_t0 = self.clock.now()

    async def _stop_capture(self) -> None:
        """End a capture an earlier rollout left running (its execution failed before ``finish``)."""
        flight, self._flight = self._flight, None
        if flight is not None:
            await flight.stop()

    def _hand_factory(self, side: str) -> ModelFactory | None:
        """Emulated servos a hand can move while limp (``emulator_hand``), else the default models."""
        if self.options.emulator_hand is None:
            return None
        if self._hand_paths is None:
            self._hand_paths = load_hand_trajectory(
                self.options.emulator_hand, self.options.emulator_hand_delay
            )
        base = first_order_factory(self.options.emulator_tau)
        ids = list(self.options.ids)
        models = self.hands.setdefault(side, [])

        def make(servo_id: int, info: ct.ModelInfo, q0: float) -> HandGuided:
            m = HandGuided(base(servo_id, info, q0))
            m.hand = self._hand_paths[side][ids.index(servo_id)]  # type: ignore[index]
            models.append(m)
            return m

        return make

    def _set_twin_hand(self, path: Path, delay: float) -> None:
        """The twin's limp joints will be moved along a demonstration file (:class:`HandPlayback`), from
        :meth:`limp` on: the physics moves the arms, the servos report the simulated joints."""
        try:
            hand = HandPlayback.from_demonstration(path, delay)
            self.twin.control.call(  # type: ignore[union-attr]
                "hand", t=hand.t.tolist(), q=hand.q.tolist(), delay=hand.delay
            )
        except Exception:
            self.close()
            raise

    async def limp(self) -> None:
        """Torque off on both arms (a person holds them: kinesthetic teaching); with ``emulator_hand`` the hand
        starts moving them (the plain emulator's :class:`HandGuided` servos, or the twin's physics)."""
        await self.connect()
        if self.twin is not None and self.options.emulator_hand is not None:
            # What people do before teaching: the ball off and the stand out of the arms' way.
            self.twin.control.call("place_ball", xyz=[0.0, 1.5, 0.13])
            self.twin.control.call("stand", collide=False)
        for a in self.arms.values():
            await a.disable()
        await asyncio.sleep(0.05)  # the broadcast torque-off has no reply: let it land before the hand starts
        t = time.monotonic()
        for models in self.hands.values():
            for m in models:
                m.start(t)
        if self.twin is not None and self.options.emulator_hand is not None:
            self.twin.control.call("hand", start=t)  # CLOCK_MONOTONIC is the same in the twin's process

    def _spawn_emulator(self, faults: list[str]) -> str:
        o = self.options
        cmd = [sys.executable, "-m", "hilrt_dynamixel.emulator", "--ids", ",".join(map(str, o.ids))]
        cmd += ["--tau", str(o.emulator_tau), "--return-delay", "250", "--baud", str(o.baud)]
        for f in faults:
            cmd += ["--fault", f]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.emulator_procs.append(proc)
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        if not path.startswith("/dev/"):
            self.close()
            raise RuntimeError(f"the emulator process did not start (printed {path!r})")
        return path

    async def connect(self) -> None:
        """Open both buses on the running loop and identify the servos (again after a loop change)."""
        loop = asyncio.get_running_loop()
        if self._connected_loop is loop:
            return
        await asyncio.gather(*(a.connect() for a in self.arms.values()))
        self._connected_loop = loop

    async def preflight(self) -> list[tuple[bool, str]]:
        """``hilrt run --dry-run``: connect, read both arms and compare with home; moves nothing.

        Returns (ok, message) lines: the servos found, the limits programmed, and per joint further than
        ``home_tolerance`` from home, which joint, by how much, and whether a flipped direction explains it.
        """
        await self.connect()
        out: list[tuple[bool, str]] = []
        for side, arm in self.arms.items():
            state = await arm.exchange(None)
            faults = arm.faults()
            if faults:
                out.append((False, f"{side} arm: {faults[0].message}"))
                continue
            names = ", ".join(f"{i}:{m.name}" for i, m in zip(arm.ids, arm.models, strict=True))
            cal = arm.calibration
            out.append(
                (
                    True,
                    f"{side} arm on {arm.bus.port}: servos {names}; directions {cal.directions.astype(int).tolist()}, "
                    f"offsets {np.round(cal.offsets, 4).tolist()} rad"
                    + (
                        "; velocity and position limits programmed from the robot model"
                        if arm.write_limits
                        else ""
                    ),
                )
            )
            home = self.options.home_pose(side)
            errors = home_check(side, state.position, home, self.options.home_tolerance)
            for e in errors:
                out.append((False, e.message(cal)))
            if not errors:
                out.append(
                    (
                        True,
                        f"{side} arm at home within {self.options.home_tolerance} rad "
                        f"(largest error {float(np.max(np.abs(state.position - home))):.3f} rad)",
                    )
                )
        if self.pick_enabled:
            stand = self.stand_position()
            problems = check_stand(stand, self.experiment.robot)
            out += [(False, p) for p in problems] or [
                (True, f"stand at {np.round(stand, 3).tolist()} m: within reach, the pick is collision-free")
            ]
        return out

    def release(self) -> None:
        """Close the buses without commanding the servos (after a dry run: they stay as they were)."""
        for a in self.arms.values():
            a.bus._drop()
        self._stop_emulators()
        self.clock.close()

    # -- the operator -----------------------------------------------------------------------------------------
    @property
    def operator(self) -> Operator:
        """The operator (terminal + bus prompts), made on first use."""
        if self._operator is None:
            bus = None
            if self.experiment.bus.enabled and not self.options.assume_yes:
                try:
                    from hilrt.bus.session import BusSession

                    bus = self._operator_bus = BusSession.shared(self.experiment.bus, role="worker")
                except Exception as exc:  # the bus is never required: the terminal still asks
                    log.warning("operator: prompts only in the terminal (bus: %s)", exc)
            self._operator = Operator(self.experiment.robot.name, yes=self.options.assume_yes, bus=bus)
            for cb in self._estop_keys:
                for key in ESTOP_KEYS:
                    self._operator.on_key(key, cb)
        return self._operator

    def use_estop(self, latch: object) -> None:
        """The episode's e-stop latch (:class:`hilrt.runtime.EStop`): the backend's own motions (pick, start
        pose, trial swing) obey it like the runtime does (:mod:`hilrt_dynamixel.estop_guard`)."""
        self._estop = latch

    def _motion_arms(self) -> Mapping[str, Any]:
        """The arms for the backend's own motions: refusing to move once the e-stop is latched."""
        return guarded(self.arms, self._estop, self.experiment.runtime.on_estop)

    def on_estop_key(self, callback: Callable[[], object]) -> None:
        """Call ``callback`` (the episode's ``estop.trigger``) when space or ``e`` is pressed in the terminal.
        Whenever stdin is a terminal (real ports, the twin, emulated buses; with ``--yes`` too: it answers
        prompts, it does not take the keys away) the operator, the one keyboard reader, starts now, so the key
        works from the first motion on, prompt or not."""
        self._estop_keys.append(callback)
        if self._operator is not None:
            for key in ESTOP_KEYS:
                self._operator.on_key(key, callback)
        elif sys.stdin is not None and sys.stdin.isatty():
            _ = self.operator

    async def ask(self, text: str, choices: dict[str, str] | None = None) -> str:
        """Ask the operator (without blocking the event loop); the answer's key."""
        return (await asyncio.to_thread(self.operator.ask, text, choices)).key

    async def _confirm_first_motion(self) -> None:
        if self._first_motion_confirmed or not self.prompts:
            return
        key = await self.ask(
            f"the arms will move to the start pose at {self.options.prepare_speed} rad/s: support the arms, "
            "clear the workspace, press Enter",
            {"enter": "move", "s": "do not move (stop the run)"},
        )
        if key != "enter":
            raise OperatorStop("the operator declined the first motion")
        self._first_motion_confirmed = True

    async def _first_trial(self, plan: WaypointPlan) -> None:
        """Once per session, with ``first_throw_speed`` < 1: the first plan played slowly without the ball
        (:mod:`hilrt_dynamixel.trial`), after the operator's go."""
        speed = self.options.first_throw_speed
        if speed >= 1.0 or self._trial_done:
            return
        if self.prompts:
            key = await self.ask(
                f"trial swing: the first throw at {speed:.0%} speed, without the ball: take the ball off, move the "
                "stand out of the way (the start pose is where the stand is), press Enter; s skips the trial",
                {"enter": "swing", "s": "skip the trial"},
            )
            if key != "enter":
                self._trial_done = True
                return
        o = self.options
        start = {s: self.arms[s].limits.clip(np.asarray(plan.start(s), dtype=float)) for s in self.arms}
        if self.twin is not None:  # what the operator does on the robot: ball off, stand out of the way
            self.twin.control.call("place_ball", xyz=[0.0, 1.5, 0.13])
            self.twin.control.call("stand", collide=False)
        try:
            await move_through(
                self._motion_arms(),
                self.clock,
                [start],
                o.prepare_speed,
                self.period,
                o.prepare_tolerance,
                o.prepare_timeout,
            )
            took = await trial_swing(self._motion_arms(), self.clock, plan, speed, self.period)
        except RuntimeError as exc:
            raise PrepareError(f"trial swing: {exc}", "trial_swing") from None
        self._trial_done = True
        self.trial_duration = took
        log.info("trial swing at %.0f%% speed done in %.2f s", 100 * speed, took)

    async def prepare(self, plan: WaypointPlan) -> None:
        """Torque on and move both arms in a straight joint-space line to ``plan``'s start pose."""
        for s in SIDES:
            if tuple(plan.joint_names[s]) != rm.joint_names(s):
                raise ValueError(
                    f"plan joints for {s} are {plan.joint_names[s]}, expected {rm.joint_names(s)}"
                )
        if self._estop is not None and self._estop.triggered:  # nothing moves while the e-stop is latched
            raise MotionStopped(f"e-stop latched: {self._estop.reason}")
        await self.connect()
        await self._stop_capture()
        await self._confirm_first_motion()
        arms = self._motion_arms()
        for a in arms.values():
            a.check_hardware()  # a servo in hardware error is not retried (a failed rollout, kind hardware_error)
        for a in arms.values():
            if not a.enabled:
                await a.enable()
        faults = [f for a in arms.values() for f in a.faults()]
        if faults:
            raise PrepareError(f"prepare: {faults[0].message}", faults[0].kind)
        await self._first_trial(plan)
        if self.pick_enabled:
            await self.reset()
            o = self.options
            start = {s: np.asarray(plan.start(s), dtype=float) for s in SIDES}
            try:
                await move_through(
                    arms,
                    self.clock,
                    [start],
                    o.prepare_speed,
                    self.period,
                    o.prepare_tolerance,
                    o.prepare_timeout,
                )
                if self.twin is not None:
                    off = self._perturbation.ball_offset if self._perturbation is not None else None
                    if off is not None and np.any(np.asarray(off, float) != 0.0):
                        # The ball_offset perturbation: the ball at the cradles' seat plus the offset, as the
                        # simulation spawns it (the twin's only teleport of a held ball; the pick seats it).
                        self.twin.control.call(
                            "seat", max_offset=10.0, offset=np.asarray(off, float).tolist()
                        )
                    await self._hold_for(0.2)  # the squeeze settles (the simulation's settle_time)
            except RuntimeError as exc:
                raise PrepareError(f"prepare: {exc}", "start_pose") from None
            await self._start_capture(plan)
            return
        states = await asyncio.gather(*(a.exchange(None) for a in arms.values()))
        q0 = {s: st.position for s, st in zip(arms, states, strict=True)}
        q1 = {s: arms[s].limits.clip(np.asarray(plan.start(s), dtype=float)) for s in arms}
        dist = max(float(np.max(np.abs(q1[s] - q0[s]))) for s in arms)
        duration = dist / self.options.prepare_speed
        clock = self.clock
        t0 = clock.now()
        deadline = t0
        while True:
            deadline += self.period
            await clock.sleep_until(deadline)
            a = min(1.0, (clock.now() - t0) / duration) if duration > 0 else 1.0
            targets = {s: q0[s] + a * (q1[s] - q0[s]) for s in arms}
            states = await asyncio.gather(*(arms[s].exchange(targets[s]) for s in arms))
            faults = [f for arm in arms.values() for f in arm.faults()]
            if faults:
                for arm in arms.values():
                    await arm.hold()
                raise PrepareError(f"prepare: {faults[0].message}", faults[0].kind)
            err = max(float(np.max(np.abs(st.position - q1[s]))) for s, st in zip(arms, states, strict=True))
            if a >= 1.0 and err <= self.options.prepare_tolerance:
                await self._start_capture(plan)
                return
            if clock.now() - t0 > duration + self.options.prepare_timeout:
                for arm in arms.values():
                    await arm.hold()
                raise PrepareError(f"prepare: start pose not reached (error {err:.3f} rad)", "start_pose")

    async def _hold_for(self, seconds: float) -> None:
        """Keep exchanging (goals = last targets) for ``seconds`` on the wall clock."""
        t_end = self.clock.now() + seconds
        while self.clock.now() < t_end:
            await asyncio.gather(*(a.exchange(None) for a in self.arms.values()))
            await asyncio.sleep(self.period)

    # -- the pick (seed §4.3): twin's motion, checks/retries/operator of hilrt_dynamixel.cycle ----------------
    def stand_position(self) -> np.ndarray:
        """The ball's centre on its stand, robot frame (m): ``backend.stand``, the twin's, or the default."""
        if self.twin is not None:
            return np.asarray(self.twin.control.call("status")["stand"], dtype=float)
        if self.options.stand is not None:
            return np.asarray(self.options.stand, dtype=float)
        from hilrt.motion.pick import default_stand

        return default_stand(self.experiment)

    async def reset(self) -> None:
        """The ball on its stand and picked: attempts of :meth:`_pick_attempt`, each checked by
        :meth:`_check_held`, retried ``pick_retries`` times, then the operator decides
        (:func:`hilrt_dynamixel.cycle.pick_with_retries`; :class:`~hilrt_dynamixel.cycle.PickFailed` when the
        rollout is skipped). Ends with the ball lifted between the grippers."""
        await self.connect()
        for a in self.arms.values():
            if not a.enabled:
                await a.enable()
        result = await pick_with_retries(
            self._pick_attempt, self._check_held, self._open_cradles, self.ask, self.options.pick_retries
        )
        self.pick_log.append(result)

    def _pick_sequence(self, start: np.ndarray | None = None) -> list:
        from hilrt.motion.pick import pick_sequence

        return pick_sequence(self.stand_position(), self.experiment.robot, start=start)

    async def _move(self, poses: list, speed: float) -> None:
        o = self.options
        await move_through(
            self._motion_arms(),
            self.clock,
            [{"left": p.left, "right": p.right} for p in poses],
            speed,
            self.period,
            o.prepare_tolerance,
            o.prepare_timeout,
        )

    async def _pick_attempt(self, attempt: int) -> None:
        """One pick: cradles open beside the stand, the ball put on it (the twin does it; on the robot a person,
        asked), around the ball, squeeze, lift. Raises :class:`~hilrt_dynamixel.cycle.PickError`."""
        now = await self.arms["left"].exchange(None)
        seq = self._pick_sequence(start=now.position)
        k = next(i for i, p in enumerate(seq) if p.name == "above") + 1
        o = self.options
        try:
            await self._move(seq[:k], o.pick_speed)  # cradles open and out of the way
            if self.prompts:
                key = await self.ask(
                    "put the ball on the stand, press Enter; s skips this rollout; space e-stops",
                    {"enter": "ball is on the stand", "s": "skip this rollout", "space": "e-stop"},
                )
                if key != "enter":
                    raise PickFailed(
                        "e-stop by the operator" if key == "space" else "the operator skipped this rollout",
                        "estop" if key == "space" else "failed_pick",
                    )
            if self.twin is not None:
                # The ball goes back on its stand only now: a person at the robot does it while the arms wait.
                self.twin.control.call("place_ball")
                await asyncio.sleep(0.2)
            t = next(i for i, p in enumerate(seq) if p.name == "touch") + 1
            await self._move(seq[k:t], 0.5 * o.pick_speed)  # around the ball, at half speed
            if self.twin is not None:
                # The stand leaves the scene before the squeeze (physics.PhysicsTwin.stand_collides says why):
                # the ball drops the last millimetres into the cradles and the squeeze seats it.
                self.twin.control.call("stand", collide=False)
            await self._move(seq[t:], 0.5 * o.pick_speed)  # squeeze and lift
        except PickFailed:
            raise
        except RuntimeError as exc:
            faults = [f for a in self.arms.values() for f in a.faults()]
            if faults or "no valid reply" in str(exc):
                # The bus or a servo failed, not the pick: a failed rollout of that kind, not a pick retry.
                kind = faults[0].kind if faults else "bus_timeout"
                raise PrepareError(f"pick: {exc}", kind) from None
            raise PickError(f"pick motion: {exc}") from None

    def observe_ball(self) -> np.ndarray | None:
        """Where the ball is now (robot frame, m), or None when nobody can see it. The tracker is not wired into
        this backend yet; on the twin its simulated ball stands in for it (the pick check's only use)."""
        if self.twin is None:
            return None
        truth = self.twin.control.call("truth", since=time.monotonic() - 0.2)
        return np.asarray(truth["xyz"][-1], dtype=float) if truth["xyz"] else None

    async def _check_held(self) -> tuple[bool | None, str]:
        """After the lift: is the ball between the grippers (:func:`hilrt_dynamixel.cycle.ball_held`)?"""
        from hilrt.motion.pick import LIFT

        await asyncio.sleep(self.options.pick_settle)  # a ball that slips does so in the first moments
        states = {s: await self.arms[s].exchange(None) for s in SIDES}
        return ball_held(
            self.observe_ball(),
            states["left"].position,
            states["right"].position,
            self.experiment.robot,
            self.stand_position(),
            LIFT,
        )

    async def _open_cradles(self) -> None:
        """After a failed attempt: the cradles open beside the stand (the ball, if still there, stays)."""
        seq = self._pick_sequence()
        opened = [p for p in seq if p.name in ("open", "above")]
        try:
            await self._move(opened, 0.5 * self.options.pick_speed)
        except RuntimeError as exc:
            raise PrepareError(
                f"pick: cannot open the cradles after a failed attempt: {exc}", "pick"
            ) from None

    async def finish(self) -> BallTrail:
        """The arms hold; the camera follows the ball until it lands, leaves the view or ``flight_timeout``
        passes; its observations become the trail (tracker → trail). A flight the camera did not see makes the
        rollout a failed one (:meth:`rollout_failure`). Without a camera: an empty trail (logged once)."""
        for a in self.arms.values():
            await a.hold()
        flight, self._flight = self._flight, None
        if flight is None:
            if not self._warned_no_tracker:
                log.warning(
                    "dynamixel backend: no camera is configured (sensors.camera); finish() returns an empty "
                    "trail, so rewards reflect no throw"
                )
                self._warned_no_tracker = True
            return BallTrail(t=np.zeros(0), xyz=np.zeros((0, 3)))
        try:
            await flight.watch(
                self.clock.now(),
                self._start_xyz,
                self.experiment.task.ball.radius,
                self.options.flight_timeout,
            )
        finally:
            self.capture_stats = await flight.stop()
        self.observations = flight.observations
        self._failure = flight_failure(flight.observations, self._start_xyz, self.throw_t0)
        return flight.trail()

    def close(self) -> None:
        if self.camera is not None:
            with logged(log, "dynamixel: closing the camera"):
                self.camera.close()
            self.camera = None
        if self._operator is not None:
            self._operator.close()
            self._operator = None
        if self._operator_bus is not None:
            with logged(log, "dynamixel: closing the operator's bus session"):
                self._operator_bus.close()
            self._operator_bus = None
        self._close_arms()

    def _close_arms(self) -> None:
        """Arms per ``runtime.on_shutdown`` (hold or torque off), buses closed, emulators stopped."""
        torque_off = self.experiment.runtime.on_shutdown == "torque_off"
        for a in self.arms.values():
            if a.bus.opened:
                try:
                    if torque_off:
                        a.bus.send_now(pr.write(pr.BROADCAST, ct.TORQUE_ENABLE[0], b"\x00"))
                    elif a.last is not None:
                        goals = {
                            i: p.to_bytes(4, "little", signed=True)
                            for i, p in a.to_pulses(a.last.position).items()
                        }
                        a.bus.send_now(pr.sync_write(ct.GOAL_POSITION[0], 4, goals))
                except Exception as exc:  # closing must not raise on a dead bus
                    log.error("%s arm: shutdown command failed: %s", a.side, exc)
            a.bus._drop()
        self._stop_emulators()
        self.clock.close()

    def _stop_emulators(self) -> None:
        for emu in self.emulators.values():
            emu.stop()
        self.emulators.clear()
        for proc in self.emulator_procs:
            with logged(log, "dynamixel: stopping an emulator process"):
                proc.terminate()
                proc.wait(timeout=5)
        self.emulator_procs.clear()
        if self.twin is not None:
            self.twin.close()
            self.twin = None


def make_backend(
    options: DynamixelOptions, *, experiment: ExperimentConfig, seed: int = 0
) -> DynamixelBackend:
    """The plugin factory (``backend: {name: dynamixel, …}``)."""
    return DynamixelBackend(options, experiment, seed)


__all__ = ["DynamixelBackend", "DynamixelOptions", "PrepareError", "SideOptions", "make_backend"]
