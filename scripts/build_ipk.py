"""Build the SystemCore package ``canwatch_<version>_<arch>.ipk`` (``make ipk``).

SystemCore installs add-on tools as opkg packages through its web UI ("Add Package").
An ``.ipk`` is an ``ar`` archive of three members, in this order: ``debian-binary``
(``2.0``), ``control.tar.gz`` (the ``control`` file and the maintainer scripts) and
``data.tar.gz`` (files laid onto ``/``). The layout, the control fields SystemCore's web
UI reads (``X-Port``, ``X-Has-UI``, ``X-Auto-Start``, ``X-Icon-Path``) and the hardened
unit follow Limelight's examples (LimelightVision/systemcore-os-public,
``package_examples/hello-world-autostart``) and WPILib's own SystemCore package
(wpilibsuite/systemcore-blocks-interface, ``packaging/build.sh``: member order matters).

The controller has no internet at an event, so the package carries every Python
dependency as a wheel for the controller (``pip download --platform ... --only-binary
:all:``, pinned by ``backend/requirements.lock``), plus pip's own wheel; the postinst
builds ``/opt/canwatch/venv`` from them (``deploy/systemcore/setup-venv``). The files
under ``deploy/systemcore/`` are templates: ``@VERSION@``, ``@PORT@``, ``@ARCH@`` and
``@PYTHON@`` are filled in here.

    python scripts/build_ipk.py --dist-dir dist --arch aarch64 --python 3.13 --glibc 2.38

Everything in the archives is owned by root (uid/gid 0), directories and scripts 0755,
other files 0644, with one timestamp (``$SOURCE_DATE_EPOCH`` when set).
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import io
import json
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from packaging.tags import Tag
from packaging.utils import canonicalize_name, parse_wheel_filename

ROOT = Path(__file__).resolve().parents[1]
TEMPLATES = ROOT / "deploy" / "systemcore"
PACKAGE = "canwatch"
PREFIX = "opt/canwatch"  # in data.tar.gz, relative to /
ICON = "usr/share/canwatch.png"
#: pip runs from its own wheel on the controller (setup-venv), so it is bundled too
BOOTSTRAP_PIP = "pip==26.3.1"
#: oldest glibc a manylinux wheel may target (manylinux2014)
MANYLINUX_MIN = 17
PIP_TIMEOUT_S = 900


class BuildError(Exception):
    """The package cannot be built; the message says why, in one line."""


# ---------------------------------------------------------------------- wheels


def platform_tags(arch: str, glibc: str) -> list[str]:
    """pip ``--platform`` values for a glibc Linux on ``arch``: newest manylinux first."""
    match = re.fullmatch(r"2\.(\d+)", glibc)
    if match is None:
        raise BuildError(f"--glibc must look like 2.38, not {glibc!r}")
    newest = int(match.group(1))
    if newest < MANYLINUX_MIN:
        raise BuildError(f"glibc {glibc} is older than manylinux2014 (2.{MANYLINUX_MIN})")
    tags = [f"manylinux_2_{minor}_{arch}" for minor in range(newest, MANYLINUX_MIN - 1, -1)]
    return [*tags, f"linux_{arch}"]


def python_tag(python: str) -> str:
    match = re.fullmatch(r"3\.(\d+)", python)
    if match is None:
        raise BuildError(f"--python must look like 3.13, not {python!r}")
    return f"cp3{match.group(1)}"


def supported_tags(arch: str, python: str, glibc: str) -> set[Tag]:
    """Every wheel tag the controller's CPython accepts (what pip would ask there)."""
    cp = python_tag(python)
    platforms = platform_tags(arch, glibc)
    out: set[Tag] = set()
    for plat in [*platforms, "any"]:
        for interpreter in (cp, "py3", f"py{cp[2:]}"):
            out.add(Tag(interpreter, "none", plat))
        if plat != "any":
            out.update({Tag(cp, cp, plat), Tag(cp, "abi3", plat)})
    # abi3 wheels built for an older CPython 3 work on this one too
    minor = int(cp[3:])
    for older in range(2, minor):
        out.update(Tag(f"cp3{older}", "abi3", plat) for plat in platforms)
    return out


