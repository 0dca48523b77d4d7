"""Build hooks of the canwatch package: the spec data and the built dashboard go inside it.

The package's metadata is in ``pyproject.toml``; this file only adds two build steps,
because the data lives beside ``backend/`` in a checkout, outside the package tree:

- ``sdist`` copies ``../shared/frc``, ``../shared/schema`` and ``../frontend/dist`` into
  the source archive as ``bundle/shared`` and ``bundle/dashboard``, so a wheel built from
  the sdist (what ``python -m build`` does) has everything;
- ``build_py`` copies them (from ``bundle/`` in an unpacked sdist, else from the checkout)
  into the wheel as ``canwatch/_data/shared`` and ``canwatch/_data/dashboard``, which
  ``canwatch.resources`` finds through ``importlib.resources``.

An editable install (``pip install -e backend``, what ``make setup`` does) copies nothing:
``canwatch.resources`` then reads ``shared/`` and ``frontend/dist`` of the checkout.
A build without a built dashboard stops with one line saying how to build it, never a
wheel that silently serves no dashboard.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = Path(__file__).resolve().parent
#: where each piece of data is found: (name in the package/bundle, checkout source)
DATA = (
    ("shared/frc", HERE.parent / "shared" / "frc"),
    ("shared/schema", HERE.parent / "shared" / "schema"),
    ("dashboard", HERE.parent / "frontend" / "dist"),
)
BUNDLE = "bundle"  # in the sdist
PACKAGE_DATA = Path("canwatch") / "_data"  # in the wheel


def _skip(_dir: str, names: list[str]) -> list[str]:
    # build stamps, editor droppings, caches: not part of the product
    return [n for n in names if n.startswith(".") or n == "__pycache__"]


def _source(name: str, checkout: Path) -> Path:
    """The folder to package: the sdist's bundled copy, else the checkout's."""
    bundled = HERE / BUNDLE / name
    found = bundled if bundled.is_dir() else checkout
    if name == "dashboard" and not (found / "index.html").is_file():
        raise SystemExit(
            f"canwatch build: the dashboard is not built ({found / 'index.html'} is missing): "
            "run `bash scripts/setup-frontend.sh` (or `cd frontend && npm ci && npm run build`) "
            "in the checkout first"
        )
    if not found.is_dir() or not any(found.iterdir()):
        raise SystemExit(f"canwatch build: {found} is missing or empty (not a full checkout?)")
    return found


class BuildPyWithData(build_py):
    """build_py that also puts the spec data and the dashboard into the package."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the checkout's folders directly
        for name, checkout in DATA:
            target = Path(self.build_lib) / PACKAGE_DATA / name
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(_source(name, checkout), target, ignore=_skip)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = list(super().get_outputs(include_bytecode))
        if getattr(self, "editable_mode", False):
            return outputs
        root = Path(self.build_lib) / PACKAGE_DATA
        outputs.extend(str(p) for p in root.rglob("*") if p.is_file())
        return outputs


class SdistWithData(sdist):
    """sdist that carries the data beside the package, for the wheel built from it."""

    def make_release_tree(self, base_dir: str, files: list[str]) -> None:
        super().make_release_tree(base_dir, files)
        for name, checkout in DATA:
            shutil.copytree(_source(name, checkout), Path(base_dir) / BUNDLE / name, ignore=_skip)


setup(cmdclass={"build_py": BuildPyWithData, "sdist": SdistWithData})
