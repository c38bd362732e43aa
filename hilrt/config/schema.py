"""The experiment schema: one pydantic model per section of an experiment YAML file.

Every model forbids unknown keys. Sections that name a plugin (``optimizer``, ``evaluator``, ``backend``,
``sensors.camera``, ``sensors.tracker``) keep their plugin's own options beside ``name``; those options are
validated by the plugin's config model when the experiment is resolved (:func:`hilrt.config.resolve_plugins`),
so a plugin's options live next to its implementation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

Vec3 = tuple[float, float, float]


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are checked on assignment."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class PluginSection(BaseModel):
    """A section that selects a plugin by ``name``; the other keys are the plugin's options."""

    model_config = ConfigDict(extra="allow")

    name: str

    @property
    def options(self) -> dict[str, Any]:
        """The plugin's own options (everything but ``name``)."""
        return dict(self.model_extra or {})


class RobotConfig(Section):
    """The dual-arm Manipulator-H robot (numbers: shared/specs/manipulator-h.md)."""

    name: str = Field("basketbot", description="robot name; the bus prefix is hilrt/<name>/…")
    shoulder_height: float = Field(1.6, gt=0.0, description="shoulder axis height above the floor, m")
    arm_spacing: float = Field(
        0.50, gt=0.1, lt=2.0, description="distance between the two arms' base axes along y, m"
    )
    base_height: float | None = Field(
        None, description="height of each arm's base face, m; default shoulder_height - 0.159"
    )
    throwing_joints: list[Literal["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]] = Field(
        default_factory=lambda: ["joint2", "joint3", "joint4"],
        description="joints the DMPs drive (seed: shoulder lift, elbow, wrist-1)",
    )
    fixed_pose: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0, -0.6, 0.0],
        min_length=6,
        max_length=6,
        description="joint1..6 of the left arm for joints neither DMP nor pan drives, rad (mirrored on the right); "
        "wrist-2 at -0.6 turns the cradle's open side toward the release",
    )
    hold_tolerance: float = Field(
        0.012,
        gt=0.0,
        description="max distance between the two grippers' hold points while the ball is held, m "
        "(validation; the static squeeze at the default spacing is part of it)",
    )


class HoopConfig(Section):
    center: Vec3 = Field((1.5, 0.0, 1.7), description="centre of the ring in the robot frame, m")
    radius: float = Field(0.25, gt=0.0, description="inner radius of the ring, m")
    rim_thickness: float = Field(0.01, gt=0.0, description="radius of the rim tube, m")
    backboard: bool = False


class BallConfig(Section):
    radius: float = Field(0.13, gt=0.0, description="m")
    mass: float = Field(0.25, gt=0.0, description="kg")


class TaskConfig(Section):
    """What is rewarded (seed §4.3): ``distance`` (maximise landing distance) or ``hoop`` (minimise the
    trail's closest approach to the hoop centre)."""

    kind: Literal["distance", "hoop"] = "hoop"
    hoop: HoopConfig = Field(default_factory=HoopConfig)
    ball: BallConfig = Field(default_factory=BallConfig)
    reward: str | None = Field(None, description="reward plugin; default: the one named like `kind`")
    success_margin: float = Field(
        0.03,
        ge=0.0,
        description="success: the ball's centre crosses the ring plane downward within radius - ball radius + this, m",
    )
    held_samples: Literal["ignore", "count"] = Field(
        "ignore", description="hoop: trail samples before the release count (the seed's literal rule) or not"
    )
    no_release_penalty: float = Field(
        1.0, ge=0.0, description="hoop: added to the cost of a ball that never left the grippers, m"
    )


class DemonstrationConfig(Section):
    path: Path = Field(Path("../data/demo_throw.csv"), description="CSV or NPZ; relative to the config file")
    units: Literal["rad", "deg"] = "rad"


