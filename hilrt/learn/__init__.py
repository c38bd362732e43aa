"""hilrt.learn."""
