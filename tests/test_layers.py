"""Data flows one way: no module imports a layer downstream of it (docs/architecture.md).

source -> decode -> monitor -> live / api -> frontend. Every ``import`` in every module
counts, including those inside functions and under ``TYPE_CHECKING``: a lazy import
still ties the layers together.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "backend" / "canwatch"

# the engine and everything below it never import the web layer or the command line
_NOT_WEB = ("canwatch.api", "canwatch.cli")
# below the monitor: nothing that consumes monitor state
_BELOW_MONITOR = (
    *_NOT_WEB,
    "canwatch.live",
    "canwatch.protocol",
    "canwatch.pipeline",
    "canwatch.report",
    "canwatch.report_text",
    "canwatch.match_report",
    "canwatch.record",
    "canwatch.export",
    "canwatch.export_sinks",
)

#: module path prefix (relative to canwatch/) -> import prefixes it must not use
RULES: dict[str, tuple[str, ...]] = {
    "decode/": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources"),
    "sources/": (*_BELOW_MONITOR, "canwatch.monitor"),
    "monitor/": (*_BELOW_MONITOR, "canwatch.sources"),
    "spec.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "resources.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "frame.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "config.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "inputs.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "text.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    "timefmt.py": (*_BELOW_MONITOR, "canwatch.monitor", "canwatch.sources", "canwatch.decode"),
    # the wire protocol sits below both live/ and api/
    "protocol.py": (*_NOT_WEB, "canwatch.live"),
    "pipeline.py": (*_NOT_WEB, "canwatch.live"),
    "report.py": (*_NOT_WEB, "canwatch.live"),
    "verdict.py": (*_NOT_WEB, "canwatch.live", "canwatch.protocol"),
    "match_report.py": (*_NOT_WEB, "canwatch.live", "canwatch.report"),
    "record.py": (*_NOT_WEB, "canwatch.live"),
    "export.py": (*_NOT_WEB, "canwatch.live"),
    "export_sinks.py": (*_NOT_WEB, "canwatch.live", "canwatch.export"),
    "live/": _NOT_WEB,
    "api/": ("canwatch.cli",),
}


def imported_modules(text: str, rel: str) -> list[tuple[int, str]]:
    """(line, module) of every import in the source ``text`` of ``canwatch/<rel>``,
    relative imports resolved."""
    tree = ast.parse(text, filename=rel)
    package = ".".join(("canwatch", *Path(rel).parts[:-1]))
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            out.append((node.lineno, module))
            # `from canwatch import api` names a module too
            out.extend((node.lineno, f"{module}.{alias.name}") for alias in node.names)
    return out


def _violations(rel: str, imports: list[tuple[int, str]]) -> list[str]:
    out = []
    for prefix, forbidden in RULES.items():
        if not rel.startswith(prefix):
            continue
        for line, module in imports:
            for bad in forbidden:
                if module == bad or module.startswith(bad + "."):
                    out.append(f"canwatch/{rel}:{line} imports {module}")
    return out


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_module_is_covered_by_a_rule_or_on_top() -> None:
    # the command line and the package root sit on top of everything
    on_top = {"cli.py", "__init__.py", "candump.py", "report_text.py"}
    uncovered = [
        str(p.relative_to(PACKAGE))
        for p in MODULES
        if str(p.relative_to(PACKAGE)) not in on_top
        and not any(str(p.relative_to(PACKAGE)).startswith(prefix) for prefix in RULES)
    ]
    assert uncovered == []


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_import_flows_backwards(path: Path) -> None:
    rel = str(path.relative_to(PACKAGE))
    assert _violations(rel, imported_modules(path.read_text(encoding="utf-8"), rel)) == []


def test_the_rule_catches_an_engine_module_importing_the_web_layer() -> None:
    # the checker itself: lazy, relative and `from canwatch import api` forms all count
    cases = {
        "live/runtime.py": "def f():\n    from canwatch.api import protocol\n",
        "monitor/monitor.py": "from ..api.ws import WsClient\n",
        "sources/demo/robot.py": "from canwatch import api\n",
        "decode/signals.py": "import canwatch.api.app\n",
    }
    for rel, text in cases.items():
        assert _violations(rel, imported_modules(text, rel)), rel
