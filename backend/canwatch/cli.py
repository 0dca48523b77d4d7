"""Command line: ``canwatch analyze | demo | serve``.

Usage errors and unreadable inputs are one clear line on stderr and exit code 2,
never a traceback.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from canwatch import __version__

if TYPE_CHECKING:
    from canwatch.monitor.monitor import Monitor
    from canwatch.sources.readers import LogReadStats

EXIT_USAGE = 2


class UsageError(Exception):
    """A problem with the user's input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line too, not the whole usage block first."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):  # nan passes every comparison below; inf is no setting
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return value


def _brownout_volts(text: str) -> tuple[float, float]:
    """``WARN,CRIT`` battery volts (``7.0,6.3``); one number sets the warning level only."""
    parts = [p.strip() for p in text.split(",")]
    if not 1 <= len(parts) <= 2:
        raise argparse.ArgumentTypeError(f"expected WARN,CRIT volts, e.g. 7.0,6.3: {text!r}")
    warn = _positive(parts[0])
    crit = _positive(parts[1]) if len(parts) == 2 else min(6.3, warn)
    if crit > warn or warn > 30:
        raise argparse.ArgumentTypeError(f"need CRIT <= WARN <= 30 V: {text!r}")
    return warn, crit


def _bitrate(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer bit rate: {text!r}") from None
    if not 10_000 <= value <= 16_000_000:
        raise argparse.ArgumentTypeError(f"bit rate out of range (10000..16000000): {text!r}")
    return value


def _add_monitor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--spec-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="more frame-spec JSON files (same format as shared/frc/frames); repeatable",
    )
    p.add_argument(
        "--dbc",
        type=Path,
        action="append",
        default=[],
        metavar="FILE|DIR",
        help="decode frames through DBC files (a folder: every .dbc in it); repeatable, one set",
    )
    p.add_argument("--roster", type=Path, help="TOML file of the devices the robot should have")
    p.add_argument(
        "--offline-after",
        type=_positive,
        default=0.5,
        metavar="S",
        help="call a device offline after S seconds of silence (default 0.5; slower devices get 3x their period)",
    )
    p.add_argument(
        "--bitrate", type=_bitrate, default=1_000_000, help="nominal bit rate (default 1000000)"
    )
    p.add_argument("--data-bitrate", type=_bitrate, default=None, help="CAN FD data bit rate")
    p.add_argument(
        "--load-threshold",
        type=_positive,
        default=80.0,
        metavar="PERCENT",
        help="bus_load_high above this utilization for a full second (default 80)",
    )
    p.add_argument(
        "--brownout-volts",
        type=_brownout_volts,
        default=(7.0, 6.3),
        metavar="WARN,CRIT",
        help="battery brownout warning and critical levels (default 7.0,6.3)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="canwatch", description="Watch the CAN bus of an FRC robot.")
    parser.add_argument("--version", action="version", version=f"canwatch {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    analyze = sub.add_parser("analyze", help="analyze a recorded log headless and print a report")
    analyze.add_argument(
        "log", type=Path, help="log file (.log candump, .asc, .blf, .trc, .csv, .db, .gz)"
    )
    analyze.add_argument("--format", choices=("json", "text"), default="text")
    analyze.add_argument(
        "--signals", type=Path, metavar="FILE.csv", help="also write every decoded signal change"
    )
    analyze.add_argument(
        "--bus", dest="default_bus", default="can0", help="bus name for formats without one"
    )
    analyze.add_argument(
        "--full",
        action="store_true",
        help="every heartbeat change point in the report (default: at most 10,000, "
        "counted in heartbeat.samples_total)",
    )
    _add_monitor_options(analyze)

    demo = sub.add_parser("demo", help="the built-in simulated robot")
    demo.add_argument(
        "--write", type=Path, required=True, metavar="LOG", help="write a candump .log"
    )
    demo.add_argument("--duration", type=_positive, default=180.0, metavar="S")
    demo.add_argument("--seed", type=int, default=1)
    _add_serve_parser(sub)
    _add_export_parser(sub)
    return parser


def _monitor(args: argparse.Namespace) -> Monitor:
    """The monitor of ``analyze`` / ``export``, from their flags (the one factory)."""
    from canwatch.config import MonitorOptions
    from canwatch.monitor.factory import MonitorConfigError, build_monitor, monitor_warnings

    options = MonitorOptions(
        roster=args.roster,
        offline_after=args.offline_after,
        bitrate=args.bitrate,
        data_bitrate=args.data_bitrate,
        load_threshold=args.load_threshold,
        brownout_warning=args.brownout_volts[0],
        brownout_critical=args.brownout_volts[1],
        spec_dirs=args.spec_dir,
        dbc=args.dbc,
    )
    try:
        monitor = build_monitor(options)
    except MonitorConfigError as exc:
        raise UsageError(str(exc)) from None
    for warning in monitor_warnings(monitor):
        print(f"canwatch: warning: {warning}", file=sys.stderr)
    return monitor


def _write_signals_csv(args: argparse.Namespace) -> None:
    """The full decoded-signal series: the exporter's signals CSV, moved to FILE.csv."""
    import shutil
    import tempfile

    from canwatch.export import SIGNAL_COLUMNS, ExportError, export_log, signals_csv_path

    with tempfile.TemporaryDirectory() as tmp:
        heartbeat_csv = Path(tmp) / "heartbeat.csv"
        try:
            export_log(
                args.log, "csv", heartbeat_csv, default_bus=args.default_bus, monitor=_monitor(args)
            )
        except ExportError as exc:
            raise UsageError(str(exc)) from None
        produced = signals_csv_path(heartbeat_csv)
        try:
            if produced.exists():
                shutil.move(produced, args.signals)
            else:  # no device the frame specs know: an empty table with its header
                args.signals.write_text(",".join(SIGNAL_COLUMNS) + "\n")
        except OSError as exc:
            raise UsageError(f"cannot write {args.signals}: {exc.strerror or exc}") from None


def report_read(log: Path, stats: LogReadStats) -> None:
    """What reading ``log`` found, on stderr; a log with no frame at all is an error.

    Every string from the file is escaped (canwatch.text.printable). A log that is
    mostly bad lines says so first, in capitals, so it cannot scroll by unseen."""
    from canwatch.sources.readers import no_frames_message
    from canwatch.text import printable

    shown = printable(str(log), None)
    if stats.frames == 0:
        raise UsageError(no_frames_message(log, stats))
    if stats.mostly_bad:
        print(
            f"{shown}: WARNING: MOSTLY UNREADABLE: {stats.bad_lines} bad "
            f"{'records' if stats.position == 'offset' else 'lines'} against {stats.frames} "
            "frames; is this really a CAN log of this format?",
            file=sys.stderr,
        )
    for where, reason in stats.bad_line_samples:
        at = f"{shown}: byte {where}" if stats.position == "offset" else f"{shown}:{where}"
        print(f"{at}: skipped: {printable(reason)}", file=sys.stderr)
    if stats.bad_lines > len(stats.bad_line_samples):
        print(f"{shown}: {stats.bad_lines} bad lines in all", file=sys.stderr)
    for note in stats.notes:
        print(f"{shown}: note: {printable(note)}", file=sys.stderr)
    if stats.error:
        print(f"{shown}: stopped early: {printable(stats.error)}", file=sys.stderr)


def read_summary(stats: LogReadStats) -> dict[str, object]:
    """The report's ``read`` object: how reading the log went."""
    return {
        "frames": stats.frames,
        "bad_lines": stats.bad_lines,
        "bad_line_samples": [
            {"position": where, "unit": stats.position, "reason": reason}
            for where, reason in stats.bad_line_samples
        ],
        "other_records": stats.other_records,
        "mostly_bad": stats.mostly_bad,
        "notes": list(stats.notes),
        "truncated": stats.truncated,
    }


def cmd_analyze(args: argparse.Namespace) -> int:
    from canwatch.pipeline import Pipeline
    from canwatch.report import analyze_report, write_report_json
    from canwatch.report_text import render_text
    from canwatch.sources.readers import LogOpenError, open_log

    monitor = _monitor(args)
    if args.full:
        monitor.sample_budget.left = None  # keep every heartbeat change point
    monitor.events.track_changes = False  # the report lists the history; nobody drains
    try:
        reader = open_log(args.log, default_bus=args.default_bus)
    except LogOpenError as exc:
        raise UsageError(str(exc)) from None
    Pipeline(monitor).feed_all(reader)
    stats = reader.stats
    report_read(args.log, stats)
    report = analyze_report(monitor, bad_lines=stats.bad_lines, full=args.full, lazy_events=True)
    report["read"] = read_summary(stats)
    if stats.error:
        report["read_error"] = stats.error
    if args.signals is not None:
        _write_signals_csv(args)
    if args.format == "json":
        write_report_json(report, sys.stdout)  # every event, streamed
    else:
        sys.stdout.write(render_text(report))
    return 0


def _add_export_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    export = sub.add_parser(
        "export", help="convert a log to wpilog (AdvantageScope), csv, log, asc or blf"
    )
    export.add_argument("log", type=Path)
    export.add_argument(
        "--to",
        "--format",
        "-f",
        dest="fmt",
        required=True,
        choices=("wpilog", "csv", "log", "asc", "blf"),
    )
    export.add_argument("out", type=Path, help="output file")
    export.add_argument(
        "--bus", dest="default_bus", default="can0", help="bus name for formats without one"
    )
    export.add_argument("--force", action="store_true", help="replace existing output files")
    export.add_argument("--no-signals", dest="signals", action="store_false")
    export.add_argument("--absolute-time", action="store_true", help="wpilog: epoch microseconds")
    _add_monitor_options(export)


def cmd_export(args: argparse.Namespace) -> int:
    from canwatch.export import ExportError, export_log

    out = args.out
    try:
        stats = export_log(
            args.log,
            args.fmt,
            out,
            default_bus=args.default_bus,
            overwrite=args.force,
            monitor=_monitor(args),
            signals=args.signals,
            time_base="absolute" if args.absolute_time else "relative",
            require_frames=True,
        )
    except ExportError as exc:
        raise UsageError(str(exc)) from None
    if stats.read is not None:
        report_read(args.log, stats.read)
    for path in stats.outputs:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from canwatch.sources.demo import write_demo_log

    try:
        count = write_demo_log(args.write, args.duration, seed=args.seed)
    except OSError as exc:
        raise UsageError(f"cannot write {args.write}: {exc.strerror or exc}") from None
    print(
        f"wrote {count} frames ({args.duration:g} s of the demo robot) to {args.write}",
        file=sys.stderr,
    )
    return 0


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"speed must be 0 (as fast as possible) .. 1000: {text!r}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range (0..65535): {text!r}")
    return value


def _add_serve_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    # Every default is None (not shown as a value) so CANWATCH_* environment variables
    # apply unless the flag is given: Settings holds the real defaults.
    serve = sub.add_parser(
        "serve",
        help="serve the live dashboard (REST + WebSocket); the demo robot without a source",
        argument_default=None,
    )
    src = serve.add_argument_group("sources (several may be combined)")
    src.add_argument(
        "--bus", dest="buses", action="append", metavar="IFACE:CHANNEL",
        help="live bus, e.g. socketcan:can0, slcan:/dev/ttyACM0@1000000 (repeatable)",
    )  # fmt: skip
    src.add_argument("--replay", type=Path, metavar="LOG", help="replay a log as if live")
    src.add_argument("--speed", type=_speed, help="replay speed, 1 = real time, 0 = max")
    src.add_argument("--loop", action="store_true", default=None, help="restart the replay")
    src.add_argument("--demo", action="store_true", default=None, help="the simulated robot")
    src.add_argument("--default-bus", help="bus name for logs without one (default can0)")
    mon = serve.add_argument_group("monitoring")
    mon.add_argument("--roster", type=Path, help="TOML file of the devices the robot should have")
    mon.add_argument("--offline-after", type=_positive, metavar="S", help="default 0.5")
    mon.add_argument("--bitrate", type=_bitrate, help="nominal bit rate (default 1000000)")
    mon.add_argument("--data-bitrate", type=_bitrate, help="CAN FD data bit rate")
    mon.add_argument("--load-threshold", type=_positive, metavar="PERCENT", help="default 80")
    mon.add_argument(
        "--brownout-volts", type=_brownout_volts, metavar="WARN,CRIT", help="default 7.0,6.3"
    )
    mon.add_argument(
        "--spec-dir", dest="spec_dirs", type=Path, action="append", metavar="DIR",
        help="more frame-spec JSON files (repeatable)",
    )  # fmt: skip
    mon.add_argument(
        "--dbc", type=Path, action="append", metavar="FILE|DIR",
        help="DBC files or folders (repeatable, one set)",
    )  # fmt: skip
    net = serve.add_argument_group("server")
    net.add_argument("--host", help="bind address (default 127.0.0.1, this machine only)")
    net.add_argument("--port", type=_port, help="default 8080; 0 picks a free port")
    net.add_argument("--token", help="Bearer token for recordings (made up if not loopback)")
    net.add_argument(
        "--allow-origin", dest="allowed_origins", action="append", metavar="ORIGIN",
        help="extra browser origin allowed, e.g. http://localhost:5173 (repeatable)",
    )  # fmt: skip
    net.add_argument("--delta-hz", type=_positive, metavar="HZ", help="live updates/s (10)")
    net.add_argument(
        "--lean", action="store_true", default=None,
        help="smallest footprint beside a robot program; the dashboard shows the same",
    )  # fmt: skip
    nt = serve.add_argument_group("NetworkTables (driver dashboards)")
    nt.add_argument(
        "--nt", metavar="TEAM|HOST[:PORT]",
        help="publish CAN health under /canwatch/ to the robot's NT4 server (port 5810)",
    )  # fmt: skip
    nt.add_argument(
        "--nt-events", action="store_true", default=None,
        help="also publish every event's text on /canwatch/events",
    )  # fmt: skip
    rec = serve.add_argument_group("recording")
    rec.add_argument("--record", type=Path, metavar="DIR", help="record every bus from the start")
    rec.add_argument("--record-dir", type=Path, metavar="DIR", help="where recordings go")


def cmd_serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from canwatch.api.app import create_app
    from canwatch.api.server import run_server
    from canwatch.config import DEMO_SOURCE_NOTE, ConfigError, Settings

    names = (
        "buses", "replay", "speed", "loop", "demo", "default_bus", "roster", "offline_after",
        "bitrate", "data_bitrate", "load_threshold", "spec_dirs", "dbc", "host", "port", "token",
        "allowed_origins", "delta_hz", "record_dir", "nt", "nt_events", "lean",
    )  # fmt: skip
    overrides = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if getattr(args, "brownout_volts", None) is not None:
        overrides["brownout_warning"], overrides["brownout_critical"] = args.brownout_volts
    if args.record is not None:
        overrides["record_dir"] = args.record
        overrides["record"] = True
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        name = str(err["loc"][0]) if err["loc"] else where
        # name it as the user typed it: a flag or a CANWATCH_* variable
        flag = f"--{name.replace('_', '-')} / CANWATCH_{name.upper()}"
        raise UsageError(f"bad setting {where} ({flag}): {err['msg']}") from None
    _check_listen(settings.host, settings.port)
    try:
        app = create_app(settings)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if not settings.has_source:
        print(f"canwatch: {DEMO_SOURCE_NOTE}", file=sys.stderr, flush=True)
    return run_server(app, settings)


def _check_listen(host: str, port: int) -> None:
    """Bind the address once before starting, the way uvicorn will, so a typo in --host
    or a port already taken is one line and exit 2, not a server log line and exit 3."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((host.strip("[]"), port))
    except OSError as exc:  # socket.gaierror too: a name that does not resolve
        raise UsageError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    from canwatch.text import printable_stderr

    # every message, warning and log line on stderr quotes files and the bus: no
    # control character of theirs reaches the terminal (canwatch.text)
    with printable_stderr():
        parser = build_parser()
        args = parser.parse_args(argv)
        commands = {
            "analyze": cmd_analyze,
            "demo": cmd_demo,
            "serve": cmd_serve,
            "export": cmd_export,
        }
        try:
            return commands[args.command](args)
        except UsageError as exc:
            print(f"canwatch: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        except BrokenPipeError:  # `canwatch analyze x.log | head`
            return 0
        except KeyboardInterrupt:
            return 130


if __name__ == "__main__":
    raise SystemExit(main())
