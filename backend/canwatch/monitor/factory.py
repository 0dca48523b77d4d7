"""The one monitor factory: a :class:`Monitor` from :class:`~canwatch.config.MonitorOptions`.

``canwatch analyze``, ``canwatch export``, ``canwatch serve`` and the server's exports
of finished recordings all build their monitor here, so a roster, frame-spec folder or
DBC means the same thing everywhere. Input files are read once, here; a bad one is a
:class:`MonitorConfigError` whose message is one line for the user.
"""

from __future__ import annotations

from canwatch.config import ConfigError, MonitorOptions
from canwatch.monitor.monitor import Monitor, MonitorSettings


class MonitorConfigError(ConfigError):
    """A monitor input file is unusable (roster, frame spec, DBC): one line for the user."""


def build_monitor(options: MonitorOptions, event_history: int | None = None) -> Monitor:
    """The monitor for these options (a :class:`~canwatch.config.Settings` is one too).

    ``event_history`` bounds the event history (the live server's); None keeps every
    event, as a report of a whole log must."""
    from canwatch.decode.dbc import DbcError, load_dbcs
    from canwatch.decode.signals import FrameSpecError, load_frame_specs
    from canwatch.monitor.roster import RosterError, load_roster
    from canwatch.spec import load_spec

    try:
        roster = load_roster(options.roster) if options.roster is not None else None
        frame_specs = load_frame_specs(tuple(options.spec_dirs))
        decoder = load_dbcs(options.dbc) if options.dbc else None
    except (RosterError, FrameSpecError, DbcError) as exc:
        raise MonitorConfigError(str(exc).splitlines()[0]) from None
    settings = MonitorSettings(
        offline_after=options.offline_after,
        nominal_bitrate=options.bitrate,
        data_bitrate=options.data_bitrate,
        bus_load_threshold=options.load_threshold / 100.0,
        brownout_warning=options.brownout_warning,
        brownout_critical=min(options.brownout_critical, options.brownout_warning),
    )
    monitor = Monitor(load_spec(), settings, roster, frame_specs, event_history)
    monitor.dbc = decoder
    return monitor


def monitor_warnings(monitor: Monitor) -> list[str]:
    """One-line warnings about the monitor's inputs (a DBC dialect read), for the user."""
    return list(monitor.dbc.warnings) if monitor.dbc is not None else []
