"""Device payload decoding from frame-spec data (``shared/frc/frames/*.json``).

One engine for every device: a spec file describes one device model (device type +
manufacturer + model name) and its frames by api id; each frame lists signals with a
bit position, a length, a byte order, a type and a linear scale. Files are checked
against ``shared/schema/frames.schema.json`` plus semantic checks, then every frame is
compiled once into extractors (``int.from_bytes`` + shift + mask).

Bit numbering, for both byte orders (the DBC / cantools numbering): bit ``n`` is bit
``n % 8`` of ``d[n // 8]``, ``d[0]`` being the first payload byte on the wire::

    byte      d[0]                      d[1]                      d[2]
    bit   7  6  5  4  3  2  1  0 | 15 14 13 12 11 10  9  8 | 23 22 21 20 19 18 17 16

``little_endian`` (DBC ``@1``, Intel): ``start`` is the least significant bit and the
signal climbs: ``raw = int.from_bytes(d, "little") >> start & mask``. A 10-bit field
at start 4 takes bits 4-7 of d[0] (low) and bits 0-5 of d[1] (high)::

    d[0]: [ 3  2  1  0  .  .  .  . ]    d[1]: [ .  .  9  8  7  6  5  4 ]   (signal bit)

``big_endian`` (DBC ``@0``, Motorola): ``start`` is the MOST significant bit; the
signal runs down from bit ``start % 8`` to bit 0 of ``d[start // 8]``, then on from
bit 7 of the next byte, and ends on its least significant bit. CTRE PDP's
``b = (d1 & 0x3F) << 4 | d2 >> 4`` is big_endian start 13 (d1 bit 5), length 10::

    d[1]: [ .  .  9  8  7  6  5  4 ]    d[2]: [ 3  2  1  0  .  .  .  . ]   (signal bit)

Equivalently: load the bytes as a big-endian integer ``V`` of ``N`` bytes; the MSB of
a big_endian signal is bit ``8 * (N - 1 - start // 8) + start % 8`` of ``V``.

Value: ``raw`` (two's complement for ``int``, IEEE 754 bits for ``float``) ``* scale +
offset``; an integer signal whose scale and offset are JSON integers stays an ``int``;
``bool`` is ``raw != 0``; a raw value named in ``enum`` reads as that name. A float that
is not finite reads as ``"nan"``, ``"inf"`` or ``"-inf"`` so results stay JSON-safe.

A payload of the wrong length decodes the signals that fit and never raises.

Encoding, the inverse (the demo robot packs its payloads this way, so it and the
decoders share one layout, in :mod:`canwatch.decode.encode`): :meth:`FrameSpec.encoder` compiles a frame once per
payload length into a function ``values -> bytes``, raising, saturating or wrapping
values that do not fit their field.

Why one long module (~680 lines): the spec classes, their compiled extractors, the
registry that looks frames up and the loader whose semantic checks are those classes'
invariants (overlaps, lengths, enum ranges) change together whenever a signal type or
rule is added; the encoder, which only reads finished specs, lives apart.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Final, Literal

from canwatch.decode.can_id import decode_id
from canwatch.inputs import InputFileError, read_input_file
from canwatch.spec import shared_dir

if TYPE_CHECKING:  # imported when a spec is validated: analyze of built-ins never needs it
    import jsonschema

    from canwatch.decode.encode import Encoder, Overflow

Value = float | int | bool | str
ByteOrder = Literal["little_endian", "big_endian"]
SignalType = Literal["int", "uint", "float", "bool"]

MAX_FRAME_BYTES: Final = 64  # CAN FD


class FrameSpecError(ValueError):
    """A spec file is unreadable or wrong; the message names the file and field path,
    e.g. ``robot_specs/arm.json: frames[2].signals[0].length: must be 1..64``."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        super().__init__("\n".join(self.problems))


# --------------------------------------------------------------------------- specs