@dataclass(frozen=True)
class Wheel:
    path: Path
    name: str
    version: str
    tags: frozenset[Tag]

    @classmethod
    def read(cls, path: Path) -> Wheel:
        name, version, _build, tags = parse_wheel_filename(path.name)
        return cls(path, str(name), str(version), frozenset(tags))

    @property
    def pure(self) -> bool:
        return all(t.platform == "any" for t in self.tags)


def find_canwatch_wheel(dist_dir: Path) -> Wheel:
    wheels = sorted(dist_dir.glob("canwatch-*-py3-none-any.whl"), key=lambda p: p.stat().st_mtime)
    if not wheels:
        raise BuildError(f"no canwatch wheel in {dist_dir}: run `make dist` first")
    return Wheel.read(wheels[-1])


def download_wheels(
    canwatch: Wheel,
    dest: Path,
    *,
    arch: str,
    python: str,
    glibc: str,
    constraints: Path | None,
) -> list[Wheel]:
    """canwatch's whole dependency closure plus pip, as wheels for the controller."""
    cp = python_tag(python)
    cmd = [
        sys.executable, "-m", "pip", "download", "--disable-pip-version-check", "--quiet",
        "--only-binary=:all:", "--implementation", "cp", "--python-version", python,
        "--abi", cp, "--dest", str(dest),
    ]  # fmt: skip
    for plat in platform_tags(arch, glibc):
        cmd += ["--platform", plat]
    if constraints is not None:
        cmd += ["--constraint", str(constraints)]
    cmd += [str(canwatch.path), BOOTSTRAP_PIP]
    try:
        result = subprocess.run(
            cmd, capture_output=True, text=True, timeout=PIP_TIMEOUT_S, check=False
        )
    except subprocess.TimeoutExpired:
        raise BuildError(f"pip download took over {PIP_TIMEOUT_S} s") from None
    if result.returncode != 0:
        tail = (result.stderr or result.stdout).strip().splitlines()[-3:]
        raise BuildError(
            f"pip could not download every dependency as a wheel for {arch} / Python "
            f"{python} / glibc {glibc}: {' | '.join(tail)}"
        )
    wheels = [Wheel.read(p) for p in sorted(dest.glob("*.whl"))]
    accepted = supported_tags(arch, python, glibc)
    for wheel in wheels:
        if not wheel.tags & accepted:
            raise BuildError(f"{wheel.path.name} does not run on {arch} / Python {python}")
    names = {canonicalize_name(w.name) for w in wheels}
    if "canwatch" not in names or "pip" not in names:
        raise BuildError(f"pip download left out canwatch or pip: {sorted(names)}")
    return wheels


# ---------------------------------------------------------------------- archives


@dataclass
class Tree:
    """Files of one tarball: path (relative, no leading ./) -> (bytes, mode)."""

    files: dict[str, tuple[bytes, int]] = field(default_factory=dict)

    def add(self, path: str, data: bytes, mode: int = 0o644) -> None:
        self.files[path] = (data, mode)

    def dirs(self) -> list[str]:
        out: set[str] = set()
        for path in self.files:
            parts = path.split("/")[:-1]
            out.update("/".join(parts[: i + 1]) for i in range(len(parts)))
        return sorted(out)


def tar_gz(tree: Tree, mtime: int) -> bytes:
    """A gzipped tar of ``tree``, entries ``./...`` owned by root, in a stable order."""
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w", format=tarfile.GNU_FORMAT) as tar:

        def entry(name: str, kind: bytes, mode: int, size: int = 0) -> tarfile.TarInfo:
            info = tarfile.TarInfo(name)
            info.type, info.mode, info.size, info.mtime = kind, mode, size, mtime
            info.uid = info.gid = 0
            info.uname = info.gname = "root"
            return info

        tar.addfile(entry("./", tarfile.DIRTYPE, 0o755))
        for path in tree.dirs():
            tar.addfile(entry(f"./{path}/", tarfile.DIRTYPE, 0o755))
        for path in sorted(tree.files):
            data, mode = tree.files[path]
            tar.addfile(entry(f"./{path}", tarfile.REGTYPE, mode, len(data)), io.BytesIO(data))
    return gzip.compress(raw.getvalue(), compresslevel=9, mtime=mtime)


