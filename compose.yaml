# The Ragno stack, one description for Docker Compose and for `ragno up` (local processes).
# docs/launching.md explains how each key maps to a local process.
#
#   ragno up                       router, sim, gait, reflex, planner (profile sim, the default)
#   ragno up --profile hardware    the real robot: bridge instead of sim
#   ragno up --profile hil         the real firmware in simavr driving the MuJoCo robot
#   ragno up -p sim -p record      ... and record ragno/** to MCAP (also: vision, viewer;
#                                  vision wants RAGNO_SIM_CAMERA=true)
#   docker compose --profile sim up   the same in containers (Docker has no default profile)
name: ragno

x-ragno:
  # Profiles `ragno up` activates when neither --profile nor COMPOSE_PROFILES names one.
  default_profiles: [sim]

# Every ragno service finds the router through these; on another host set
# RAGNO_ZENOH_CONNECT=tcp/<router-host>:7447 (`ragno up` maps tcp/router:... to 127.0.0.1).
x-ragno-env: &ragno-env
  RAGNO_ROBOT: ${RAGNO_ROBOT:-ragno1}
  RAGNO_ZENOH_MODE: ${RAGNO_ZENOH_MODE:-client}
  RAGNO_ZENOH_CONNECT: ${RAGNO_ZENOH_CONNECT:-tcp/router:${RAGNO_ZENOH_PORT:-7447}}
  RAGNO_LOG: ${RAGNO_LOG:-INFO}

# Health checks: a service answers its parameter queryable once its Node is open.
# start_interval polls fast while a service boots (Docker Engine >= 25; older ones ignore it);
# afterwards every 30 s, as each probe is a short process with its own Zenoh session
# (~0.5 s of CPU).
x-ragno-health: &ragno-health
  interval: 30s
  timeout: 5s
  retries: 3
  start_period: 30s
  start_interval: 500ms

x-ragno-service: &ragno-service
  image: ragno:latest
  build:
    context: .
    dockerfile: Dockerfile
  init: true                     # tini as PID 1: forwards SIGTERM, reaps zombies
  environment: *ragno-env
  restart: on-failure
  stop_grace_period: 3s
  depends_on:
    router: {condition: service_healthy}

