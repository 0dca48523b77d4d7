"""Payload encoding from frame-spec data: the inverse of :mod:`canwatch.decode.signals`.

The demo robot packs its payloads here, with the same :class:`~canwatch.decode.signals.FrameSpec`
the monitor decodes with, so the demo and the decoders cannot disagree on a layout.
:meth:`FrameSpec.encoder <canwatch.decode.signals.FrameSpec.encoder>` compiles a frame once per
payload length (cached on the frame) through :func:`compile_encoder`; the bit numbering is the
decoder's (see that module's docstring).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import partial
from typing import Any, Final, Literal

from canwatch.decode.signals import _F32, _F64, FrameSpec, SignalSpec, Value

#: What a raw value outside its field does when encoding: raise ``ValueError``, clamp
#: to the field's range (a device reporting a reading beyond its range) or keep the low
#: bits (a counter rolling over; integer signals only).
Overflow = Literal["raise", "saturate", "wrap"]
_Converter = Callable[[Value], int]

_FLT_MAX: Final = float(_F32.unpack(b"\xff\xff\x7f\x7f")[0])
_NON_FINITE: Final = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


class PayloadOverflowError(ValueError, OverflowError):
    """A signal given to the encoder lies (partly) past the end of the payload.

    A ``ValueError`` like every other encoding problem, and an ``OverflowError`` like
    ``int.to_bytes`` raises for a value too wide for its bytes."""


#: A compiled encoder: physical values by signal name -> payload bytes.
Encoder = Callable[[Mapping[str, Value]], bytes]

_MISSING: Final = object()


@dataclass(frozen=True, slots=True)
class _Field:
    """One signal placed in a payload of a given length."""

    signal: SignalSpec
    mode: Overflow
    conv: _Converter  # value -> raw << shift, every case (the generated code's slow path)
    shift: int  # LSB position in int.from_bytes(payload, "big" if be else "little")
    be: bool
    keep_le: int  # ~ the signal's bits, little-endian integer
    keep_be: int  # ~ the signal's bits, big-endian integer
    fits: bool


def compile_encoder(
    frame: FrameSpec, length: int, overflow: Overflow, wrap: frozenset[str]
) -> Encoder:
    """See :meth:`FrameSpec.encoder`."""
    by_name = {s.name: s for s in frame.signals}
    for w in sorted(wrap):
        if w not in by_name or by_name[w].type not in ("int", "uint"):
            raise ValueError(f"{frame.name}: wrap: {w!r} is not an integer signal")
    fields: list[_Field] = []
    seen, orders, overlap = 0, set(), False
    for s in frame.signals:
        where = f"{frame.name}.{s.name}"
        mode: Overflow = "wrap" if s.name in wrap else overflow
        if s.last_byte >= length:
            fields.append(_Field(s, mode, _past_end(where, length), 0, False, -1, -1, False))
            continue
        be = s.byte_order == "big_endian"
        bits = s.wire_bits()  # LSB first
        le_mask = sum(1 << b for b in bits)
        be_mask = sum(1 << (8 * (length - 1 - b // 8) + b % 8) for b in bits)
        overlap = overlap or bool(seen & le_mask)
        seen |= le_mask
        orders.add(be)
        shift = 8 * (length - 1 - bits[0] // 8) + bits[0] % 8 if be else bits[0]
        conv = _converter(s, mode, where, shift)
        fields.append(_Field(s, mode, conv, shift, be, ~le_mask, ~be_mask, True))
    if overlap or len(orders) > 1:
        return _general_encoder(frame.name, length, fields)
    return _generated_encoder(frame.name, length, "big" if orders == {True} else "little", fields)


def _general_encoder(name: str, length: int, fields: Sequence[_Field]) -> Encoder:
    """Mixed byte orders or overlapping signals: a loop, the later signal winning."""
    by_name = {f.signal.name: f for f in fields}

    def encode(values: Mapping[str, Value]) -> bytes:
        vle = vbe = 0
        for key, value in values.items():
            f = by_name.get(key)
            if f is None:
                raise ValueError(f"{name}: no signal {key!r}")
            raw = f.conv(value)
            vle &= f.keep_le  # clear what an earlier, overlapping signal set
            vbe &= f.keep_be
            if f.be:
                vbe |= raw
            else:
                vle |= raw
        n = length
        return (vle | int.from_bytes(vbe.to_bytes(n, "big"), "little")).to_bytes(n, "little")

    return encode


def _generated_encoder(
    name: str, length: int, order: Literal["little", "big"], fields: Sequence[_Field]
) -> Encoder:
    """One byte order, no overlaps (every built-in frame): a straight-line function
    generated once per frame and length, as ``dataclasses`` generates ``__init__``.

    Per signal given, the common case (a float in range, an int in a field with no
    scale, a bool) is inline; anything else (enum names, NaN, out of range, ints that
    need exact arithmetic, floats) goes through the signal's converter, which is the
    reference behaviour. The source holds only numbers and ``repr``'d signal names."""
    known = frozenset(f.signal.name for f in fields)
    env: dict[str, Any] = {"_MISSING": _MISSING, "_unknown": partial(_unknown, name, known)}
    env |= {"_from_bytes": int.from_bytes, "_f32": _F32.pack, "_f64": _F64.pack}
    src = ["def encode(values):", "    get = values.get", "    v = n = 0"]
    for k, f in enumerate(fields):
        env[f"c{k}"] = f.conv
        src += [f"    x = get({f.signal.name!r}, _MISSING)", "    if x is not _MISSING:"]
        src += ["        n += 1", *("        " + line for line in _inline(f, f"c{k}"))]
    src += ["    if n != len(values):", "        _unknown(values)"]
    src += [f"    return v.to_bytes({length}, {order!r})"]
    exec(compile("\n".join(src), f"<encoder {name}>", "exec"), env)
    encode: Encoder = env["encode"]
    return encode