def ar_archive(members: Sequence[tuple[str, bytes]], mtime: int) -> bytes:
    """A System V / GNU ``ar`` archive (what ``ar rc`` and opkg-build write)."""
    out = bytearray(b"!<arch>\n")
    for name, data in members:
        if len(name) > 15:
            raise BuildError(f"ar member name too long: {name}")
        header = (
            f"{name + '/':<16}{mtime:<12}{0:<6}{0:<6}{0o100644:<8o}{len(data):<10}`\n"
        ).encode("ascii")
        assert len(header) == 60
        out += header + data
        if len(data) % 2:
            out += b"\n"  # members start on even offsets
    return bytes(out)


def read_ar(blob: bytes) -> list[tuple[str, bytes]]:
    """The members of an ``ar`` archive (the inverse of :func:`ar_archive`, for checks)."""
    if not blob.startswith(b"!<arch>\n"):
        raise BuildError("not an ar archive")
    out: list[tuple[str, bytes]] = []
    pos = 8
    while pos < len(blob):
        header = blob[pos : pos + 60]
        if len(header) < 60 or header[58:60] != b"`\n":
            raise BuildError(f"bad ar header at byte {pos}")
        name = header[:16].decode("ascii").rstrip().rstrip("/")
        size = int(header[48:58].decode("ascii"))
        out.append((name, blob[pos + 60 : pos + 60 + size]))
        pos += 60 + size + (size % 2)
    return out


# ---------------------------------------------------------------------- package


def opkg_version(version: str) -> str:
    """A PEP 440 version as opkg compares it: pre-releases sort before the release."""
    return re.sub(r"(\d)(a|b|rc)(\d+)", r"\1~\2\3", version).replace(".dev", "~dev")


def fill(text: str, values: dict[str, str]) -> str:
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    left = re.findall(r"@[A-Z_]+@", text)
    if left:
        raise BuildError(f"template placeholders left unfilled: {sorted(set(left))}")
    return text


def control_text(fields: dict[str, str]) -> str:
    return "".join(f"{key}: {value}\n" for key, value in fields.items())


@dataclass(frozen=True)
class Built:
    path: Path
    control: dict[str, str]
    wheels: tuple[str, ...]