class PolicyConfig(Section):
    """The DMP policy and its codec (seed §4.3: 54 mirrored parameters)."""

    codec: Literal["mirrored", "per_arm", "offsets"] = Field(
        "mirrored",
        description="mirrored: the seed's 54 (one set, both arms mirrored); per_arm: 108 (one set per arm); "
        "offsets: 162 (the mirrored 54 shared, plus per-arm offsets from them, small by default)",
    )
    n_basis: int = Field(15, ge=2, le=200)
    fit: Literal["lwr", "ridge"] = "lwr"
    ridge: float = Field(1e-8, ge=0.0, description="regularisation of the ridge fit")
    duration: float | None = Field(None, gt=0.0, description="DMP duration τ, s; default: the demo's")
    waypoint_step: float = Field(0.06, gt=0.0, description="max joint distance between waypoints, rad")
    waypoint_dt: float = Field(0.019, gt=0.0, description="time between waypoints, s")
    waypoint_timing: Literal["throw", "dmp", "top_speed"] = Field(
        "throw",
        description="throw: the DMPs' timing through the back-swing, top speed from the forward swing on "
        "(hard stop at the end: release); dmp: the DMPs' timing capped at top speed; top_speed: always "
        "at top speed (the seed's wording)",
    )
    scales: dict[str, float] = Field(
        default_factory=dict, description="override the normalisation scale of a codec slice by name"
    )
    invalid_penalty: float = Field(
        10.0, description="cost of a rejected plan, added to a term that grows with the violation"
    )
    redraw_rejected: int = Field(
        0,
        ge=0,
        description="redraw a sample whose plan the validation rejects, up to this many times, before it is "
        'told with its penalty (0: tell every draw; docs/learning.md "Redrawing rejected plans")',
    )


class RuntimeConfig(Section):
    """The asyncio control core (hilrt.runtime)."""

    rate_hz: float = Field(250.0, gt=0.0, le=2000.0, description="per-arm control rate")
    barrier_timeout: float = Field(
        0.25, gt=0.0, description="max wait of one arm for the other at a waypoint, s"
    )
    barrier_slack: float = Field(
        1.5,
        gt=0.0,
        le=50.0,
        description="control periods after a waypoint's nominal end within which the last arm's arrival is on "
        "time (the next segment starts at its nominal time, no drift); a later arrival starts it then",
    )
    goal_tolerance: float | list[float] = Field(
        0.05, description="rad at the end of the plan: one value for every joint or one per joint"
    )
    path_tolerance: float | list[float] = Field(
        0.5, description="rad, |desired - measured| while executing: one value or one per joint"
    )
    waypoint_tolerance: float | list[float] | None = Field(
        None,
        description="rad; if set, an arm has finished a waypoint only when measured this close to it "
        "(default: when its command reached it)",
    )
    goal_time_tolerance: float = Field(0.5, ge=0.0, description="s after the nominal end")
    watchdog_stale_reads: int = Field(5, ge=1, description="consecutive stale reads before hold")
    watchdog_missed_deadlines: int = Field(25, ge=1, description="missed deadlines in a row before hold")
    watchdog_disable_after: float = Field(
        0.1, gt=0.0, description="s of hold after a watchdog trip; if the fault persists, torque off"
    )
    on_shutdown: Literal["hold", "torque_off"] = "hold"
    on_estop: Literal["hold", "torque_off"] = Field("hold", description="what an e-stop does to the arms")
    timing: Literal["auto", "asyncio", "timerfd", "spin"] = Field(
        "auto", description="wall-clock wake-up strategy (see docs/runtime.md)"
    )
    spin_margin: float = Field(
        0.0002,
        ge=0.0,
        le=0.002,
        description="s before a deadline the spin/auto strategies stop sleeping (0.2 ms: a dedicated machine's "
        "timer wake-up p99; 0.1 ms may do better on a loaded shared one, docs/runtime.md)",
    )
    sched_slice: float | None = Field(
        0.0001,
        ge=0.0001,
        le=0.1,
        description="s, the time slice asked of the kernel for the loop's thread while an execution runs on the "
        "wall clock (EEVDF, Linux >= 6.12; null: the kernel's default)",
    )

    @field_validator("goal_tolerance", "path_tolerance", "waypoint_tolerance")
    @classmethod
    def _positive_tolerances(cls, v: float | list[float] | None) -> float | list[float] | None:
        values = [] if v is None else (v if isinstance(v, list) else [v])
        if (v is not None and not values) or any(x <= 0 for x in values):
            raise ValueError("tolerances must be > 0 (one value, or one per joint)")
        return v


