"""What a user of hilrt needs to test code against it without hardware, a simulator or the network.

- :mod:`hilrt.testing.fakes`: fast stand-ins for the policy, runtime, backend, reward and optimiser (plugins
  named ``fake``) and :data:`~hilrt.testing.fakes.PARTS`, e.g. to run a new optimiser plugin through the
  runner in seconds::

      from hilrt.cli import main
      from hilrt.plugins import PluginManager
      import hilrt.testing.fakes as fakes

      pm = PluginManager(); pm.register(fakes)
      main(["run", "my_fake.yaml"], manager=pm, parts=fakes.PARTS)

- :func:`loopback_bus_config` / :func:`free_port`: a bus configuration on free 127.0.0.1 ports (never the
  default 7447, so tests do not meet a real robot's hub); :class:`FakeRun` publishes a learning run on it,
  to try ``hilrt monitor`` or a bus client without a simulator.

Nothing here is used by hilrt's own runtime paths; the core's test suite keeps its other doubles in tests/.
"""

from hilrt.testing.bus import FakeRun, free_port, loopback_bus_config

__all__ = ["FakeRun", "free_port", "loopback_bus_config"]
