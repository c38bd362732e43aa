"""hilrt.runtime: the asyncio control core (layer 3).

Clocks (:class:`WallClock`, :class:`VirtualClock` on a :class:`VirtualTimeLoop`), the e-stop latch
(:class:`EStop`), the seams (:class:`HardwareInterface`, :class:`Clock`,
:class:`~hilrt.runtime.backend.Backend`), the ideal test arm (:class:`IdealArm`) and :class:`Runtime`, which
executes a :class:`~hilrt.types.WaypointPlan` on per-arm 250 Hz control tasks with a waypoint barrier,
safety and statistics. See docs/runtime.md.
"""

from hilrt.runtime.barrier import WaypointBarrier
from hilrt.runtime.clock import Clock
from hilrt.runtime.estop import EStop
from hilrt.runtime.hardware import HardwareInterface
from hilrt.runtime.ideal_arm import IdealArm, manipulator_h_limits
from hilrt.runtime.observers import RuntimeObserver
from hilrt.runtime.result import ExecutionResult
from hilrt.runtime.runtime import Runtime
from hilrt.runtime.sensor_tasks import SensorTask
from hilrt.runtime.stats import LoopStats
from hilrt.runtime.trajectory_controller import JointTrajectoryController, Tolerances
from hilrt.runtime.virtual_clock import VirtualClock
from hilrt.runtime.virtual_loop import VirtualTimeLoop
from hilrt.runtime.wall_clock import WallClock

__all__ = [
    "Clock",
    "EStop",
    "ExecutionResult",
    "HardwareInterface",
    "IdealArm",
    "JointTrajectoryController",
    "LoopStats",
    "Runtime",
    "RuntimeObserver",
    "SensorTask",
    "Tolerances",
    "VirtualClock",
    "VirtualTimeLoop",
    "WallClock",
    "WaypointBarrier",
    "manipulator_h_limits",
]
