"""hilrt.runtime."""