class RobustStopConfig(Section):
    """``stop.robust``: the deployed policy must hit under the experiment's ``perturb:`` amounts, not only in the
    nominal simulator (docs/learning.md, "Robust stop")."""

    replays: int = Field(
        10,
        ge=1,
        description="perturbed replays of a generation's mean, run only when its nominal rollout hit",
    )
    hits: int = Field(
        9, ge=1, description="a generation is robust when at least this many of its replays hit"
    )
    streak: int = Field(1, ge=1, description="stop after this many robust generations in a row")

    @model_validator(mode="after")
    def _hits_fit(self) -> RobustStopConfig:
        if self.hits > self.replays:
            raise ValueError(f"hits ({self.hits}) cannot exceed replays ({self.replays})")
        return self


class StopConfig(Section):
    success_streak: int | None = Field(
        None,
        ge=1,
        description="stop after the generation in which this many rollouts in a row succeeded (1: the first success)",
    )
    target_cost: float | None = Field(None, description="stop once the best cost is at or below this")
    mean_success_streak: int | None = Field(
        None,
        ge=1,
        description="stop after this many generations in a row whose mean rollout (the deployed policy) succeeded",
    )
    robust: RobustStopConfig | None = Field(
        None,
        description="stop once the mean hits under perturbation too: perturbed replays of each generation's mean "
        "that hit (never told to the optimiser); null: off",
    )


class FailuresConfig(Section):
    """What the runner does with a failed rollout (docs/learning.md, "Failed rollouts"): an execution that was
    attempted and gave no throw (e-stop, watchdog, fault, camera saw no flight, failed pick, worker crash)."""

    retries: int = Field(
        1,
        ge=0,
        description="re-runs of a failed rollout (same parameters, a new seed) before it is told ranked last",
    )
    max_in_a_row: int = Field(
        5, ge=1, description="failed rollouts in a row (rollout-id order, after retries) that stop the run"
    )
    stop_on: list[str] = Field(
        default_factory=lambda: ["estop", "hardware_error"],
        description="fault kinds that stop the run at once (never retried): an operator's stop, a servo in "
        "hardware error",
    )


PERTURB_KEYS = ("ball_offset", "servo_gain", "latency", "contact", "camera_noise", "missed_ticks")
"""The perturbation amounts of :class:`PerturbConfig`, in the order they are drawn."""


