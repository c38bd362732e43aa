"""hilrt.motion."""
