#!/usr/bin/env bash
# Install Debian's docker-compose (the Python "v1" tool) when it is missing.
#
# canwatch needs it only to validate docker-compose.yml (`docker-compose config -q`,
# tests/test_deploy.py): it parses and checks a compose file without a Docker engine.
# Idempotent: does nothing when docker-compose is already on PATH. Runs apt-get
# update only when apt does not know the package yet. Needs root or sudo.
#   scripts/install-docker-compose.sh          install if missing
#   scripts/install-docker-compose.sh --check  exit 0 if installed, 1 if not
set -euo pipefail

log() { printf 'install-docker-compose: %s\n' "$*"; }
die() {
  printf 'install-docker-compose: error: %s\n' "$*" >&2
  exit 1
}

if command -v docker-compose >/dev/null 2>&1; then
  log "already installed: $(docker-compose version --short 2>/dev/null || echo unknown version)"
  exit 0
fi
if [ "${1:-}" = "--check" ]; then
  log "not installed"
  exit 1
fi
command -v apt-get >/dev/null 2>&1 || die "apt-get not found: install docker-compose with your system's package manager"

SUDO=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || die "run as root or install sudo"
  SUDO=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive

# An image fresh from a registry has no package lists: apt-cache knows nothing yet.
if ! apt-cache show docker-compose >/dev/null 2>&1; then
  log "apt-get update"
  "${SUDO[@]}" apt-get update -qq || die "apt-get update failed (no network to the Debian mirrors?)"
fi
log "apt-get install --no-install-recommends docker-compose"
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends docker-compose >/dev/null ||
  die "apt-get install docker-compose failed"
command -v docker-compose >/dev/null 2>&1 || die "installed, but docker-compose is not on PATH"
log "installed: $(docker-compose version --short 2>/dev/null || echo unknown version)"