@dataclass(frozen=True, slots=True)
class SignalSpec:
    name: str
    start: int
    length: int
    byte_order: ByteOrder
    type: SignalType
    scale: float | int = 1
    offset: float | int = 0
    unit: str | None = None
    enum: Mapping[int, str] = field(default_factory=lambda: MappingProxyType({}))
    note: str | None = None

    @property
    def first_byte(self) -> int:
        """Payload byte holding the signal's first bit (LSB for LE, MSB for BE)."""
        return self.start // 8

    @property
    def last_byte(self) -> int:
        """The highest payload byte index the signal touches."""
        if self.byte_order == "little_endian":
            return (self.start + self.length - 1) // 8
        rest = self.length - (self.start % 8 + 1)  # bits after the MSB's byte
        return self.start // 8 + (0 if rest <= 0 else (rest + 7) // 8)

    def wire_bits(self) -> tuple[int, ...]:
        """Wire bit numbers (n = bit n % 8 of d[n // 8]) from LSB to MSB."""
        if self.byte_order == "little_endian":
            return tuple(range(self.start, self.start + self.length))
        bits: list[int] = []
        n = self.start
        for _ in range(self.length):
            bits.append(n)
            n = n - 1 if n % 8 else n + 15  # bit 0 of a byte -> bit 7 of the next
        return tuple(reversed(bits))


class _Extractor:
    """One signal, precompiled: which integer, shift, mask and conversion."""

    __slots__ = (
        "be",
        "enum",
        "hi",
        "integral",
        "kind",
        "mask",
        "name",
        "offset",
        "scale",
        "shift",
        "signbit",
    )

    def __init__(self, s: SignalSpec) -> None:
        self.name = s.name
        self.be = s.byte_order == "big_endian"
        self.hi = s.last_byte
        # LE: shift in int.from_bytes(d, "little"), the same for every length.
        # BE: LSB position in int.from_bytes(d[:hi + 1], "big"); add 8 * (N - 1 - hi)
        # for a payload of N bytes.
        if self.be:
            self.shift = 8 * (self.hi - s.first_byte) + s.start % 8 - s.length + 1
        else:
            self.shift = s.start
        self.mask = (1 << s.length) - 1
        self.signbit = 1 << (s.length - 1) if s.type == "int" else 0
        self.kind = {"uint": 0, "int": 0, "bool": 1, "float": 2 if s.length == 32 else 3}[s.type]
        self.scale = s.scale
        self.offset = s.offset
        self.integral = (
            s.type in ("int", "uint") and isinstance(s.scale, int) and isinstance(s.offset, int)
        )
        self.enum = dict(s.enum)


_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")


def _float(raw: int, kind: int) -> float:
    if kind == 2:
        return float(_F32.unpack(raw.to_bytes(4, "little"))[0])
    return float(_F64.unpack(raw.to_bytes(8, "little"))[0])


def _finite(x: float) -> Value:
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


