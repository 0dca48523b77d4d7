# canwatch with Docker Compose: `docker compose up -d` (or `docker-compose up -d`).
#
# Settings come from the environment or a .env file beside this file, e.g.
#   CANWATCH_BUSES=socketcan:can0,socketcan:can1
#   CANWATCH_TOKEN=a-long-random-string     (without it one is made up and logged)
# Bring the CAN interfaces up on the host first (docs/deploy.md).
services:
  canwatch:
    build:
      context: .
      dockerfile: Dockerfile
    image: canwatch:latest
    # SocketCAN interfaces belong to the host's network namespace: a container sees
    # can0 / can_s0 only with host networking. The dashboard is then on the host's
    # port CANWATCH_PORT (8080).
    network_mode: host
    restart: unless-stopped
    environment:
      CANWATCH_BUSES: ${CANWATCH_BUSES:-socketcan:can0}
      CANWATCH_TOKEN: ${CANWATCH_TOKEN:-}
      CANWATCH_PORT: ${CANWATCH_PORT:-8080}
      CANWATCH_BITRATE: ${CANWATCH_BITRATE:-1000000}
      CANWATCH_RECORD_DIR: /recordings
      CANWATCH_RECORD: ${CANWATCH_RECORD:-false}
    volumes:
      - recordings:/recordings
    # Receiving on a CAN_RAW socket and serving HTTP on a port above 1024 need no
    # privileges at all.
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    # A USB slcan adapter (slcanfast:/dev/ttyACM0) must be passed in explicitly:
    # devices:
    #   - /dev/ttyACM0:/dev/ttyACM0

volumes:
  recordings:
