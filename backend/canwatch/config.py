"""Settings: what the monitor is told (every command) and what ``canwatch serve`` is told.

Nothing is read at import time. :class:`MonitorOptions` is the monitor's inputs (roster,
thresholds, bit rates, frame specs, DBC); ``analyze`` and ``export`` build it from their
flags, and :func:`canwatch.monitor.factory.build_monitor` takes it. :class:`Settings`
is a ``MonitorOptions`` plus the server's own settings, read from the environment when
it is built (``CANWATCH_PORT=8081``, ``CANWATCH_BUSES=socketcan:can0,socketcan:can1``,
...); the CLI passes its flags as keyword arguments, which win over the environment,
and the result goes to :func:`canwatch.api.app.create_app`. Tests build them directly.
"""

from __future__ import annotations

import ipaddress
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

_IFNAME_RE = re.compile(r"[^\s/=-][^\s/=]{0,14}")
DEMO_SOURCE_NOTE = "no source given: serving the built-in demo robot"


def _split_list(value: Any) -> Any:
    """Accept a JSON list or a comma-separated string for list settings from the env:
    ``CANWATCH_BUSES=socketcan:can0,slcan:/dev/ttyACM0@115200`` is what people type."""
    if isinstance(value, str):
        text = value.strip()
        if not text:
            return []
        if text.startswith("["):
            return json.loads(text)
        return [part.strip() for part in text.split(",") if part.strip()]
    return value


#: NetworkTables 4's port (WPILib)
NT4_PORT = 5810
_HOST_RE = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?")


@dataclass(frozen=True, slots=True)
class NtTarget:
    """Where the robot's NetworkTables server is: a team number or a host."""

    team: int | None
    host: str | None
    port: int

    @classmethod
    def parse(cls, text: str) -> NtTarget:
        """``TEAM``, ``HOST``, ``HOST:PORT``, ``[IPv6]:PORT``; ValueError says what is wrong."""
        value = text.strip()
        if not value:
            raise ValueError("empty: give a team number or a host")
        if value.isdigit():
            team = int(value)
            if not 1 <= team <= 25599:
                raise ValueError(f"team number out of range (1..25599): {value}")
            return cls(team, None, NT4_PORT)
        host, port = value, NT4_PORT
        if value.startswith("["):
            end = value.find("]")
            if end < 0:
                raise ValueError(f"unclosed [ in {value!r}")
            host, rest = value[1:end], value[end + 1 :]
            if rest:
                if not rest.startswith(":"):
                    raise ValueError(f"expected [HOST]:PORT, got {value!r}")
                port = _port(rest[1:])
            if not host or not re.fullmatch(r"[0-9A-Fa-f:.%a-z]+", host):
                raise ValueError(f"not an IPv6 address: {host!r}")
            return cls(None, host, port)
        if value.count(":") == 1:
            host, port_text = value.split(":")
            port = _port(port_text)
        elif ":" in value:
            raise ValueError(f"an IPv6 address needs brackets: [{value}]:{NT4_PORT}")
        if not _HOST_RE.fullmatch(host):
            raise ValueError(f"not a host name or address: {host!r}")
        return cls(None, host, port)

    def describe(self) -> str:
        if self.team is not None:
            return f"team {self.team}"
        host = f"[{self.host}]" if self.host and ":" in self.host else self.host
        return f"{host}:{self.port}"