def _inline(f: _Field, conv: str) -> list[str]:
    """Source lines that OR signal ``f``'s raw value for ``x`` into ``v``."""
    s = f.signal
    if not f.fits:
        return [f"v |= {conv}(x)"]
    scale, offset = s.scale, s.offset
    if not (math.isfinite(scale) and math.isfinite(offset)):
        return [f"v |= {conv}(x)"]
    # (x - 0) / 1 == x for every float, so skipping them keeps the converter's results.
    expr = "x" if offset == 0 else f"(x - {offset!r})"
    expr = expr if scale == 1 else f"{expr} / {scale!r}"
    shifted = "" if f.shift == 0 else f" << {f.shift}"
    if s.type == "float":
        pack = "_f32" if s.length == 32 else "_f64"
        return [
            "if x.__class__ is float:",
            "    try:",
            f"        v |= _from_bytes({pack}({expr}), 'little'){shifted}",
            "    except OverflowError:",  # beyond float32: the converter saturates or raises
            f"        v |= {conv}(x)",
            "else:",
            f"    v |= {conv}(x)",
        ]
    if s.type == "bool":
        return [
            "if x is True:",
            f"    v |= {1 << f.shift}",
            "elif x is not False:",
            f"    v |= {conv}(x)",
        ]
    mask = (1 << s.length) - 1
    lo, hi = (-(1 << (s.length - 1)), (mask >> 1)) if s.type == "int" else (0, mask)

    def place(var: str) -> str:
        # In range and unsigned, raw == raw & mask; otherwise mask (two's complement, or
        # a counter rolling over).
        out = var if lo == 0 and f.mode != "wrap" else f"({var} & {mask})"
        return out + shifted

    out = [
        "if x.__class__ is float:",
        "    try:",
        f"        r = round({expr})",
        "    except (OverflowError, ValueError):",  # inf, NaN
        f"        v |= {conv}(x)",
        "    else:",
    ]
    if f.mode == "wrap":
        out += [f"        v |= {place('r')}"]
    else:
        out += [f"        if {lo} <= r <= {hi}:", f"            v |= {place('r')}", "        else:"]
        out += [f"            v |= {conv}(x)"]
    plain = isinstance(scale, int) and isinstance(offset, int) and scale == 1 and offset == 0
    if plain:
        check = "" if f.mode == "wrap" else f" and {lo} <= x <= {hi}"
        out += [f"elif x.__class__ is int{check}:", f"    v |= {place('x')}"]
    return [*out, "else:", f"    v |= {conv}(x)"]


