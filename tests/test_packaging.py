"""canwatch as a real Python package and as a SystemCore package, installed outside the checkout.

The wheel is built the way ``make dist`` builds it (``python -m build``: the sdist, then
the wheel from the unpacked sdist) from a copy of ``backend/``, ``shared/`` and the built
dashboard, so nothing is written into the checkout. It is then installed into a fresh
venv in a temporary folder (pip may use PyPI and its cache, pinned to
``backend/requirements.lock``) and run from there: ``canwatch analyze`` on a log and
``canwatch serve --demo`` on 127.0.0.1 (the page and ``/api/health`` answer).

The SystemCore package is built twice: for SystemCore itself (aarch64, Python 3.13: every
dependency must exist as a wheel there) and for this machine, whose package is unpacked,
checked (control fields, ownership, modes, ``systemd-analyze verify`` on the unit) and
installed into a scratch root by its own postinst (``PKG_ROOT``, a stub ``systemctl``),
which builds the venv from the bundled wheels with no index at all.

Every step has a timeout; the network is PyPI only.
"""

from __future__ import annotations

import configparser
import io
import json
import os
import platform
import re
import select
import shutil
import signal
import stat
import struct
import subprocess
import sys
import tarfile
import time
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from canwatch import resources

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "backend" / "requirements.lock"
VERSION = tomllib.loads((ROOT / "backend" / "pyproject.toml").read_text())["project"]["version"]
DIST = ROOT / "frontend" / "dist"
sys.path.insert(0, str(ROOT / "scripts"))

import build_ipk  # noqa: E402

BUILD_TIMEOUT_S = 900
RUN_TIMEOUT_S = 120


def clean_env(**extra: str) -> dict[str, str]:
    """No CANWATCH_* setting and no PYTHONPATH: the installed package must stand alone."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("CANWATCH_") and k not in ("PYTHONPATH", "VIRTUAL_ENV")
    }
    env.update(extra)
    return env


def run(cmd: list[str], cwd: Path, timeout: float = RUN_TIMEOUT_S, **env: str) -> str:
    result = subprocess.run(
        cmd,
        cwd=cwd,
        env=clean_env(**env),
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        check=False,
    )
    assert result.returncode == 0, f"{cmd} -> {result.returncode}\n{result.stdout}{result.stderr}"
    return result.stdout + result.stderr


def dashboard_files() -> dict[str, bytes]:
    return {
        p.relative_to(DIST).as_posix(): p.read_bytes()
        for p in DIST.rglob("*")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(DIST).parts)
    }


def shared_files() -> dict[str, bytes]:
    base = ROOT / "shared"
    return {
        p.relative_to(base).as_posix(): p.read_bytes()
        for sub in ("frc", "schema")
        for p in (base / sub).rglob("*")
        if p.is_file()
    }


@dataclass(frozen=True)
class Built:
    wheel: Path
    sdist: Path


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Built:
    # the built dashboard: what `make test` built, else build it now (idempotent)
    if not (DIST / "index.html").is_file():
        run(["bash", str(ROOT / "scripts" / "setup-frontend.sh"), "--no-browser"], ROOT, 900)
    src = tmp_path_factory.mktemp("checkout")
    junk = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "_data", "dist")
    shutil.copytree(ROOT / "backend", src / "backend", ignore=junk)
    shutil.copytree(ROOT / "shared", src / "shared")
    shutil.copytree(DIST, src / "frontend" / "dist")
    out = tmp_path_factory.mktemp("dist")
    run(
        [sys.executable, "-m", "build", "--outdir", str(out), str(src / "backend")],
        src,
        BUILD_TIMEOUT_S,
    )
    (wheel,) = out.glob("*.whl")
    (sdist,) = out.glob("*.tar.gz")
    return Built(wheel, sdist)


# ---------------------------------------------------------------------- the Python package


def test_wheel_is_pure_python_and_carries_spec_data_and_dashboard(built: Built) -> None:
    assert built.wheel.name == f"canwatch-{VERSION}-py3-none-any.whl"
    with zipfile.ZipFile(built.wheel) as whl:
        names = set(whl.namelist())
        info = f"canwatch-{VERSION}.dist-info"
        wheel_meta = whl.read(f"{info}/WHEEL").decode()
        assert "Root-Is-Purelib: true" in wheel_meta and "Tag: py3-none-any" in wheel_meta
        metadata = whl.read(f"{info}/METADATA").decode()
        assert f"Version: {VERSION}" in metadata
        assert "Requires-Dist: pyntcore==2026.2.2" in metadata
        entry = configparser.ConfigParser()
        entry.read_string(whl.read(f"{info}/entry_points.txt").decode())
        assert entry["console_scripts"]["canwatch"] == "canwatch.cli:main"
        for rel, data in shared_files().items():
            assert whl.read(f"canwatch/_data/shared/{rel}") == data, rel
        dashboard = dashboard_files()
        assert "index.html" in dashboard and any(r.startswith("assets/") for r in dashboard)
        for rel, data in dashboard.items():
            assert whl.read(f"canwatch/_data/dashboard/{rel}") == data, rel
    assert "canwatch/py.typed" in names
    assert not [n for n in names if "__pycache__" in n or n.startswith("tests/")]
    assert not [n for n in names if n.startswith("canwatch/_data/dashboard/.")]  # build stamp


def test_sdist_carries_the_data_for_its_wheel(built: Built) -> None:
    with tarfile.open(built.sdist) as sdist:
        names = set(sdist.getnames())
    top = f"canwatch-{VERSION}"
    for rel in shared_files():
        assert f"{top}/bundle/shared/{rel}" in names, rel
    for rel in dashboard_files():
        assert f"{top}/bundle/dashboard/{rel}" in names, rel
    assert {f"{top}/setup.py", f"{top}/pyproject.toml", f"{top}/canwatch/cli.py"} <= names


@pytest.fixture(scope="module")
def installed(built: Built, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv outside the checkout with the wheel installed; returns its bin/."""
    venv = tmp_path_factory.mktemp("venv")
    run([sys.executable, "-m", "venv", str(venv)], venv)
    bindir = venv / "bin"
    run(
        [
            str(bindir / "python"), "-m", "pip", "install", "--disable-pip-version-check",
            "--quiet", "--constraint", str(LOCK), str(built.wheel),
        ],
        venv,
        BUILD_TIMEOUT_S,
    )  # fmt: skip
    return bindir


