"""canwatch: watch the CAN bus of an FRC robot.

The version has one source: ``version`` in ``backend/pyproject.toml``, read here from the
installed package's metadata (an editable install has it too).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("canwatch")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"