def _unknown(name: str, known: frozenset[str], values: Mapping[str, Value]) -> None:
    bad = next(k for k in values if k not in known)
    raise ValueError(f"{name}: no signal {bad!r}")


def _past_end(where: str, length: int) -> _Converter:
    def conv(_value: Value) -> int:
        raise PayloadOverflowError(f"{where}: does not fit in {length} bytes")

    return conv


def _converter(s: SignalSpec, mode: Overflow, where: str, shift: int) -> _Converter:
    """``value -> raw << shift`` for one signal, raw masked to the field."""
    names = {name: raw for raw, name in s.enum.items()}  # enum keys are already masked

    def named(value: Value) -> int:
        raw = names.get(value) if isinstance(value, str) else None
        if raw is None:
            raise ValueError(f"{where}={value!r}: not a number or a name in the signal's enum")
        return raw << shift

    if s.type == "bool":
        bit = 1 << shift

        def bool_raw(value: Value) -> int:
            if value is True:
                return bit
            if isinstance(value, str):
                return named(value)
            return bit if value else 0

        return bool_raw
    scale, offset = s.scale, s.offset
    width = s.length
    saturate = mode == "saturate"
    if s.type == "float":
        packer = _F32 if width == 32 else _F64

        def float_raw(value: Value) -> int:
            if isinstance(value, str):
                if value not in _NON_FINITE:
                    return named(value)
                value = _NON_FINITE[value]
            try:
                x = (value - offset) / scale
            except OverflowError:  # an int too large for any float
                raise ValueError(f"{where}={value} does not fit in {width} bits") from None
            try:
                return int.from_bytes(packer.pack(x), "little") << shift
            except OverflowError:  # finite but beyond float32's range
                if not saturate:
                    raise ValueError(f"{where}={value} does not fit in {width} bits") from None
                return int.from_bytes(packer.pack(math.copysign(_FLT_MAX, x)), "little") << shift

        return float_raw
    mask = (1 << width) - 1
    lo = -(1 << (width - 1)) if s.type == "int" else 0
    hi = (1 << (width - 1)) - 1 if s.type == "int" else mask
    exact = isinstance(scale, int) and isinstance(offset, int)
    iscale, ioffset = (int(scale), int(offset)) if exact else (1, 0)
    check = mode != "wrap"

    def slow(value: Value) -> int:
        """Anything but a float (or int) in range: enum names, exact ints, overflow."""
        raw: int
        if isinstance(value, str):
            return named(value)
        if exact and isinstance(value, int):  # integer arithmetic: exact at any width
            n = value - ioffset
            raw = n if iscale == 1 else round(Fraction(n, iscale))
        else:
            try:
                raw = round((value - offset) / scale)
            except OverflowError:  # infinite, or an int too large for a float
                if not saturate:
                    raise ValueError(f"{where}={value} does not fit in {width} bits") from None
                raw = hi if (value > offset) == (scale > 0) else lo
            except ValueError:  # NaN
                raise ValueError(f"{where}={value} has no raw value") from None
        if check and not lo <= raw <= hi:
            if not saturate:
                raise ValueError(f"{where}={value} (raw {raw}) does not fit in {width} bits")
            raw = lo if raw < lo else hi
        return (raw & mask) << shift

    plain = exact and iscale == 1 and ioffset == 0  # raw == value for an int

    def int_raw(value: Value) -> int:
        # The hot paths (a float in range; an int in range of a plain field) in a few
        # operations; everything else in slow().
        cls = value.__class__
        if cls is float:
            try:
                raw = round((value - offset) / scale)  # type: ignore[operator]
            except (OverflowError, ValueError):  # inf, NaN: slow() says which
                return slow(value)
            if lo <= raw <= hi:
                return (raw & mask) << shift
        elif plain and cls is int and lo <= value <= hi:  # type: ignore[operator]
            return (value & mask) << shift  # type: ignore[operator]
        return slow(value)

    return int_raw