class PerturbConfig(Section):
    """What varies between real throws, drawn per rollout from its seed (docs/learning.md, "Perturbations").

    Amounts are one standard deviation unless said otherwise; 0 switches a perturbation off. ``train`` applies
    them to the training rollouts (and the mean rollouts); ``hilrt evaluate --perturb`` applies them to replays.
    A backend applies the keys it models and says which it ignores.
    """

    train: bool | Literal["after_learned"] = Field(
        False,
        description="perturb the training rollouts too (else only `hilrt evaluate --perturb`): true from the start, "
        "after_learned from the generation after the first whose nominal mean hit",
    )
    common: bool = Field(
        False,
        description="with train: one perturbation per generation shared by all its samples (common random "
        "numbers: the samples are ranked in the same world), else one per rollout",
    )
    worlds: int = Field(
        1,
        ge=1,
        le=30,  # the runner draws world j of generation g from 31·g + j: more would reuse the next one's
        description="with train and common: each sample of a perturbed generation runs in this many shared "
        "worlds (the generation's own and worlds - 1 more, each shared by all samples) and is told its mean "
        "cost over them; the further runs go to worlds.jsonl",
    )
    aggregate: Literal["mean", "worst"] = Field(
        "mean",
        description="with worlds > 1, the cost each sample is told: its mean over the worlds, or its worst (highest) "
        "cost in any of them",
    )
    ball_offset: float = Field(
        0.0,
        ge=0.0,
        description="std of the ball's place between the grippers on release of the pick, per axis, m",
    )
    servo_gain: float = Field(
        0.0, ge=0.0, description="relative std of the servos' position gain (log-normal factor)"
    )
    latency: float = Field(
        0.0,
        ge=0.0,
        description="extra command latency, uniform in [0, latency], s (rounded to control ticks)",
    )
    contact: float = Field(
        0.0,
        ge=0.0,
        description="relative std of the ball's contact stiffness, damping and friction (independent log-normal factors)",
    )
    camera_noise: float = Field(
        0.0, ge=0.0, description="std of extra noise on each camera-measured ball position, per axis, m"
    )
    missed_ticks: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description="probability that a control tick's command does not reach an arm's servos (a missed "
        "deadline: they act on the one before), drawn per arm and tick",
    )

    @property
    def active(self) -> bool:
        """True when any amount is non-zero."""
        return any(getattr(self, k) > 0 for k in PERTURB_KEYS)

    @model_validator(mode="after")
    def _worlds_shared(self) -> PerturbConfig:
        if self.worlds > 1 and not self.common:
            raise ValueError(
                f"worlds: {self.worlds} needs common: true (the further worlds are shared by a generation's "
                "samples, so their mean cost ranks them in the same worlds)"
            )
        return self


class OnLearnedConfig(Section):
    """When the runner tells the optimiser the run has learned (its ``on_learned()``: CMA-ES's
    ``sigma_on_learned``, GrouPS's ``scale_on_learned``); docs/learning.md "Once the mean hits"."""

    after: Literal["mean_hit", "robust_checks"] = Field(
        "mean_hit",
        description="mean_hit: at the first generation whose nominal mean hits; robust_checks: at the first "
        "whose nominal mean hits and whose stop.robust checks hit at least check_hits times (so the search "
        "does not narrow around a mean that only hits in the nominal world)",
    )
    check_hits: int = Field(
        4,
        ge=1,
        description="with robust_checks: the checks of the mean that must hit (4: 4 of its first 5, the checks' "
        "first batch)",
    )


class SensorsConfig(Section):
    camera: PluginSection | None = None
    tracker: PluginSection | None = None


class BusConfig(Section):
    """Zenoh (shared/specs/zenoh.md). Loopback by default; multicast scouting off."""

    enabled: bool = True
    mode: Literal["peer", "client", "router"] = "peer"
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list)
    multicast_scouting: bool = False
    namespace: str | None = None
    joint_state_decimation: int = Field(
        10, ge=1, description="publish every n-th joint state in faster-than-real-time simulation"
    )
    certs: Path | None = Field(
        None, description="TLS certificate directory (`hilrt bus certs`); enables authenticated commands"
    )
    tls_listen: list[str] = Field(
        default_factory=lambda: ["tls/127.0.0.1:7448"],
        description="the hub's mutual-TLS endpoint for commanding sessions (used only with `certs`)",
    )
    connect_timeout: float = Field(5.0, gt=0.0, description="s a client waits for the hub when opening")
    estop_socket: str | None = Field(
        "auto",
        description="the hub's local e-stop socket (unix domain, mode 0600): an e-stop from it needs no "
        "certificate, every other command does; auto = <tmp>/hilrt-estop-<port>.sock, null = off",
    )

    @field_validator("certs")
    @classmethod
    def _expand(cls, v: Path | None) -> Path | None:
        return v.expanduser() if v is not None else None

    @field_validator("listen", "connect", "tls_listen")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for e in v:
            if "/" not in e:
                raise ValueError(f"endpoint {e!r} must look like tcp/HOST:PORT")
        return v


