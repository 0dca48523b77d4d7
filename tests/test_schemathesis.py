"""Every REST endpoint against the app's own OpenAPI schema, with schemathesis.

The app is the real one from ``create_app(settings)``, run in-process through its ASGI
interface with its lifespan (schemathesis starts it on the first request), fed by a
replayed demo-robot log with a roster, so lists, devices, matches, alarms and events
are not empty. Schemathesis generates valid and invalid parameters from the schema
and checks every response: no 5xx, status codes and content types the schema
declares, bodies that match the response schemas. The number of examples per
operation is bounded so the whole file runs in well under a minute.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis import checks

from canwatch.api.app import create_app
from canwatch.config import Settings
from canwatch.sources.demo import write_demo_log

EXAMPLES_PER_OPERATION = 40

# Schemathesis loads the schema when this module is imported (collection), before
# any fixture exists, so the log lives in a folder of this module's own.
_WORK = Path(tempfile.mkdtemp(prefix="canwatch-schemathesis-"))
atexit.register(shutil.rmtree, _WORK, ignore_errors=True)
_LOG = _WORK / "demo.log"
write_demo_log(_LOG, 20.0)
_ROSTER = _WORK / "robot.toml"
_ROSTER.write_text(
    "[[device]]\n"
    'bus = "can_s0"\ndevice_type = 2\nmanufacturer = 5\ndevice_number = 61\n'
    'name = "Never heard"\n'
)
_SETTINGS = Settings(
    replay=_LOG,
    speed=0,
    roster=_ROSTER,
    record_dir=_WORK / "recordings",
    frontend_dist=_WORK / "no-frontend",
    # schemathesis's ASGI client sends Host: testserver, which a loopback server
    # refuses (DNS rebinding, see test_security.py) unless it is an allowed origin
    allowed_origins=["http://testserver"],
)
APP = create_app(_SETTINGS)

schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(
    max_examples=EXAMPLES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
)
def test_every_endpoint_conforms_to_its_schema(case: schemathesis.Case) -> None:
    # positive_data_acceptance wants 2xx for every schema-valid request, but some
    # checks are beyond JSON schema and rightly 422 (documented as ErrorResponse):
    # a manufacturer name that matches nothing (?manufacturer=xyz), an id that is not
    # hex or decimal or above 0x1FFFFFFF (?id=0xFFFFFFFF). Every other check runs.
    case.call_and_validate(excluded_checks=[checks.positive_data_acceptance])