services:
  router:
    image: eclipse/zenoh:${RAGNO_ZENOH_VERSION:-1.10.2}
    # zenohd; its REST plugin on :8000 (inside the network only) serves the health check.
    # Secure mode (mutual TLS, access control; docs/security.md): add compose.secure.yaml,
    # which runs zenohd with the zenohd.json5 that `ragno secure init` writes.
    command: ["--listen", "tcp/0.0.0.0:${RAGNO_ZENOH_PORT:-7447}", "--rest-http-port", "8000"]
    ports: ["${RAGNO_ZENOH_PORT:-7447}:${RAGNO_ZENOH_PORT:-7447}"]
    restart: unless-stopped
    stop_grace_period: 3s
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/local/router"]
      interval: 10s
      timeout: 3s
      retries: 3
      start_period: 10s
      start_interval: 200ms
    x-ragno-local:
      # No zenohd on these hosts: the Python binding's router, same endpoint.
      command: ["ragno", "router", "--listen",
                "${RAGNO_ROUTER_LISTEN:-tcp/0.0.0.0:${RAGNO_ZENOH_PORT:-7447}}"]
      healthcheck:
        test: ["CMD", "python", "-c",
               "import socket; socket.create_connection(('127.0.0.1', ${RAGNO_ZENOH_PORT:-7447}), 1).close()"]
        interval: 10s
        timeout: 3s
        retries: 3
        start_period: 10s
        start_interval: 100ms

  sim:
    <<: *ragno-service
    command: ["ragno", "sim"]
    ulimits: {rtprio: 20, nice: 30}  # its real-time class as user ragno (docs/timing.md)
    profiles: [sim]
    environment:
      <<: *ragno-env
      MUJOCO_GL: ${MUJOCO_GL:-egl}
      RAGNO_SIM_CAMERA: ${RAGNO_SIM_CAMERA:-false}   # true for the vision profile
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "sim", "--ping"]}

  hil:
    <<: *ragno-service
    image: ragno:hil
    build:
      context: .
      dockerfile: Dockerfile
      args:
        RAGNO_APT_EXTRA: gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavrparts1 libelf-dev make gcc libc6-dev
    # The MuJoCo robot driven by the real firmware in simavr (same keys as sim and bridge).
    command: ["ragno", "hil"]
    profiles: [hil]
    stop_grace_period: 5s          # the harness, its bridge child and the pty
    environment:
      <<: *ragno-env
      MUJOCO_GL: ${MUJOCO_GL:-egl}
      RAGNO_HIL_DIR: ${RAGNO_HIL_DIR:-/tmp/ragno-hil-${RAGNO_ROBOT:-ragno1}}
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "hil", "--ping"]}

  bridge:
    <<: *ragno-service
    command: ["ragno", "bridge"]
    ulimits: {rtprio: 20, nice: 30}  # its real-time class as user ragno (docs/timing.md)
    profiles: [hardware]
    devices: ["${RAGNO_SERIAL_DEVICE:-/dev/rfcomm0}:${RAGNO_SERIAL_DEVICE:-/dev/rfcomm0}"]
    environment:
      <<: *ragno-env
      RAGNO_SERIAL_DEVICE: ${RAGNO_SERIAL_DEVICE:-/dev/rfcomm0}
      RAGNO_BRIDGE_DEVICE: ${RAGNO_SERIAL_DEVICE:-/dev/rfcomm0}   # the bridge's `device` param
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "bridge", "--ping"]}

  gait:
    <<: *ragno-service
    command: ["ragno", "gait"]
    ulimits: {rtprio: 20, nice: 30}  # its real-time class as user ragno (docs/timing.md)
    restart: on-failure
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "gait", "--ping"]}

  reflex:
    <<: *ragno-service
    command: ["ragno", "reflex"]
    ulimits: {rtprio: 20, nice: 30}  # its real-time class as user ragno (docs/timing.md)
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "reflex", "--ping"]}

  planner:
    <<: *ragno-service
    command: ["ragno", "planner"]
    # The planner's first command should reach a gait service that is listening.
    depends_on:
      router: {condition: service_healthy}
      gait: {condition: service_healthy}
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "planner", "--ping"]}

  vision:
    <<: *ragno-service
    command: ["ragno", "vision"]
    profiles: [vision]
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "vision", "--ping"]}

  recorder:
    <<: *ragno-service
    command: ["ragno", "record"]
    profiles: [record]
    stop_grace_period: 10s       # time to close the MCAP file cleanly
    working_dir: /app
    volumes: ["./runs:/app/runs"]
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "recorder", "--ping"]}

  console:
    <<: *ragno-service
    # The operator's web console; open http://<host>:8080 (ragno up -p sim -p console).
    command: ["ragno", "console", "--host", "0.0.0.0"]
    profiles: [console]
    ports: ["${RAGNO_CONSOLE_PORT:-8080}:8080"]
    x-ragno-local:
      command: ["ragno", "console", "--host", "${RAGNO_CONSOLE_HOST:-127.0.0.1}"]
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "console", "--ping"]}

  foxglove:
    <<: *ragno-service
    image: ragno:foxglove
    build:
      context: .
      dockerfile: Dockerfile
      args:
        RAGNO_PIP_EXTRA: foxglove-sdk==0.30.3    # the optional extra ragno[foxglove]
    # The robot live in the Foxglove app, its Teleop panel driving: open a Foxglove
    # WebSocket connection to ws://<host>:8765 (ragno up -p sim -p foxglove).
    command: ["ragno", "foxglove", "--host", "0.0.0.0"]
    profiles: [foxglove]
    ports: ["${RAGNO_FOXGLOVE_PORT:-8765}:8765"]
    x-ragno-local:
      command: ["ragno", "foxglove", "--host", "${RAGNO_FOXGLOVE_HOST:-127.0.0.1}",
                "--port", "${RAGNO_FOXGLOVE_PORT:-8765}"]
    healthcheck: {<<: *ragno-health, test: ["CMD", "ragno", "params", "foxglove", "--ping"]}

  viewer:
    <<: *ragno-service
    command: ["ragno", "view"]
    profiles: [viewer]
    restart: "no"
