# canwatch in one image: the dashboard (built here) served by the backend.
#
#   docker build -t canwatch .
#   docker run --rm --network host -e CANWATCH_BUSES=socketcan:can0 canwatch
#
# or `docker compose up` (docker-compose.yml). Configuration is by CANWATCH_*
# environment variables (backend/canwatch/config.py): CANWATCH_BUSES, CANWATCH_TOKEN,
# CANWATCH_PORT, CANWATCH_RECORD_DIR, ... The host's SocketCAN interfaces are only
# visible with host networking; bring them up on the host (docs/deploy.md).

# ---------------------------------------------------------------- frontend build
FROM node:20-slim AS frontend
WORKDIR /src/frontend
# Dependencies first, so a source change does not reinstall node_modules.
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
# The dashboard imports the spec tables from ../shared (never copied into frontend/).
COPY shared/ /src/shared/
COPY frontend/ ./
RUN npm run build

# ----------------------------------------------------------------------- runtime
FROM python:3.11-slim AS runtime
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# iproute2: `ip -details -statistics -json link show` is how bus health (controller
# state, error counters, bus-off count) is read from the kernel.
RUN apt-get update \
    && apt-get install -y --no-install-recommends iproute2 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
# Pinned dependencies first (a layer that changes only with the lock), then the
# package itself without re-resolving anything. The package build (backend/setup.py)
# copies the spec data (shared/) and the built dashboard into the installed package,
# so the checkout layout is only needed while it builds.
COPY backend/requirements.lock backend/requirements.lock
RUN pip install -r backend/requirements.lock
COPY backend/ backend/
COPY shared/ shared/
COPY --from=frontend /src/frontend/dist/ frontend/dist/
RUN pip install --no-deps backend && rm -rf backend shared frontend

# An unprivileged user; /recordings is created here so a new named volume mounted on
# it starts owned by that user.
RUN useradd --system --uid 10001 --user-group --home-dir /app --shell /usr/sbin/nologin canwatch \
    && mkdir -p /recordings \
    && chown canwatch:canwatch /recordings
USER canwatch

# The installed package carries its data; everything else is the compose file's (or
# `docker run -e`) to set.
ENV CANWATCH_RECORD_DIR=/recordings \
    CANWATCH_PORT=8080
VOLUME ["/recordings"]
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/api/health' % os.environ.get('CANWATCH_PORT', '8080'), timeout=4)"]
ENTRYPOINT ["canwatch"]
# Reachable from the pit laptop's browser; without CANWATCH_TOKEN a token is made up
# and printed in the log (`docker compose logs canwatch`).
CMD ["serve", "--host", "0.0.0.0"]