class InitConfig(Section):
    """Where the search starts, if not from the demonstration (``hilrt run --init-from RUN_DIR`` fills it)."""

    run: Path | None = Field(None, description="the finished run the start was taken from (a record)")
    x0: list[float] | None = Field(None, description="the optimiser's start (normalised space; its mean)")
    sigma0: float | None = Field(None, gt=0.0, description="its step size (replaces the optimiser's sigma0)")


class OutputConfig(Section):
    dir: Path = Field(Path("runs"), description="parent of the run directories; relative to the cwd")
    keep_joint_trajectories: bool = False
    video: bool = False


class ExperimentConfig(Section):
    """One experiment file (configs/*.yaml)."""

    name: str = Field(
        ..., pattern=r"^[A-Za-z0-9_.-]+$", description="experiment name; run directories are <name>-<time>"
    )
    description: str = Field("", description="one line shown in reports and on the monitor")
    seed: int = Field(0, description="seeds the optimiser and every rollout (`--seed` overrides)")
    generations: int = Field(48, ge=1, description="optimiser iterations")
    max_rollouts: int | None = Field(None, ge=1, description="stop after this many rollouts")
    stop: StopConfig = Field(default_factory=StopConfig)
    robot: RobotConfig = Field(default_factory=RobotConfig)
    task: TaskConfig = Field(default_factory=TaskConfig)
    demonstration: DemonstrationConfig = Field(default_factory=DemonstrationConfig)
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    runtime: RuntimeConfig = Field(default_factory=RuntimeConfig)
    optimizer: PluginSection = Field(
        default_factory=lambda: PluginSection(name="cmaes"), description="optimiser plugin and its options"
    )
    evaluator: PluginSection = Field(
        default_factory=lambda: PluginSection(name="process"),
        description="evaluator plugin (inline, process, ray)",
    )
    backend: PluginSection = Field(
        default_factory=lambda: PluginSection(name="pybullet"),
        description="where rollouts run (pybullet, dynamixel)",
    )
    mean_rollout: bool = Field(
        True,
        description="each generation also runs the optimiser's mean (the policy it would deploy) as a flagged "
        "rollout that is recorded in means.jsonl and never told to the optimiser",
    )
    failures: FailuresConfig = Field(default_factory=FailuresConfig)
    perturb: PerturbConfig = Field(default_factory=PerturbConfig)
    on_learned: OnLearnedConfig = Field(default_factory=OnLearnedConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    init: InitConfig = Field(default_factory=InitConfig)
    bus: BusConfig = Field(default_factory=BusConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    # Set by the loader, not by the file: where the file lives (for relative paths and error messages),
    # the line of every YAML path, and the --set overrides applied.
    _source: Path | None = PrivateAttr(None)
    _lines: dict[tuple[str | int, ...], int] = PrivateAttr(default_factory=dict)
    _overrides: dict[tuple[str, ...], str] = PrivateAttr(default_factory=dict)

    @property
    def source(self) -> Path | None:
        """The file this experiment was loaded from, if any."""
        return self._source

    def resolve_path(self, p: Path) -> Path:
        """A path from the file, made absolute relative to the config file's folder."""
        if p.is_absolute() or self.source is None:
            return p
        return (self.source.parent / p).resolve()

    @model_validator(mode="after")
    def _on_learned_needs_checks(self) -> ExperimentConfig:
        if self.on_learned.after == "robust_checks":
            if self.stop.robust is None:
                raise ValueError(
                    "on_learned.after: robust_checks needs stop.robust (its perturbed checks of the mean); "
                    "set stop.robust or on_learned.after: mean_hit"
                )
            if self.on_learned.check_hits > self.stop.robust.replays:
                raise ValueError(
                    f"on_learned.check_hits ({self.on_learned.check_hits}) cannot exceed stop.robust.replays "
                    f"({self.stop.robust.replays})"
                )
        return self