def build_ipk(
    *,
    dist_dir: Path,
    out_dir: Path,
    arch: str,
    python: str,
    glibc: str,
    port: int,
    constraints: Path | None,
    control_arch: str | None = None,
    wheel_dir: Path | None = None,
) -> Built:
    """Build the package into ``out_dir``; ``wheel_dir`` reuses wheels already downloaded."""
    if not 1 <= port <= 65535:
        raise BuildError(f"--port out of range: {port}")
    canwatch = find_canwatch_wheel(dist_dir)
    version = opkg_version(canwatch.version)
    values = {"VERSION": version, "PORT": str(port), "ARCH": arch, "PYTHON": python}
    mtime = int(os.environ.get("SOURCE_DATE_EPOCH", int(time.time())))

    with tempfile.TemporaryDirectory(prefix="canwatch-ipk-") as tmp:
        download = wheel_dir or Path(tmp) / "wheels"
        download.mkdir(parents=True, exist_ok=True)
        wheels = download_wheels(
            canwatch, download, arch=arch, python=python, glibc=glibc, constraints=constraints
        )

        data = Tree()
        for wheel in wheels:
            data.add(f"{PREFIX}/wheels/{wheel.path.name}", wheel.path.read_bytes())
        pinned = sorted(
            f"{canonicalize_name(w.name)}=={w.version}"
            for w in wheels
            if canonicalize_name(w.name) != "pip"
        )
        data.add(f"{PREFIX}/requirements.txt", ("\n".join(pinned) + "\n").encode())
        data.add(f"{PREFIX}/PYTHON_VERSION", f"{python}\n".encode())
        info = {
            "package": PACKAGE,
            "version": canwatch.version,
            "arch": arch,
            "python": python,
            "glibc": glibc,
            "port": port,
            "wheels": {
                w.path.name: hashlib.sha256(w.path.read_bytes()).hexdigest() for w in wheels
            },
        }
        data.add(f"{PREFIX}/BUILD-INFO.json", (json.dumps(info, indent=1) + "\n").encode())
        data.add(f"{PREFIX}/setup-venv", (TEMPLATES / "setup-venv").read_bytes(), 0o755)
        data.add(
            f"{PREFIX}/canwatch.env.example", (TEMPLATES / "canwatch.env.example").read_bytes()
        )
        unit = fill((TEMPLATES / "canwatch.service").read_text(), values)
        data.add("etc/systemd/system/canwatch.service", unit.encode())
        data.add("usr/lib/sysusers.d/canwatch.conf", (TEMPLATES / "canwatch.sysusers").read_bytes())
        data.add(ICON, (TEMPLATES / "canwatch.png").read_bytes())

        installed_kib = sum(len(d) for d, _ in data.files.values()) // 1024
        fields = {
            "Package": PACKAGE,
            "Version": version,
            "Architecture": control_arch or arch,
            "Maintainer": "canwatch developers",
            "Section": "utils",
            "Priority": "optional",
            "Source": "local",
            "Installed-Size": str(installed_kib),
            "Description": (
                "CAN bus dashboard for FRC robots: every device on every bus, the match "
                f"state, loud alarms (Python {python}, {arch})"
            ),
            "X-Display-Name": "canwatch",
            "X-Port": str(port),
            "X-Has-UI": "true",
            "X-Auto-Start": "true",
            "X-Icon-Path": f"/{ICON}",
            "X-Services": "canwatch.service",
        }
        control = Tree()
        control.add("control", control_text(fields).encode())
        for script in ("postinst", "prerm", "postrm"):
            text = fill((TEMPLATES / "control" / script).read_text(), values)
            control.add(script, text.encode(), 0o755)

        blob = ar_archive(
            [
                ("debian-binary", b"2.0\n"),
                ("control.tar.gz", tar_gz(control, mtime)),
                ("data.tar.gz", tar_gz(data, mtime)),
            ],
            mtime,
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{PACKAGE}_{version}_{arch}.ipk"
    path.write_bytes(blob)
    return Built(path, fields, tuple(w.path.name for w in wheels))


def _parse(argv: Iterable[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--dist-dir", type=Path, default=ROOT / "dist", help="where make dist put the wheel"
    )
    p.add_argument("--out", type=Path, default=ROOT / "dist", help="where the .ipk goes")
    p.add_argument("--arch", default="aarch64", help="CPU architecture (SystemCore: aarch64)")
    p.add_argument("--python", default="3.13", help="the controller's Python (SystemCore: 3.13)")
    p.add_argument("--glibc", default="2.38", help="the controller's glibc (SystemCore: 2.38)")
    p.add_argument("--port", type=int, default=8080, help="the dashboard's port (X-Port)")
    p.add_argument("--constraints", type=Path, default=ROOT / "backend" / "requirements.lock")
    p.add_argument(
        "--control-arch", help="the control file's Architecture (default: --arch; 'all' if needed)"
    )
    return p.parse_args(None if argv is None else list(argv))


def main(argv: Iterable[str] | None = None) -> int:
    args = _parse(argv)
    try:
        built = build_ipk(
            dist_dir=args.dist_dir,
            out_dir=args.out,
            arch=args.arch,
            python=args.python,
            glibc=args.glibc,
            port=args.port,
            constraints=args.constraints,
            control_arch=args.control_arch,
        )
    except BuildError as exc:
        print(f"build_ipk: error: {exc}", file=sys.stderr)
        return 2
    size_mb = built.path.stat().st_size / 1e6
    print(f"wrote {built.path} ({size_mb:.1f} MB, {len(built.wheels)} wheels)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
