"""hilrt: an asyncio hardware-in-the-loop runtime for learning bimanual robot skills."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hilrt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
