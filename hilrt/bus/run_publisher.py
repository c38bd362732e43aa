"""Where ``hilrt run`` finds the run publisher (``RunPublisher.open(cfg, run_id)``); see hilrt.bus.publisher."""

from hilrt.bus.publisher import RunControl, RunPublisher

__all__ = ["RunControl", "RunPublisher"]