@dataclass(frozen=True, slots=True, eq=False)
class FrameSpec:
    """One frame of one device model, compiled for decoding."""

    name: str
    device_type: int
    manufacturer: int
    model: str
    api_class: int
    api_index: int
    length: int | None
    period_ms: float | None
    period_max_ms: float | None
    enabled_by_default: bool | None
    periodic: bool
    signals: tuple[SignalSpec, ...]
    note: str | None = None
    path: str = ""
    _ex: tuple[_Extractor, ...] = field(default=(), init=False, repr=False)
    _le: bool = field(default=False, init=False, repr=False)
    _be: bool = field(default=False, init=False, repr=False)
    _encoders: dict[tuple[int, str, frozenset[str]], Encoder] = field(
        default_factory=dict, init=False, repr=False
    )

    def __post_init__(self) -> None:
        ex = tuple(_Extractor(s) for s in self.signals)
        object.__setattr__(self, "_ex", ex)
        object.__setattr__(self, "_le", any(not e.be for e in ex))
        object.__setattr__(self, "_be", any(e.be for e in ex))

    @property
    def api_id(self) -> int:
        return self.api_class << 4 | self.api_index

    def units(self) -> dict[str, str]:
        return {s.name: s.unit for s in self.signals if s.unit}

    def decode_raw(self, data: bytes) -> dict[str, int]:
        """Raw field values (before sign, float, scale): the signals that fit."""
        n = len(data)
        vle = int.from_bytes(data, "little") if self._le else 0
        vbe = int.from_bytes(data, "big") if self._be else 0
        out: dict[str, int] = {}
        for e in self._ex:
            if e.hi >= n:
                continue
            out[e.name] = (
                vbe >> (e.shift + 8 * (n - 1 - e.hi)) if e.be else vle >> e.shift
            ) & e.mask
        return out

    def decode(self, data: bytes) -> dict[str, Value]:
        """Physical values of the signals that fit in ``data`` (never raises)."""
        n = len(data)
        vle = int.from_bytes(data, "little") if self._le else 0
        vbe = int.from_bytes(data, "big") if self._be else 0
        out: dict[str, Value] = {}
        for e in self._ex:
            if e.hi >= n:
                continue
            raw = (vbe >> (e.shift + 8 * (n - 1 - e.hi)) if e.be else vle >> e.shift) & e.mask
            if e.enum and raw in e.enum:
                out[e.name] = e.enum[raw]
            elif e.kind == 1:
                out[e.name] = raw != 0
            elif e.kind == 0:
                if raw & e.signbit:
                    raw -= e.signbit << 1
                out[e.name] = (
                    raw * e.scale + e.offset
                    if e.integral
                    else _finite(raw * float(e.scale) + e.offset)
                )
            else:
                out[e.name] = _finite(_float(raw, e.kind) * e.scale + e.offset)
        return out

    def encoder(
        self, length: int | None = None, *, overflow: Overflow = "raise", wrap: Iterable[str] = ()
    ) -> Encoder:
        """This frame compiled for encoding: ``encoder(...)(values) -> bytes``, cached
        per arguments, so a caller that makes many payloads compiles once.

        ``values`` maps signal names to physical values, the kinds :meth:`decode`
        returns (numbers, bools, enum names, ``"nan"``/``"inf"``/``"-inf"`` for
        floats); a signal not given is 0, an unknown name raises ``ValueError``. The
        raw value is ``round((value - offset) / scale)`` (exact integer arithmetic for
        an int value when scale and offset are integers; two's complement for ``int``)
        or the IEEE 754 bits of ``(value - offset) / scale`` for ``float``.

        ``length``: payload bytes; default the spec's length, else the shortest that
        holds every signal; a given signal past it raises :class:`~canwatch.decode.encode.PayloadOverflowError`.
        ``overflow``: what a raw value outside its field does (:data:`Overflow`), for
        every signal except those named in ``wrap`` (counters), which roll over.
        Signals that overlap (no built-in spec has any): the later one given wins."""
        size = length if length is not None else (self.length or self._min_length())
        key = (size, overflow, frozenset(wrap))
        enc = self._encoders.get(key)
        if enc is None:
            # Imported here: the encoder module builds on this one (the demo encodes,
            # the monitor only decodes).
            from canwatch.decode.encode import compile_encoder

            enc = self._encoders[key] = compile_encoder(self, size, overflow, key[2])
        return enc

    def encode(
        self,
        values: Mapping[str, Value],
        length: int | None = None,
        *,
        overflow: Overflow = "raise",
    ) -> bytes:
        """Inverse of :meth:`decode` (demo traffic, round trips); missing signals are 0.

        Raises ``ValueError`` when a value does not fit its field (unless ``overflow``
        says otherwise) and :class:`~canwatch.decode.encode.PayloadOverflowError` when a given signal lies past
        the payload's end."""
        return self.encoder(length, overflow=overflow)(values)

    def _min_length(self) -> int:
        return max((s.last_byte + 1 for s in self.signals), default=0)


@dataclass(frozen=True, slots=True)
class DeviceSpec:
    """One spec file: one device model's frames."""

    path: str
    source: str
    revision: str
    device_type: int
    manufacturer: int
    model: str
    models: tuple[str, ...]
    frames: tuple[FrameSpec, ...]
    note: str | None = None

    def names(self) -> tuple[str, ...]:
        return (self.model, *self.models)

    def matches_model(self, model: str) -> bool:
        want = model.casefold()
        return any(n.casefold() == want for n in self.names())

    def frame(self, api_id: int) -> FrameSpec | None:
        for f in self.frames:
            if f.api_id == api_id:
                return f
        return None


# --------------------------------------------------------------------------- registry


