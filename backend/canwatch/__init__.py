"""canwatch: watch the CAN bus of an FRC robot."""

__version__ = "0.1.0"
