"""Viewers robotics people already use: :mod:`hilrt.viz.rerun_view` (rerun), fed from the bus or a run directory."""