class FrameSpecRegistry:
    """All loaded device specs, looked up by (device type, manufacturer, api id).

    Several models may share a device type + manufacturer + api id (SPARK firmware 24
    status 0 and firmware 25's legacy status 0 are both 0x060): pass ``model`` (from
    :func:`canwatch.decode.model.guess_model` or the roster) to pick one. Without a
    model, or with a model no spec knows, an api id that only one model defines is
    used; an ambiguous one gives ``None``. A model that a spec knows uses that spec's
    frames only.
    """

    def __init__(self, devices: Iterable[DeviceSpec]) -> None:
        # later devices (user spec dirs) first, so they win among candidates
        self.devices: tuple[DeviceSpec, ...] = tuple(reversed(tuple(devices)))
        index: dict[tuple[int, int, int], list[FrameSpec]] = {}
        by_pair: dict[tuple[int, int], list[DeviceSpec]] = {}
        for dev in self.devices:
            by_pair.setdefault((dev.device_type, dev.manufacturer), []).append(dev)
            for f in dev.frames:
                index.setdefault((dev.device_type, dev.manufacturer, f.api_id), []).append(f)
        self._index = {k: tuple(v) for k, v in index.items()}
        self._by_pair = {k: tuple(v) for k, v in by_pair.items()}

    @property
    def revision(self) -> str:
        return "; ".join(f"{Path(d.path).stem} {d.revision}" for d in reversed(self.devices))

    def device_specs(self, device_type: int, manufacturer: int) -> tuple[DeviceSpec, ...]:
        return self._by_pair.get((device_type, manufacturer), ())

    def device_spec(
        self, device_type: int, manufacturer: int, model: str | None
    ) -> DeviceSpec | None:
        """The spec whose model (or alias) is ``model``, else the only one for the pair."""
        specs = self.device_specs(device_type, manufacturer)
        if model is not None:
            for d in specs:
                if d.matches_model(model):
                    return d
        return specs[0] if len(specs) == 1 else None

    def candidates(self, device_type: int, manufacturer: int, api_id: int) -> tuple[FrameSpec, ...]:
        return self._index.get((device_type, manufacturer, api_id), ())

    def frame_for(
        self, device_type: int, manufacturer: int, api_id: int, model: str | None = None
    ) -> FrameSpec | None:
        found = self.candidates(device_type, manufacturer, api_id)
        if not found:
            return None
        if model is not None:
            for d in self.device_specs(device_type, manufacturer):
                if d.matches_model(model):
                    return d.frame(api_id)
        return found[0] if len(found) == 1 else None

    def frame_for_id(self, arbitration_id: int, model: str | None = None) -> FrameSpec | None:
        f = decode_id(arbitration_id)
        return self.frame_for(f.device_type, f.manufacturer, f.api_id, model)

    def decode(
        self,
        device_type: int,
        manufacturer: int,
        api_id: int,
        data: bytes,
        model: str | None = None,
    ) -> dict[str, Value]:
        """Decoded signals; ``{}`` for an unknown / ambiguous frame or one with no layout."""
        spec = self.frame_for(device_type, manufacturer, api_id, model)
        return spec.decode(data) if spec else {}

    def units(
        self, device_type: int, manufacturer: int, api_id: int, model: str | None = None
    ) -> dict[str, str]:
        spec = self.frame_for(device_type, manufacturer, api_id, model)
        return spec.units() if spec else {}

    def expected_period_ms(
        self, device_type: int, manufacturer: int, api_id: int, model: str | None = None
    ) -> float | None:
        """Default period of a periodic frame; ``None`` when unknown, not periodic or
        ambiguous (models disagree)."""
        spec = self.frame_for(device_type, manufacturer, api_id, model)
        return spec.period_ms if spec and spec.periodic else None

    def period_range_ms(
        self, device_type: int, manufacturer: int, api_id: int, model: str | None = None
    ) -> tuple[float, float] | None:
        """(shortest, longest) normal period: ``period_ms`` .. ``period_max_ms`` (the
        same twice when the source gives one number)."""
        spec = self.frame_for(device_type, manufacturer, api_id, model)
        if spec is None or not spec.periodic or spec.period_ms is None:
            return None
        return spec.period_ms, spec.period_max_ms or spec.period_ms


# --------------------------------------------------------------------------- loading


def builtin_frames_dir() -> Path:
    return shared_dir() / "frc" / "frames"


@lru_cache(maxsize=1)
def _validator() -> jsonschema.Draft202012Validator:
    import jsonschema

    schema_path = shared_dir() / "schema" / "frames.schema.json"
    with schema_path.open(encoding="utf-8") as f:
        schema = json.load(f)
    return jsonschema.Draft202012Validator(schema)