def _port(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise ValueError(f"bad port: {text!r}")
    return int(text)


class ConfigError(ValueError):
    """An input the user gave cannot be used (a roster, frame spec, DBC, bus spec or log):
    the message is one line for the user."""


class MonitorOptions(BaseModel):
    """The monitor's inputs, the same for analyze, export and serve."""

    roster: Path | None = Field(default=None, description="TOML file of the expected devices")
    offline_after: float = Field(default=0.5, gt=0, le=60, allow_inf_nan=False)
    bitrate: int = Field(default=1_000_000, ge=10_000, le=16_000_000)
    data_bitrate: int | None = Field(default=None, ge=10_000, le=16_000_000)
    load_threshold: float = Field(
        default=80.0, gt=0, le=100, allow_inf_nan=False, description="percent"
    )
    brownout_warning: float = Field(
        default=7.0, gt=0, le=30, allow_inf_nan=False, description="battery volts: brownout warning"
    )
    brownout_critical: float = Field(
        default=6.3, gt=0, le=30, allow_inf_nan=False, description="battery volts: critical"
    )
    spec_dirs: list[Path] = Field(default_factory=list, description="more frame-spec folders")
    dbc: Annotated[list[Path], NoDecode] = Field(
        default_factory=list,
        description="DBC files or folders of them to decode frames with (one set; see decode/dbc.py)",
    )

    @field_validator("dbc", mode="before")
    @classmethod
    def _dbc_list(cls, value: Any) -> Any:
        # CANWATCH_DBC=rev/spark.dbc,redux/ (a comma list); one path alone still works
        if value is None:
            return []
        if isinstance(value, str | Path):
            return _split_list(str(value))
        return value


class Settings(BaseSettings, MonitorOptions):
    """Everything ``serve`` can be told; defaults are the pit-laptop defaults. The
    monitor's fields come from :class:`MonitorOptions` (``CANWATCH_ROSTER`` etc.)."""

    model_config = SettingsConfigDict(env_prefix="CANWATCH_", extra="ignore", validate_default=True)

    # ---------------------------------------------------------------- sources
    buses: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="live bus specs, e.g. socketcan:can0 or virtual:robot"
    )
    replay: Path | None = Field(default=None, description="a log to replay as if live")
    # allow_inf_nan=False: "nan" would otherwise be reported as out of range
    speed: float = Field(
        default=1.0,
        ge=0,
        le=1000,
        allow_inf_nan=False,
        description="replay speed, 1 = real time, 0 = max",
    )
    loop: bool = Field(default=False, description="restart the replay at its end")
    demo: bool = Field(default=False, description="serve the built-in simulated robot")
    default_bus: str = Field(default="can0", description="bus name for logs without one")

    # ---------------------------------------------------------------- server
    host: str = "127.0.0.1"
    port: int = Field(default=8080, ge=0, le=65535)  # 0: any free port (tests)
    token: str | None = Field(default=None, description="Bearer token for mutating endpoints")
    allowed_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="extra browser origins allowed (CORS and WebSocket)"
    )
    frontend_dist: Path | None = Field(
        default=None, description="built frontend; default frontend/dist"
    )
    max_body_bytes: int = Field(default=64 * 1024, ge=1024)
    # connection hygiene (canwatch.api.connections; docs/security.md lists every limit)
    max_header_bytes: int = Field(
        default=16 * 1024, ge=1024, le=1024 * 1024, description="request line + headers"
    )
    request_timeout: float = Field(
        default=10.0, gt=0, le=300, allow_inf_nan=False, description="a whole request, s"
    )
    keep_alive_timeout: int = Field(default=5, ge=1, le=300, description="idle keep-alive, s")
    write_stall_timeout: float = Field(
        default=30.0,
        gt=0,
        le=3600,
        allow_inf_nan=False,
        description="abort a response its reader stopped reading this long, s",
    )
    max_connections: int = Field(
        default=512, ge=16, le=65536, description="HTTP + WebSocket, lowered to the file limit"
    )
    max_connections_per_address: int = Field(default=32, ge=1, le=65536)
    loopback_reserved_connections: int = Field(
        default=16, ge=0, le=4096, description="connections only this machine may use"
    )

    # ---------------------------------------------------------------- recording
    record_dir: Path = Path("recordings")
    record: bool = Field(default=False, description="start recording when the server starts")
    export_temp_dir: Path | None = Field(
        default=None,
        description="where an export is written while it is sent (removed after); default "
        "the system's temp folder, never the recordings folder",
    )

    # ---------------------------------------------------------------- live view
    delta_hz: float = Field(default=10.0, ge=0.5, le=60, allow_inf_nan=False)
    frame_ring: int = Field(default=10_000, ge=100, le=1_000_000, description="raw frames kept")
    event_history: int = Field(
        default=10_000,
        ge=100,
        le=1_000_000,
        description="events kept for the dashboard and /api/events (the oldest go first, counted)",
    )
    ws_queue: int = Field(default=32, ge=2, le=4096, description="messages queued per client")
    ws_send_timeout: float = Field(
        default=10.0,
        gt=0,
        le=300,
        allow_inf_nan=False,
        description="disconnect a client stuck this long",
    )
    max_clients: int = Field(default=64, ge=1, le=4096)
    ws_client_bytes_per_s: int = Field(
        default=1024 * 1024,
        ge=64 * 1024,
        le=1024 * 1024 * 1024,
        description="bytes a second one WebSocket client is sent at most (its byte budget)",
    )
    max_clients_per_address: int = Field(
        default=8, ge=1, le=4096, description="WebSocket clients from one address"
    )
    loopback_reserved_clients: int = Field(
        default=4, ge=0, le=4096, description="WebSocket slots only this machine may use"
    )
    lean: bool = Field(
        default=False,
        description="smallest footprint beside a robot program (no numpy in the server); "
        "shows the same",
    )

    # ---------------------------------------------------------------- NetworkTables
    nt: str | None = Field(
        default=None,
        description="publish CAN health under /canwatch/ to the robot's NT4 server: "
        "TEAM, HOST or HOST:PORT (default port 5810); empty: off",
    )
    nt_events: bool = Field(default=False, description="also publish every event's text")

    # ---------------------------------------------------------------- bus health (Linux)
    # Every `socketcan:` bus is polled with `ip -details -statistics -json link show` (one
    # call for all; `... dev CHANNEL` for one it does not list: canwatch.sources.netlink);
    # nothing else is, unless listed in bus_health_extra (an interface read by another
    # program, or a test's fake `ip`).
    bus_health: bool = Field(
        default=True, description="poll the kernel's CAN controller state and error counters"
    )
    bus_health_ip: str = Field(
        default="ip", min_length=1, description="the iproute2 `ip` command (name or path)"
    )
    bus_health_extra: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="more buses to poll, BUS or BUS=INTERFACE (e.g. drive=can1)",
    )
    bus_health_interval: float = Field(
        default=1.0, ge=0.05, le=60, allow_inf_nan=False, description="seconds between polls"
    )
    bus_health_timeout: float = Field(
        default=2.0, gt=0, le=30, allow_inf_nan=False, description="kill a slower `ip` call"
    )

    @field_validator("nt", mode="before")
    @classmethod
    def _nt(cls, value: Any) -> Any:
        if isinstance(value, str):
            value = value.strip() or None  # CANWATCH_NT= turns it off
        if value is not None:
            NtTarget.parse(str(value))  # ValueError: one line for the user
        return value

    def nt_target(self) -> NtTarget | None:
        return NtTarget.parse(self.nt) if self.nt else None

    @field_validator("buses", "allowed_origins", "bus_health_extra", mode="before")
    @classmethod
    def _lists(cls, value: Any) -> Any:
        return _split_list(value)

    @field_validator("allowed_origins")
    @classmethod
    def _origins(cls, value: list[str]) -> list[str]:
        # Browsers send "scheme://host[:port]" with no path and no trailing slash.
        return [o.strip().rstrip("/").lower() for o in value if o.strip()]

    @field_validator("bus_health_extra")
    @classmethod
    def _health_extra(cls, value: list[str]) -> list[str]:
        for item in value:
            name, _, iface = item.partition("=")
            iface = iface.strip() if "=" in item else name.strip()
            # a Linux interface name: at most 15 bytes, no blanks or slashes
            if not name.strip() or not _IFNAME_RE.fullmatch(iface):
                raise ValueError(f"bad bus_health_extra entry {item!r}: expected BUS or BUS=IFACE")
        return [item.strip() for item in value]

    def bus_health_extra_map(self) -> dict[str, str]:
        """``bus_health_extra`` as bus name -> interface (the name itself when no ``=``)."""
        out: dict[str, str] = {}
        for item in self.bus_health_extra:
            name, _, iface = item.partition("=")
            out[name.strip()] = iface.strip() or name.strip()
        return out

    @property
    def has_source(self) -> bool:
        return bool(self.buses) or self.replay is not None or self.demo

    @property
    def loopback(self) -> bool:
        return is_loopback_host(self.host)


def is_loopback_host(host: str) -> bool:
    """True when ``host`` only accepts connections from this machine.

    A name other than ``localhost`` counts as reachable from the network: the bind
    address decides who can reach the mutating endpoints, so err toward asking for a token.
    """
    name = host.strip().strip("[]").lower()
    if name in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False
