#!/usr/bin/env bash
# Set up the canwatch dashboard (frontend/): idempotent, quiet unless something fails.
#   1. npm ci            when frontend/node_modules is missing or older than package-lock.json
#   2. Debian chromium   when /usr/bin/chromium is missing and we are root (e2e tests only)
#   3. npm run build     when frontend/dist is missing or older than its sources
# Options: --no-browser (skip 2; also CANWATCH_SKIP_BROWSER=1), --no-build (skip 3),
#          --force-build (always run 3).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
FE="$ROOT/frontend"
NO_BROWSER="${CANWATCH_SKIP_BROWSER:-0}"
NO_BUILD=0
FORCE_BUILD=0

for arg in "$@"; do
  case "$arg" in
    --no-browser) NO_BROWSER=1 ;;
    --no-build) NO_BUILD=1 ;;
    --force-build) FORCE_BUILD=1 ;;
    -h | --help)
      sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'
      exit 0
      ;;
    *)
      echo "setup-frontend: unknown option '$arg' (try --help)" >&2
      exit 2
      ;;
  esac
done

log() { printf 'setup-frontend: %s\n' "$*"; }
die() {
  printf 'setup-frontend: error: %s\n' "$*" >&2
  exit 1
}

# Run a step with its output in a temp file; show that output only when it fails.
OUT="$(mktemp)"
trap 'rm -f "$OUT"' EXIT
quiet() {
  if ! "$@" >"$OUT" 2>&1; then
    cat "$OUT" >&2
    return 1
  fi
}

[ -f "$FE/package.json" ] || die "no $FE/package.json (run from a canwatch checkout)"
command -v node >/dev/null 2>&1 || die "node not found: the dashboard needs Node.js >= 20.19 and npm"
command -v npm >/dev/null 2>&1 || die "npm not found: the dashboard needs Node.js >= 20.19 and npm"
node -e 'const [a, b] = process.versions.node.split(".").map(Number); process.exit(a > 20 || (a === 20 && b >= 19) ? 0 : 1)' ||
  die "Node.js $(node --version) is too old: Vite 8 needs >= 20.19"

# 1. npm packages. npm ci writes node_modules/.package-lock.json last, so its mtime says
#    when the last complete install finished.
installed="$FE/node_modules/.package-lock.json"
if [ ! -f "$installed" ] || [ "$FE/package-lock.json" -nt "$installed" ] || [ "$FE/package.json" -nt "$installed" ]; then
  log "installing npm packages (npm ci)"
  (cd "$FE" && quiet npm ci --no-audit --no-fund --loglevel=error) ||
    die "npm ci failed (package.json and package-lock.json out of sync? run 'npm install' in frontend/ and commit the lock)"
fi

# 2. Browser for the Playwright e2e tests: Debian's chromium, never a downloaded build.
if [ "$NO_BROWSER" != 1 ] && [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    log "installing Debian chromium for the e2e tests (apt-get)"
    quiet apt-get update -qq || die "apt-get update failed"
    DEBIAN_FRONTEND=noninteractive quiet apt-get install -y -qq chromium fonts-liberation ||
      die "apt-get install chromium failed"
  else
    log "note: /usr/bin/chromium is missing; only the e2e tests need it (as root: apt-get install chromium)"
  fi
fi

# 3. Build frontend/dist (served by the backend at /) when any input is newer than the
#    last build. Vite empties dist/ on each build, so the stamp is written afterwards.
stamp="$FE/dist/.build-stamp"
needs_build() {
  [ "$FORCE_BUILD" = 1 ] && return 0
  [ -f "$FE/dist/index.html" ] && [ -f "$stamp" ] || return 0
  [ -n "$(find "$FE/src" "$FE/public" "$FE/index.html" "$FE/vite.config.ts" "$FE/svelte.config.js" \
    "$FE/tsconfig.json" "$FE/package.json" "$FE/package-lock.json" "$ROOT/shared/frc" \
    -newer "$stamp" -print -quit 2>/dev/null)" ]
}
if [ "$NO_BUILD" != 1 ] && needs_build; then
  log "building frontend/dist"
  (cd "$FE" && quiet npm run --silent build) || die "vite build failed (output above)"
  touch "$stamp"
fi
