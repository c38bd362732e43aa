"""DMP reproduction error and decode + rollout + waypoint speed, against movement_primitives and pydmps."""

from hilrt.motion.bench import add_arguments, main

__all__ = ["add_arguments", "main"]