def _field_path(parts: Iterable[str | int]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def _humanize(err: jsonschema.ValidationError) -> str:
    v, sch = err.validator, err.schema if isinstance(err.schema, dict) else {}
    if v in ("minimum", "maximum", "exclusiveMinimum") and "minimum" in sch and "maximum" in sch:
        return f"must be {sch['minimum']}..{sch['maximum']}"
    if v == "minimum":
        return f"must be >= {err.validator_value}"
    if v == "maximum":
        return f"must be <= {err.validator_value}"
    if v == "exclusiveMinimum":
        return f"must be > {err.validator_value}"
    if v == "enum":
        choices: list[Any] = list(err.validator_value)  # type: ignore[arg-type]
        return "must be one of " + ", ".join(json.dumps(x) for x in choices)
    if v == "type":
        t = err.validator_value
        return "must be " + (" or ".join(t) if isinstance(t, list) else str(t))
    if v == "pattern":
        return f"must match {err.validator_value} (got {json.dumps(err.instance)})"
    if v == "required":
        return err.message.replace(" is a required property", ": missing required field")
    if v == "additionalProperties":
        return "unknown field: " + err.message.split("(")[-1].rstrip(")")
    return err.message


def _schema_problems(label: str, doc: Any) -> list[str]:
    errors = sorted(_validator().iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    out = []
    for e in errors:
        path = list(e.absolute_path)
        if e.validator == "required":
            missing = e.message.split("'")[1] if "'" in e.message else ""
            out.append(f"{label}: {_field_path([*path, missing])}: missing required field")
        else:
            out.append(f"{label}: {_field_path(path)}: {_humanize(e)}")
    return out


def _semantic_problems(label: str, doc: dict[str, Any]) -> list[str]:
    out: list[str] = []
    seen_api: dict[int, int] = {}
    seen_name: dict[str, int] = {}
    for i, fr in enumerate(doc["frames"]):
        at = f"{label}: frames[{i}]"
        api = fr["api_class"] << 4 | fr["api_index"]
        if api in seen_api:
            out.append(f"{at}: api 0x{api:03X} already defined by frames[{seen_api[api]}]")
        seen_api.setdefault(api, i)
        if fr["name"] in seen_name:
            out.append(f"{at}.name: duplicate frame name {fr['name']!r}")
        seen_name.setdefault(fr["name"], i)
        if "api_hex" in fr and int(fr["api_hex"], 16) != api:
            out.append(
                f"{at}.api_hex: {fr['api_hex']} disagrees with api_class {fr['api_class']} "
                f"/ api_index {fr['api_index']} (0x{api:03X})"
            )
        if (
            "period_max_ms" in fr
            and fr["period_ms"] is not None
            and fr["period_max_ms"] < fr["period_ms"]
        ):
            out.append(f"{at}.period_max_ms: must be >= period_ms")
        size = fr["length"] if fr["length"] is not None else MAX_FRAME_BYTES
        names: set[str] = set()
        for j, sg in enumerate(fr["signals"]):
            sat = f"{at}.signals[{j}]"
            if sg["name"] in names:
                out.append(f"{sat}.name: duplicate signal name {sg['name']!r}")
            names.add(sg["name"])
            if sg["type"] == "float" and sg["length"] not in (32, 64):
                out.append(f"{sat}.length: a float must be 32 or 64 bits")
            if sg["type"] == "bool" and sg["length"] != 1:
                out.append(f"{sat}.length: a bool must be 1 bit")
            if sg.get("scale", 1) == 0:
                out.append(f"{sat}.scale: must not be 0")
            spec = _signal(sg)
            if spec.last_byte >= size:
                out.append(
                    f"{sat}.start: the signal reaches byte {spec.last_byte}, beyond a "
                    f"{size}-byte frame"
                )
            for key in sg.get("enum", {}):
                raw = int(key)
                lo = -(1 << (sg["length"] - 1)) if sg["type"] == "int" else 0
                hi = (1 << (sg["length"] - 1 if sg["type"] == "int" else sg["length"])) - 1
                if not lo <= raw <= hi:
                    out.append(f"{sat}.enum.{key}: value does not fit in {sg['length']} bits")
    return out


def _signal(sg: dict[str, Any]) -> SignalSpec:
    enum = {int(k) & ((1 << sg["length"]) - 1): v for k, v in sg.get("enum", {}).items()}
    return SignalSpec(
        name=sg["name"],
        start=sg["start"],
        length=sg["length"],
        byte_order=sg["byte_order"],
        type=sg["type"],
        scale=sg.get("scale", 1),
        offset=sg.get("offset", 0),
        unit=sg.get("unit") or None,
        enum=MappingProxyType(enum),
        note=sg.get("note"),
    )


def _label(path: Path) -> str:
    return str(path)


def parse_device_spec(doc: Any, label: str, schema: bool = True) -> DeviceSpec:
    """Validate one spec document (schema + semantic checks) and compile it.

    ``schema=False`` skips the JSON Schema pass (the built-in files, which the tests
    check against the schema; it saves about 0.1 s of every start-up)."""
    problems = _schema_problems(label, doc) if schema else []
    if not problems:
        problems = _semantic_problems(label, doc)
    if problems:
        raise FrameSpecError(problems)
    frames = tuple(
        FrameSpec(
            name=fr["name"],
            device_type=doc["device_type"],
            manufacturer=doc["manufacturer"],
            model=doc["model"],
            api_class=fr["api_class"],
            api_index=fr["api_index"],
            length=fr["length"],
            period_ms=None if fr["period_ms"] is None else float(fr["period_ms"]),
            period_max_ms=float(fr["period_max_ms"]) if "period_max_ms" in fr else None,
            enabled_by_default=fr["enabled_by_default"],
            periodic=fr["periodic"],
            signals=tuple(_signal(sg) for sg in fr["signals"]),
            note=fr.get("note"),
            path=label,
        )
        for fr in doc["frames"]
    )
    return DeviceSpec(
        path=label,
        source=doc["source"],
        revision=doc["revision"],
        device_type=doc["device_type"],
        manufacturer=doc["manufacturer"],
        model=doc["model"],
        models=tuple(doc.get("models", ())),
        frames=frames,
        note=doc.get("note"),
    )


def load_device_spec(path: Path, schema: bool = True) -> DeviceSpec:
    label = _label(path)
    try:
        text = read_input_file(path, "frame spec").decode("utf-8")
    except InputFileError as e:
        raise FrameSpecError([str(e)]) from None
    except UnicodeDecodeError as e:
        raise FrameSpecError([f"{label}: not UTF-8 text ({e.reason})"]) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise FrameSpecError(
            [f"{label}: line {e.lineno} column {e.colno}: invalid JSON: {e.msg}"]
        ) from e
    except RecursionError:  # arrays or objects nested thousands deep
        raise FrameSpecError([f"{label}: invalid JSON: nested too deeply"]) from None
    return parse_device_spec(doc, label, schema)


def load_spec_dir(directory: Path, schema: bool = True) -> list[DeviceSpec]:
    """Every ``*.json`` in ``directory`` (sorted by name); all problems reported at once."""
    if not directory.is_dir():
        raise FrameSpecError([f"{_label(directory)}: not a directory"])
    devices: list[DeviceSpec] = []
    problems: list[str] = []
    seen: dict[tuple[int, int, str], str] = {}
    for path in sorted(directory.glob("*.json")):
        try:
            dev = load_device_spec(path, schema)
        except FrameSpecError as e:
            problems.extend(e.problems)
            continue
        key = (dev.device_type, dev.manufacturer, dev.model.casefold())
        if key in seen:
            problems.append(
                f"{dev.path}: model: {dev.model!r} (device_type {dev.device_type}, "
                f"manufacturer {dev.manufacturer}) is already defined by {seen[key]}"
            )
            continue
        seen[key] = dev.path
        devices.append(dev)
    if problems:
        raise FrameSpecError(problems)
    return devices


def _merge(groups: Iterable[list[DeviceSpec]]) -> list[DeviceSpec]:
    """Later groups override earlier ones per (device_type, manufacturer, model)."""
    merged: dict[tuple[int, int, str], DeviceSpec] = {}
    for group in groups:
        for dev in group:
            key = (dev.device_type, dev.manufacturer, dev.model.casefold())
            merged.pop(key, None)
            merged[key] = dev
    return list(merged.values())


@lru_cache(maxsize=8)
def _load(dirs: tuple[Path, ...]) -> FrameSpecRegistry:
    builtin = load_spec_dir(builtin_frames_dir(), schema=False)
    return FrameSpecRegistry(_merge([builtin, *(load_spec_dir(d) for d in dirs)]))


def load_frame_specs(dirs: Sequence[Path] = ()) -> FrameSpecRegistry:
    """The built-in specs (``shared/frc/frames``) plus user ``--spec-dir`` folders.

    A user file with the same device type, manufacturer and model as a built-in one
    replaces it; other user files add models. Cached per list of folders. Raises
    :class:`FrameSpecError` naming every bad file and field."""
    return _load(tuple(Path(d) for d in dirs))
