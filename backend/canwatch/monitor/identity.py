"""What a device is called: its model from the frames it sends, and the label teams say.

"SPARK MAX/Flex #2", "Pigeon 2 #30", "Victor SPX #13", roster name first when there is
one ("Left drive (SPARK MAX #2)"). The model comes from the roster when it names one,
else from the rules in ``shared/frc/models.json`` (:mod:`canwatch.decode.model`), and
may improve while a log goes on (a SPARK's status 0 tells a SPARK Flex); the device's
key never changes, so no output splits a device in two.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from canwatch.decode.model import ModelTables, frame_layout, guess_model
from canwatch.monitor.state import DeviceState
from canwatch.spec import SpecTables

if TYPE_CHECKING:
    from canwatch.monitor.roster import Roster


def what(spec: SpecTables, model: str | None, device_type: int, manufacturer: int) -> str:
    """The model, or the manufacturer and device type names when no model is known."""
    if model:
        return model
    return f"{spec.manufacturer_name(manufacturer)} {spec.device_type_name(device_type)}"


def label(name: str | None, thing: str, device_number: int) -> str:
    """``"SPARK MAX #2"``, or ``"Left drive (SPARK MAX #2)"`` with a roster name."""
    core = f"{thing} #{device_number}"
    return f"{name} ({core})" if name else core


def refresh_identity(
    device: DeviceState, spec: SpecTables, tables: ModelTables, roster: Roster | None
) -> None:
    """Recompute ``device.model``, ``device.layout`` and ``device.label`` if anything
    they depend on changed (a new api, or a payload a rule reads).

    A model named by a payload rule (a SPARK Flex from its status 0) stays once seen:
    the field is constant, and a later frame without it is not evidence against it.
    """
    apis = device.apis
    pair = (device.device_type, device.manufacturer)
    # everything the answer depends on: the apis seen (the rules and layouts test api
    # ids, and the monitor never drops one) and the payloads the pair's rules read; the
    # same inputs give the same answer (a kept payload-named model stays kept)
    read = tables.payload_apis(*pair)
    key: object = (
        (len(apis), *(apis[a].last_data if a in apis else None for a in read))
        if read
        else len(apis)
    )
    if device.identity_key == key:
        return
    entry = (
        roster.lookup(device.bus, device.device_type, device.manufacturer, device.device_number)
        if roster is not None
        else None
    )
    if entry is not None and entry.model:
        model: str | None = entry.model
    else:
        payloads = {api: s.last_data for api, s in device.apis.items()}
        model = guess_model(*pair, payloads, tables.rules)
        if device.model is not None and model != device.model and _from_payload(tables, device):
            model = device.model
    device.model = model
    device.layout = frame_layout(*pair, device.apis.keys(), tables.layouts)
    device.label = label(
        entry.name if entry is not None else None,
        what(spec, model, *pair),
        device.device_number,
    )
    device.identity_key = key


def _from_payload(tables: ModelTables, device: DeviceState) -> bool:
    return any(
        r.payload is not None
        and r.model == device.model
        and r.device_type == device.device_type
        and r.manufacturer == device.manufacturer
        for r in tables.rules
    )
