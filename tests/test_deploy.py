"""Deployment files: docker-compose.yml, the Dockerfile and the SystemCore systemd unit.

No Docker engine runs here, so the image is not built; what can be checked without one
is: the compose file validates (Debian's docker-compose, installed by
scripts/install-docker-compose.sh when missing), its settings are real canwatch
settings, every path the Dockerfile copies exists and is not excluded from the build
context, and the unit's ExecStart is accepted by the real ``canwatch serve``.
"""

from __future__ import annotations

import fnmatch
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from canwatch.cli import build_parser
from canwatch.config import Settings
from canwatch.sources.bus import parse_bus_spec
from canwatch.spec import SHARED_ENV

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"
DOCKERIGNORE = ROOT / ".dockerignore"
UNIT = ROOT / "deploy" / "canwatch.service"
INSTALL_SCRIPT = ROOT / "scripts" / "install-docker-compose.sh"
SYSTEMCORE_BUSES = [f"can_s{i}" for i in range(5)]


def clean_env() -> dict[str, str]:
    """This environment without CANWATCH_* (a developer's settings must not leak in)."""
    return {k: v for k, v in os.environ.items() if not k.startswith("CANWATCH_")}


@pytest.fixture(scope="session")
def empty_env_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Passed as --env-file, so a developer's .env beside the compose file is not read."""
    path = tmp_path_factory.mktemp("compose") / "empty.env"
    path.write_text("")
    return path


# ---------------------------------------------------------------------- compose


@pytest.fixture(scope="session")
def docker_compose() -> str:
    found = shutil.which("docker-compose")
    if found:
        return found
    if shutil.which("apt-get") is None:
        pytest.skip("docker-compose missing and no apt-get to install it with")
    result = subprocess.run(
        ["bash", str(INSTALL_SCRIPT)], capture_output=True, text=True, timeout=600, check=False
    )
    found = shutil.which("docker-compose")
    if result.returncode != 0 or not found:
        pytest.fail(f"scripts/install-docker-compose.sh failed:\n{result.stdout}{result.stderr}")
    return found


