"""The built-in SPARK spec against REV's own published DBC, signal by signal (issue 18), and
the PCM fault bits against WPILib's definition.

``tests/fixtures/rev/spark.status.public.dbc`` is an unchanged excerpt of REV's
``spark.public.dbc`` (REVrobotics/node-revlog-converter, BSD-3; the licence is beside it).
"""

from __future__ import annotations

import json
from pathlib import Path

import cantools
import pytest

from canwatch.cli import main
from canwatch.decode.can_id import decode_id
from canwatch.decode.signals import load_frame_specs

REV_DBC = Path(__file__).parent / "fixtures" / "rev" / "spark.status.public.dbc"
FW25 = "SPARK (fw 25+)"
UNITS = {"degC": "°C"}  # REV's unit names -> canwatch's (as people write them)


def rev_messages() -> list[object]:
    db = cantools.database.load_file(str(REV_DBC), strict=True)
    return list(db.messages)


def test_the_rev_dbc_copy_is_there_with_its_licence() -> None:
    assert "BSD 3-Clause" in (REV_DBC.parent / "LICENSE").read_text()
    assert len(rev_messages()) == 12


@pytest.mark.parametrize("message", rev_messages(), ids=lambda m: m.name)  # type: ignore[attr-defined]
def test_builtin_spark_spec_matches_revs_dbc(message: object) -> None:
    msg: object = message
    fields = decode_id(int(msg.frame_id) & 0x1FFFFFFF)  # type: ignore[attr-defined]
    spec = load_frame_specs().frame_for(
        fields.device_type, fields.manufacturer, fields.api_id, FW25
    )
    assert spec is not None, f"no built-in frame for REV's {msg.name}"  # type: ignore[attr-defined]
    ours = {(s.start, s.length, s.byte_order): s for s in spec.signals}
    theirs = [s for s in msg.signals if not s.name.startswith(("RESERVED", "DUTY_CYCLE_RESERVED"))]  # type: ignore[attr-defined]
    for sig in theirs:
        key = (
            sig.start,
            sig.length,
            "big_endian" if sig.byte_order == "big_endian" else "little_endian",
        )
        mine = ours.get(key)
        assert mine is not None, f"{msg.name}.{sig.name} {key}: no signal in the spec"  # type: ignore[attr-defined]
        if sig.is_float:
            assert mine.type == "float", sig.name
        elif sig.length == 1:
            assert mine.type == "bool", sig.name
        else:
            assert mine.type == ("int" if sig.is_signed else "uint"), sig.name
        assert float(mine.scale) == pytest.approx(float(sig.scale), rel=1e-12), sig.name
        assert float(mine.offset) == pytest.approx(float(sig.offset), abs=1e-12), sig.name
        if sig.unit:
            assert mine.unit == UNITS.get(sig.unit, sig.unit), sig.name
    # and nothing of ours that REV does not define
    assert len(spec.signals) == len(theirs), f"{spec.name}: signals REV does not have"


# ---------------------------------------------------------------------- the PCM repro


def test_a_healthy_pcm_reports_no_fault(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # issue 18 repro: faults=32 all log long, from bit 6 of byte 1, which WPILib's
    # CTREPCM.cpp defines as isCloseloopEnabled
    log = tmp_path / "pcm.log"
    log.write_text(
        "".join(
            f"({1700000000 + n * 0.02:.6f}) can0 09041400#02C09D5C4004B1C9\n" for n in range(50)
        )
    )
    assert main(["analyze", str(log), "--format", "json"]) == 0
    (device,) = json.loads(capsys.readouterr().out)["devices"]
    signals = device["apis"][0]["signals"]
    assert "faults" not in signals
    assert [k for k, v in signals.items() if "fault" in k and v] == []
    assert signals["closed_loop_enabled"] is True and signals["pressure_switch"] is True
    assert signals["solenoid_1"] is True and signals["compressor_on"] is False
    assert signals["voltage"] == pytest.approx(0x9D * 0.05 + 4)  # 11.85 V
    assert signals["module_enabled"] is True  # d5 0x04
    # compressor amps: (d4 & 0x3F) << 4 | d5 >> 4 = 0 << 4 | 0 = 0; solenoid volts
    # d3 << 2 | d4 >> 6 = 0x5C << 2 | 1 = 369 -> 11.53 V
    assert signals["compressor_current"] == 0
    assert signals["solenoid_voltage"] == pytest.approx(369 * 0.03125)
