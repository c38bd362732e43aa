"""hilrt.motion: DMPs, demonstrations, the throw policy codecs, kinematics, waypoints and validation.

Pure numpy (layer 2: imports only hilrt.types and hilrt.config).
"""

from hilrt.motion.dmp import DMP

__all__ = ["DMP"]
