"""The one decoder set every path uses: DBC messages, then frame specs, by one precedence.

The report, ``analyze --signals``, every export, REST, the WebSocket and ``serve`` all
decode a frame through :meth:`Decoders.lookup`, so a ``--dbc`` or ``--spec-dir`` means
the same thing everywhere. Precedence, highest first; the first layer that knows a
frame decodes all of it (signals are never mixed from two layers):

1. **DBC messages** (every ``--dbc`` file and folder, one set: a frame id defined
   twice is an error naming both places), matched as :mod:`canwatch.decode.dbc` says
   (exact id, then the device-0 message of the same type + manufacturer + api);
2. **frame specs from ``--spec-dir``** folders (a file with the same device type,
   manufacturer and model as a built-in one replaces it; a later folder wins);
3. **built-in frame specs** (``shared/frc/frames``).

Why DBCs first: a DBC is the user naming one frame id exactly (a vendor's file for
its own device, a team's file for its own messages); the specs are canwatch's
knowledge of whole device models.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from canwatch.decode.can_id import decode_id
from canwatch.decode.signals import FrameSpec, FrameSpecRegistry, Value

if TYPE_CHECKING:
    from canwatch.decode.dbc import DbcDecoder

SignalKind = Literal["boolean", "double", "string"]


@dataclass(frozen=True, slots=True)
class FrameDecoder:
    """How one frame id decodes: its name, its signals' units and export kinds, and
    where that came from (a DBC file or a spec file)."""

    name: str
    source: str  # "dbc" or "spec"
    path: str
    units: dict[str, str]
    kinds: dict[str, SignalKind]
    _spec: FrameSpec | None
    _dbc: DbcDecoder | None
    _arbitration_id: int
    _extended: bool

    def decode(self, data: bytes) -> dict[str, Value]:
        if self._spec is not None:
            return self._spec.decode(data)
        assert self._dbc is not None
        return self._dbc.decode(self._arbitration_id, data, self._extended)


def _spec_kinds(spec: FrameSpec) -> dict[str, SignalKind]:
    kinds: dict[str, SignalKind] = {}
    for sg in spec.signals:
        kinds[sg.name] = "string" if sg.enum else "boolean" if sg.type == "bool" else "double"
    return kinds


#: decoders remembered at most (a bus of random ids asks for many)
LOOKUP_MEMO = 4096


class Decoders:
    """DBC messages over frame specs (see the module docstring)."""

    def __init__(self, specs: FrameSpecRegistry, dbc: DbcDecoder | None = None) -> None:
        self.specs = specs
        self.dbc = dbc if dbc is not None and len(dbc) else None
        self._spec_decoders: dict[int, FrameDecoder] = {}
        # (id, extended, model) -> decoder: the layers are fixed once built, and the live
        # server asks for each api's decoder once a second
        self._found: dict[tuple[int, bool, str | None], FrameDecoder | None] = {}

    def lookup(
        self, arbitration_id: int, extended: bool = True, model: str | None = None
    ) -> FrameDecoder | None:
        """The decoder of a frame; None when no layer knows it (or it has no signals)."""
        key = (arbitration_id, extended, model)
        memo = self._found
        if key in memo:
            return memo[key]
        if len(memo) >= LOOKUP_MEMO:
            memo.clear()
        found = memo[key] = self._lookup(arbitration_id, extended, model)
        return found

    def _lookup(
        self, arbitration_id: int, extended: bool, model: str | None
    ) -> FrameDecoder | None:
        dbc = self.dbc
        if dbc is not None:
            entry = dbc.entry_for(arbitration_id, extended)
            if entry is not None and entry.message.signals:
                return FrameDecoder(
                    str(entry.message.name),
                    "dbc",
                    entry.path,
                    dbc.units(arbitration_id, extended),
                    dbc.signal_kinds(arbitration_id, extended),
                    None,
                    dbc,
                    arbitration_id,
                    extended,
                )
        if not extended:
            return None
        f = decode_id(arbitration_id)
        spec = self.specs.frame_for(f.device_type, f.manufacturer, f.api_id, model)
        if spec is None or not spec.signals:
            return None
        found = self._spec_decoders.get(id(spec))
        if found is None:
            found = FrameDecoder(
                spec.name, "spec", spec.path, spec.units(), _spec_kinds(spec), spec, None, 0, True
            )
            self._spec_decoders[id(spec)] = found
        return found

    def decode(
        self, arbitration_id: int, data: bytes, extended: bool = True, model: str | None = None
    ) -> tuple[dict[str, Value], dict[str, str]]:
        """(signals, units) of one payload; ``({}, {})`` when no layer knows the frame."""
        decoder = self.lookup(arbitration_id, extended, model)
        if decoder is None:
            return {}, {}
        values = decoder.decode(data)
        return values, decoder.units if values else {}