def test_installed_wheel_finds_its_data_inside_the_package(installed: Path, tmp_path: Path) -> None:
    out = run(
        [
            str(installed / "python"), "-c",
            "import canwatch, canwatch.resources as r; "
            "print(canwatch.__file__); print(r.shared_dir()); print(r.frontend_dist())",
        ],
        tmp_path,
    )  # fmt: skip
    package_file, shared, dist = out.split()
    package = Path(package_file).parent
    assert "site-packages" in package.parts and not package.is_relative_to(ROOT)
    assert Path(shared) == package / "_data" / "shared"
    assert Path(dist) == package / "_data" / "dashboard"
    # the override still wins over the packaged copy
    override = run(
        [str(installed / "python"), "-c", "import canwatch.resources as r; print(r.shared_dir())"],
        tmp_path,
        CANWATCH_SHARED_DIR=str(ROOT / "shared"),
    )
    assert Path(override.strip()) == ROOT / "shared"


def test_installed_wheel_analyzes_a_log(installed: Path, tmp_path: Path) -> None:
    assert (
        run([str(installed / "canwatch"), "--version"], tmp_path).strip() == f"canwatch {VERSION}"
    )
    run([str(installed / "canwatch"), "demo", "--write", "demo.log", "--duration", "5"], tmp_path)
    report = json.loads(
        run([str(installed / "canwatch"), "analyze", "demo.log", "--format", "json"], tmp_path)
    )
    assert report["frames"] > 1000 and report["bad_lines"] == 0
    assert len(report["devices"]) >= 10
    assert report["heartbeat"]["frames"] > 200  # 5 s at 50 Hz


