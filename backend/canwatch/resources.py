"""Where canwatch's data folders are: the spec data (``shared/``) and the built dashboard.

Three places, first match wins:

1. an explicit override: ``$CANWATCH_SHARED_DIR`` for the spec data, the
   ``frontend_dist`` setting (``CANWATCH_FRONTEND_DIST``) for the dashboard;
2. the copies inside the installed package (``canwatch/_data/shared``,
   ``canwatch/_data/dashboard``), found through :mod:`importlib.resources`: a wheel
   (``pipx install canwatch-*.whl``, the SystemCore package) carries both, put there by
   ``backend/setup.py``;
3. the checkout: ``shared/`` and ``frontend/dist`` beside ``backend/`` (an editable
   install, ``make setup``).

Nothing is looked up at import time.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from canwatch.config import ConfigError

SHARED_ENV = "CANWATCH_SHARED_DIR"
#: the checkout this module sits in (backend/canwatch/resources.py -> the repo root)
CHECKOUT = Path(__file__).resolve().parents[2]


class DataMissingError(ConfigError):
    """The spec data is nowhere to be found: a broken install, or a wrong override."""


def packaged(name: str) -> Path | None:
    """``canwatch/_data/<name>`` of the installed package when it is a folder on disk."""
    root = resources.files("canwatch") / "_data" / name
    # a wheel installed by pip is files on disk; anything else (a zip) is not supported
    return root if isinstance(root, Path) and root.is_dir() else None


def shared_dir() -> Path:
    """The spec data folder (``frc/``, ``schema/``)."""
    override = os.environ.get(SHARED_ENV)
    if override:
        path = Path(override)
        if not (path / "frc").is_dir():
            raise DataMissingError(f"${SHARED_ENV}={override}: no frc/ folder in it")
        return path
    found = packaged("shared")
    if found is not None:
        return found
    checkout = CHECKOUT / "shared"
    if (checkout / "frc").is_dir():
        return checkout
    raise DataMissingError(
        "canwatch's spec data is missing: neither the installed package "
        f"(canwatch/_data/shared) nor a checkout ({checkout}) has it; reinstall canwatch "
        f"from its wheel or set ${SHARED_ENV}"
    )


def frontend_dist(override: Path | None = None) -> Path:
    """The built dashboard: the setting, the package's copy, else the checkout's
    ``frontend/dist`` (which may not be built yet: the server then says how to build it)."""
    if override is not None:
        return override
    found = packaged("dashboard")
    return found if found is not None else CHECKOUT / "frontend" / "dist"