def compose_config(docker_compose: str, env_file: Path, **env: str) -> dict[str, object]:
    result = subprocess.run(
        [docker_compose, "--env-file", str(env_file), "-f", str(COMPOSE), "config"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        env={**clean_env(), **env},
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr
    doc = yaml.safe_load(result.stdout)
    assert isinstance(doc, dict)
    return doc


def test_compose_file_validates(docker_compose: str, empty_env_file: Path) -> None:
    result = subprocess.run(
        [docker_compose, "--env-file", str(empty_env_file), "-f", str(COMPOSE), "config", "-q"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        env=clean_env(),
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""


def test_compose_service_sees_host_can_and_keeps_recordings(
    docker_compose: str, empty_env_file: Path
) -> None:
    doc = compose_config(docker_compose, empty_env_file)
    services = doc["services"]
    assert isinstance(services, dict) and list(services) == ["canwatch"]
    svc = services["canwatch"]
    assert svc["network_mode"] == "host"  # SocketCAN interfaces are the host's
    assert svc["build"]["dockerfile"] == "Dockerfile"
    assert Path(svc["build"]["context"]) == ROOT
    mounts = [
        v.split(":") if isinstance(v, str) else [v["source"], v["target"]] for v in svc["volumes"]
    ]
    assert mounts[0][:2] == ["recordings", "/recordings"]
    assert "recordings" in doc["volumes"]
    assert svc["environment"]["CANWATCH_RECORD_DIR"] == "/recordings"
    assert "ports" not in svc  # meaningless with host networking


def test_compose_environment_is_canwatch_settings(
    docker_compose: str, empty_env_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    doc = compose_config(
        docker_compose,
        empty_env_file,
        CANWATCH_BUSES="socketcan:can_s0,socketcan:can_s1",
        CANWATCH_TOKEN="t0k",
    )
    env = doc["services"]["canwatch"]["environment"]  # type: ignore[index]
    fields = {f"CANWATCH_{name.upper()}" for name in Settings.model_fields}
    assert set(env) <= fields, f"not canwatch settings: {set(env) - fields}"
    for key in list(os.environ):
        if key.startswith("CANWATCH_"):
            monkeypatch.delenv(key)
    for key, value in env.items():
        monkeypatch.setenv(key, str(value))
    settings = Settings()  # what `canwatch serve` builds from the container's env
    assert settings.buses == ["socketcan:can_s0", "socketcan:can_s1"]
    assert settings.token == "t0k"
    assert settings.record_dir == Path("/recordings") and settings.record is False
    assert settings.port == 8080 and settings.bitrate == 1_000_000


def test_compose_defaults_without_a_dotenv(
    docker_compose: str, empty_env_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = compose_config(docker_compose, empty_env_file)["services"]["canwatch"]["environment"]  # type: ignore[index]
    assert env["CANWATCH_BUSES"] == "socketcan:can0"
    for key in list(os.environ):
        if key.startswith("CANWATCH_"):
            monkeypatch.delenv(key)
    for key, value in env.items():
        monkeypatch.setenv(key, str(value))
    assert Settings().token in (None, "")  # empty: the server makes one up and logs it


# ---------------------------------------------------------------------- Dockerfile


def dockerfile_instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) with continuation lines joined and comments dropped."""
    out: list[tuple[str, str]] = []
    pending = ""
    for raw in DOCKERFILE.read_text().splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if line.startswith("#"):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line = pending + line
        pending = ""
        word, _, rest = line.partition(" ")
        out.append((word.upper(), rest.strip()))
    assert not pending, "Dockerfile ends in a continuation"
    return out


def copies() -> list[tuple[list[str], str, str | None]]:
    """(sources, destination, --from stage) of every COPY."""
    out = []
    for word, args in dockerfile_instructions():
        if word != "COPY":
            continue
        parts = shlex.split(args)
        stage = None
        while parts and parts[0].startswith("--"):
            flag = parts.pop(0)
            if flag.startswith("--from="):
                stage = flag.split("=", 1)[1]
        *sources, dest = parts
        assert sources, f"COPY without a source: {args}"
        out.append((sources, dest, stage))
    return out


def ignored(path: str, patterns: list[str]) -> bool:
    """Whether .dockerignore excludes ``path`` or a folder above it (no ``!`` rules)."""
    parts = Path(path.rstrip("/")).parts
    prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
    return any(fnmatch.fnmatch(p, pat) for p in prefixes for pat in patterns)


def dockerignore_patterns() -> list[str]:
    lines = [line.strip() for line in DOCKERIGNORE.read_text().splitlines()]
    patterns = [line for line in lines if line and not line.startswith("#")]
    assert not any(p.startswith("!") for p in patterns), "update ignored() for ! rules"
    return [p.removeprefix("**/").rstrip("/") for p in patterns]


def test_every_copied_path_exists_and_is_in_the_build_context() -> None:
    patterns = dockerignore_patterns()
    checked = 0
    for sources, _, stage in copies():
        if stage is not None:
            continue  # copied from an earlier build stage
        for src in sources:
            assert (ROOT / src).exists(), f"Dockerfile copies {src}, which is not in the repo"
            assert not ignored(src, patterns), f".dockerignore excludes {src}"
            checked += 1
    assert checked >= 5


def test_dockerfile_stages_and_install_steps() -> None:
    instructions = dockerfile_instructions()
    froms = [args for word, args in instructions if word == "FROM"]
    assert froms == ["node:20-slim AS frontend", "python:3.11-slim AS runtime"]
    runs = " ; ".join(args for word, args in instructions if word == "RUN")
    assert "npm ci" in runs and "npm run build" in runs
    assert "pip install -r backend/requirements.lock" in runs
    assert "pip install --no-deps backend" in runs
    assert "iproute2" in runs  # bus health reads `ip -details -statistics -json`
    assert any(word == "USER" and args != "root" for word, args in instructions)
    cmd = next(args for word, args in instructions if word == "CMD")
    entry = next(args for word, args in instructions if word == "ENTRYPOINT")
    argv = [*yaml.safe_load(entry), *yaml.safe_load(cmd)]  # JSON arrays
    assert argv[:2] == ["canwatch", "serve"] and argv[argv.index("--host") + 1] == "0.0.0.0"
    build_parser().parse_args(argv[1:])  # the real CLI accepts it


def test_dockerfile_builds_the_package_with_its_data() -> None:
    """The package build copies shared/ and the dashboard in (backend/setup.py): both
    must be in place beside backend/ when ``pip install backend`` runs, and the image
    needs no CANWATCH_SHARED_DIR / CANWATCH_FRONTEND_DIST pointing at a checkout."""
    env: dict[str, str] = {}
    order: list[tuple[str, str]] = []
    for word, args in dockerfile_instructions():
        if word == "ENV":
            for pair in shlex.split(args):
                key, _, value = pair.partition("=")
                env[key] = value
        if word in ("COPY", "RUN"):
            order.append((word, args))
    install = next(i for i, (w, a) in enumerate(order) if "pip install --no-deps backend" in a)
    copied_before = [shlex.split(a) for w, a in order[:install] if w == "COPY"]
    assert ["shared/", "shared/"] in copied_before
    assert ["--from=frontend", "/src/frontend/dist/", "frontend/dist/"] in copied_before
    assert SHARED_ENV not in env and "CANWATCH_FRONTEND_DIST" not in env
    settings_env = {f"CANWATCH_{name.upper()}" for name in Settings.model_fields}
    canwatch_env = {k for k in env if k.startswith("CANWATCH_")}
    assert canwatch_env <= settings_env, canwatch_env - settings_env
    assert env["CANWATCH_RECORD_DIR"] == "/recordings"


# ---------------------------------------------------------------------- systemd


def unit_sections() -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> values (systemd allows repeated keys), continuations joined."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    pending = ""
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith(("#", ";"))):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line, pending = pending + line, ""
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        assert current is not None, f"key outside a section: {line}"
        key, eq, value = line.partition("=")
        assert eq, f"not key=value: {line}"
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def exec_start() -> list[str]:
    (command,) = unit_sections()["Service"]["ExecStart"]
    return shlex.split(command)


def test_unit_structure() -> None:
    sections = unit_sections()
    assert set(sections) == {"Unit", "Service", "Install"}
    service = sections["Service"]
    assert service["Restart"] == ["on-failure"]
    assert service["User"] != ["root"] and service["User"][0]
    assert service["EnvironmentFile"][0].startswith("/etc/canwatch/")
    assert sections["Install"]["WantedBy"] == ["multi-user.target"]
    assert "AF_CAN" in service["RestrictAddressFamilies"][0]
    assert "AF_NETLINK" in service["RestrictAddressFamilies"][0]  # `ip` for bus health
    # the open-file limit leaves room for every connection canwatch allows (issue 14)
    from canwatch.api.connections import connection_cap
    from canwatch.config import Settings

    (limit,) = service["LimitNOFILE"]
    default = Settings().max_connections
    assert connection_cap(default, int(limit)) == default


def test_unit_exec_start_is_accepted_by_canwatch_serve() -> None:
    argv = exec_start()
    assert Path(argv[0]).name == "canwatch" and argv[1] == "serve"
    assert "--token" not in argv  # from the EnvironmentFile: not visible in `ps`
    args = build_parser().parse_args(argv[1:])
    assert args.host == "0.0.0.0"
    assert [parse_bus_spec(b).channel for b in args.buses] == SYSTEMCORE_BUSES
    # and the installed command's own help lists every option used
    exe = Path(sys.executable).with_name("canwatch")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "canwatch.cli"]
    help_text = subprocess.run(
        [*cmd, "serve", "--help"], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    for option in (a for a in argv[2:] if a.startswith("--")):
        assert re.search(rf"(^|\s){re.escape(option)}\b", help_text), option


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze missing")
def test_unit_passes_systemd_analyze_verify(tmp_path: Path) -> None:
    # verify checks that ExecStart's binary exists: point it at this checkout's canwatch
    exe = Path(sys.executable).with_name("canwatch")
    if not exe.exists():
        pytest.skip("no canwatch entry point beside this Python")
    text = UNIT.read_text().replace(exec_start()[0], str(exe))
    unit = tmp_path / "canwatch.service"
    unit.write_text(text)
    result = subprocess.run(
        ["systemd-analyze", "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    ours = [line for line in (result.stdout + result.stderr).splitlines() if "canwatch" in line]
    assert result.returncode == 0 and not ours, result.stdout + result.stderr


# ----------------------------------------------------------------- install script


def test_install_script_is_idempotent(docker_compose: str) -> None:
    for _ in range(2):
        result = subprocess.run(
            ["bash", str(INSTALL_SCRIPT)], capture_output=True, text=True, timeout=60, check=False
        )
        assert result.returncode == 0, result.stderr
        assert "already installed" in result.stdout
    check = subprocess.run(
        ["bash", str(INSTALL_SCRIPT), "--check"], capture_output=True, check=False
    )
    assert check.returncode == 0
    assert os.access(INSTALL_SCRIPT, os.X_OK)