def test_installed_wheel_serves_the_dashboard(installed: Path, tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [str(installed / "canwatch"), "serve", "--demo", "--host", "127.0.0.1", "--port", "0"],
        cwd=tmp_path,
        env=clean_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stderr is not None
    try:
        port = None
        seen = ""
        deadline = time.monotonic() + 60
        while port is None:
            assert time.monotonic() < deadline and proc.poll() is None, seen
            if select.select([proc.stderr], [], [], 0.2)[0]:
                line = proc.stderr.readline()
                seen += line
                match = re.search(r"serving http://127\.0\.0\.1:(\d+)/", line)
                port = int(match.group(1)) if match else None
        base = f"http://127.0.0.1:{port}"
        health = httpx.get(f"{base}/api/health", timeout=10).json()
        assert health["version"] == VERSION
        assert [s["kind"] for s in health["sources"]] == ["demo"]
        page = httpx.get(f"{base}/", timeout=10)
        assert page.status_code == 200 and page.content == (DIST / "index.html").read_bytes()
        asset = re.search(r'src="(/assets/[^"]+\.js)"', page.text)
        assert asset is not None
        script = httpx.get(f"{base}{asset.group(1)}", timeout=10)
        assert script.status_code == 200 and len(script.content) > 10_000
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert code == 0


def test_resources_order_override_package_checkout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(resources.SHARED_ENV, raising=False)
    assert resources.shared_dir() == ROOT / "shared"  # the editable checkout: no packaged copy
    assert resources.frontend_dist() == ROOT / "frontend" / "dist"
    assert resources.frontend_dist(tmp_path) == tmp_path  # the setting wins
    packaged = tmp_path / "_data"
    (packaged / "shared" / "frc").mkdir(parents=True)
    (packaged / "dashboard").mkdir()
    monkeypatch.setattr(resources, "packaged", lambda name: packaged / name)
    assert resources.shared_dir() == packaged / "shared"
    assert resources.frontend_dist() == packaged / "dashboard"
    monkeypatch.setenv(resources.SHARED_ENV, str(ROOT / "shared"))
    assert resources.shared_dir() == ROOT / "shared"
    monkeypatch.setenv(resources.SHARED_ENV, str(tmp_path / "nothing"))
    with pytest.raises(resources.DataMissingError, match="no frc/ folder"):
        resources.shared_dir()


def test_version_has_one_source() -> None:
    import canwatch
    from canwatch.cli import build_parser

    assert canwatch.__version__ == VERSION
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--version"])
    # no version literal in the code: it is read from the package metadata
    init = (ROOT / "backend" / "canwatch" / "__init__.py").read_text()
    assert not re.search(r"__version__ = \"\d+\.\d", init)


# ---------------------------------------------------------------------- the SystemCore package


def members(ipk: Path) -> dict[str, bytes]:
    found = build_ipk.read_ar(ipk.read_bytes())
    assert [name for name, _ in found] == ["debian-binary", "control.tar.gz", "data.tar.gz"]
    return dict(found)


def tar_entries(blob: bytes) -> dict[str, tarfile.TarInfo]:
    with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
        return {m.name: m for m in tar.getmembers()}


def tar_read(blob: bytes, name: str) -> bytes:
    with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
        f = tar.extractfile(name)
        assert f is not None, name
        return f.read()


def parse_control(text: str) -> dict[str, str]:
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(": ")
        assert sep and key and not key.startswith(" "), line
        out[key] = value
    return out


@pytest.fixture(scope="module")
def wheel_dir(built: Built, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("wheel")
    shutil.copy(built.wheel, folder)
    return folder


@pytest.fixture(scope="module")
def systemcore_ipk(wheel_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ipk-systemcore")
    built = build_ipk.build_ipk(
        dist_dir=wheel_dir, out_dir=out, arch="aarch64", python="3.13", glibc="2.38",
        port=8080, constraints=LOCK,
    )  # fmt: skip
    return built.path


def host_glibc() -> str:
    libc = os.confstr("CS_GNU_LIBC_VERSION") or ""
    if not libc.startswith("glibc "):
        pytest.skip(f"not a glibc system ({libc!r}): manylinux wheels do not apply")
    major, minor = libc.split()[1].split(".")[:2]
    return f"{major}.{minor}"


@pytest.fixture(scope="module")
def host_ipk(wheel_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same package built for this machine (architecture, Python, glibc)."""
    out = tmp_path_factory.mktemp("ipk-host")
    built = build_ipk.build_ipk(
        dist_dir=wheel_dir, out_dir=out, arch=platform.machine(),
        python=f"{sys.version_info.major}.{sys.version_info.minor}", glibc=host_glibc(),
        port=8080, constraints=LOCK,
    )  # fmt: skip
    return built.path


def test_systemcore_ipk_layout_and_control_fields(systemcore_ipk: Path) -> None:
    assert systemcore_ipk.name == f"canwatch_{VERSION}_aarch64.ipk"
    parts = members(systemcore_ipk)
    assert parts["debian-binary"] == b"2.0\n"
    if shutil.which("ar"):  # binutils reads it the same way
        listed = subprocess.run(
            ["ar", "t", str(systemcore_ipk)], capture_output=True, text=True, timeout=60, check=True
        ).stdout.split()
        assert listed == ["debian-binary", "control.tar.gz", "data.tar.gz"]
    control_tar = tar_entries(parts["control.tar.gz"])
    assert set(control_tar) == {".", "./control", "./postinst", "./prerm", "./postrm"}
    fields = parse_control(tar_read(parts["control.tar.gz"], "./control").decode())
    assert fields["Package"] == "canwatch" and fields["Version"] == VERSION
    assert fields["Architecture"] == "aarch64"
    assert fields["X-Port"] == "8080" and fields["X-Has-UI"] == "true"
    assert fields["X-Auto-Start"] == "true" and fields["X-Services"] == "canwatch.service"
    assert int(fields["Installed-Size"]) > 1000
    data_tar = tar_entries(parts["data.tar.gz"])
    icon = tar_read(parts["data.tar.gz"], "." + fields["X-Icon-Path"])
    assert icon[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", icon[16:24])
    assert (width, height) == (128, 128)
    for entry in [*control_tar.values(), *data_tar.values()]:
        assert (entry.uid, entry.gid, entry.uname, entry.gname) == (0, 0, "root", "root")
        if entry.isdir():
            assert stat.S_IMODE(entry.mode) == 0o755, entry.name
    for script in ("./postinst", "./prerm", "./postrm"):
        assert stat.S_IMODE(control_tar[script].mode) == 0o755
    assert stat.S_IMODE(data_tar["./opt/canwatch/setup-venv"].mode) == 0o755
    # every dependency as a wheel for SystemCore: CPython 3.13 on aarch64, nothing to build
    info = json.loads(tar_read(parts["data.tar.gz"], "./opt/canwatch/BUILD-INFO.json"))
    assert (info["arch"], info["python"]) == ("aarch64", "3.13")
    wheels = [n.rsplit("/", 1)[1] for n in data_tar if n.startswith("./opt/canwatch/wheels/")]
    assert sorted(wheels) == sorted(info["wheels"])
    native = [w for w in wheels if not w.endswith("-none-any.whl")]
    assert native and all("aarch64" in w for w in native), native
    assert all(("cp313" in w or "-py3-none-" in w or "abi3" in w) for w in native), native
    for needed in ("canwatch", "numpy", "pydantic_core", "pyntcore", "robotpy_wpiutil", "pip"):
        assert any(w.startswith(f"{needed}-") for w in wheels), needed
    requirements = tar_read(parts["data.tar.gz"], "./opt/canwatch/requirements.txt").decode()
    assert f"canwatch=={VERSION}" in requirements.split()
    assert not re.search(r"^pip==", requirements, re.M)  # pip only bootstraps the install


def test_package_scripts_and_unit_are_filled_and_parse(host_ipk: Path, tmp_path: Path) -> None:
    parts = members(host_ipk)
    for script in ("postinst", "prerm", "postrm"):
        text = tar_read(parts["control.tar.gz"], f"./{script}").decode()
        assert not re.search(r"@[A-Z_]+@", text), script
        assert text.startswith("#!/bin/sh\n")
        path = tmp_path / script
        path.write_text(text)
        run(["sh", "-n", str(path)], tmp_path)
    unit = tar_read(parts["data.tar.gz"], "./etc/systemd/system/canwatch.service").decode()
    assert not re.search(r"@[A-Z_]+@", unit)
    for line in (
        "NoNewPrivileges=yes", "ProtectSystem=strict", "PrivateTmp=yes", "ProtectHome=yes",
        "ReadWritePaths=/var/lib/canwatch", "LimitNOFILE=8192", "User=canwatch",
        "Environment=CANWATCH_RECORD_DIR=/var/lib/canwatch/recordings",
        "Environment=CANWATCH_PORT=8080", "EnvironmentFile=-/etc/canwatch/canwatch.env",
    ):  # fmt: skip
        assert line in unit.splitlines(), line


def scratch_install(ipk: Path, root: Path) -> tuple[Path, Path, dict[str, str]]:
    """Lay the package out under ``root`` as opkg would; a stub systemctl records calls."""
    parts = members(ipk)
    target = root / "target"
    control = root / "control"
    for blob, into in ((parts["data.tar.gz"], target), (parts["control.tar.gz"], control)):
        into.mkdir(parents=True)
        with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
            tar.extractall(into, filter="data")
    stubs = root / "stubs"
    stubs.mkdir()
    calls = root / "systemctl.calls"
    (stubs / "systemctl").write_text(f'#!/bin/sh\necho "$*" >> {calls}\n')
    (stubs / "systemctl").chmod(0o755)
    env = {
        "PATH": f"{stubs}:{os.environ['PATH']}",
        "PKG_ROOT": str(target),
        "CANWATCH_PYTHON": sys._base_executable,  # type: ignore[attr-defined]
    }
    return target, control, env


def test_host_package_installs_runs_and_removes_cleanly(host_ipk: Path, tmp_path: Path) -> None:
    target, control, env = scratch_install(host_ipk, tmp_path)
    calls = tmp_path / "systemctl.calls"
    out = run(["sh", str(control / "postinst"), "configure"], tmp_path, BUILD_TIMEOUT_S, **env)
    assert "recording token" in out
    assert calls.read_text().splitlines()[:3] == [
        "daemon-reload", "enable canwatch.service", "restart canwatch.service",
    ]  # fmt: skip
    settings = target / "etc" / "canwatch" / "canwatch.env"
    assert stat.S_IMODE(settings.stat().st_mode) == 0o600
    token = re.search(r"^CANWATCH_TOKEN=(\S{20,})$", settings.read_text(), re.M)
    assert token is not None
    assert "canwatch:" in (target / "etc" / "passwd").read_text()  # systemd-sysusers --root
    canwatch = target / "opt" / "canwatch" / "venv" / "bin" / "canwatch"
    assert run([str(canwatch), "--version"], tmp_path).strip() == f"canwatch {VERSION}"
    run([str(canwatch), "demo", "--write", "demo.log", "--duration", "3"], tmp_path)
    report = json.loads(run([str(canwatch), "analyze", "demo.log", "--format", "json"], tmp_path))
    assert report["devices"] and report["heartbeat"]["frames"] > 100

    # the unit as installed, with ExecStart pointing at the venv the postinst built
    if shutil.which("systemd-analyze") is None:
        pytest.fail("systemd-analyze is missing: apt-get install systemd")
    unit = (target / "etc" / "systemd" / "system" / "canwatch.service").read_text()
    unit = unit.replace("/opt/canwatch/venv/bin/canwatch", str(canwatch))
    (tmp_path / "canwatch.service").write_text(unit)
    verify = subprocess.run(
        ["systemd-analyze", "verify", str(tmp_path / "canwatch.service")],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert verify.returncode == 0 and not (verify.stdout + verify.stderr).strip(), verify.stderr

    # again (a reinstall or an upgrade): same token, a fresh venv, restarted
    run(["sh", str(control / "postinst"), "configure"], tmp_path, BUILD_TIMEOUT_S, **env)
    assert token.group(0) in settings.read_text()
    calls.write_text("")
    run(["sh", str(control / "prerm"), "upgrade"], tmp_path, **env)
    assert calls.read_text().splitlines() == ["stop canwatch.service"]  # still enabled
    calls.write_text("")
    run(["sh", str(control / "prerm"), "remove"], tmp_path, **env)
    assert calls.read_text().splitlines() == ["stop canwatch.service", "disable canwatch.service"]
    out = run(["sh", str(control / "postrm"), "remove"], tmp_path, **env)
    assert not (target / "opt" / "canwatch" / "venv").exists()
    assert settings.exists() and "kept" in out  # the team's settings and recordings stay


def test_setup_venv_refuses_a_python_it_has_no_wheels_for(host_ipk: Path, tmp_path: Path) -> None:
    target, _control, env = scratch_install(host_ipk, tmp_path)
    prefix = target / "opt" / "canwatch"
    (prefix / "PYTHON_VERSION").write_text("3.99\n")
    result = subprocess.run(
        ["sh", str(prefix / "setup-venv"), str(prefix)],
        env=clean_env(**env), capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 1 and not (prefix / "venv").exists()
    assert "make ipk PYTHON=" in result.stderr


def test_builder_refuses_bad_parameters(wheel_dir: Path, tmp_path: Path) -> None:
    for bad in ({"python": "313"}, {"glibc": "2.16"}, {"glibc": "latest"}, {"port": 0}):
        kwargs = {"python": "3.13", "glibc": "2.38", "port": 8080, **bad}
        with pytest.raises(build_ipk.BuildError):
            build_ipk.build_ipk(
                dist_dir=wheel_dir, out_dir=tmp_path, arch="aarch64", constraints=LOCK,
                **kwargs,  # type: ignore[arg-type]
            )  # fmt: skip
    with pytest.raises(build_ipk.BuildError, match="make dist"):
        build_ipk.find_canwatch_wheel(tmp_path)


def test_ar_round_trip_and_opkg_versions() -> None:
    blob = build_ipk.ar_archive([("a", b"x"), ("bb", b"yz")], 0)
    assert build_ipk.read_ar(blob) == [("a", b"x"), ("bb", b"yz")]
    assert build_ipk.opkg_version("0.2.0rc1") == "0.2.0~rc1"
    assert build_ipk.opkg_version("1.0.0") == "1.0.0"
