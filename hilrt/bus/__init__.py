"""hilrt.bus."""
