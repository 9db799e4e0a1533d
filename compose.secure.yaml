# The secure mode in Docker (docs/security.md): an override of compose.yaml.
#
#   ragno secure init ./secure --router-host <router host>   (writes secure/zenohd.json5 too)
#   RAGNO_SECURE_DIR=./secure docker compose -f compose.yaml -f compose.secure.yaml --profile sim up
#
# zenohd runs with the generated configuration: TLS only, mutual, no scouting, the access
# policy of schemas/keys.yaml. Every service gets the directory (read-only) and
# RAGNO_SECURE_DIR; each presents the certificate of its own name. For a robot on a
# network, mount per service only ca.pem and that service's .pem and .key.
# Locally, `ragno up --secure DIR` does the same without this file.
x-secure-volume: &secure-volume "${RAGNO_SECURE_DIR:?set RAGNO_SECURE_DIR}:/etc/ragno/secure:ro"

services:
  router:
    command: ["--config", "/etc/ragno/secure/zenohd.json5", "--rest-http-port", "8000"]
    volumes: [*secure-volume]
  sim:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  hil:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  bridge:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  gait:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  reflex:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  planner:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  vision:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  recorder:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  console:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  foxglove:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
  viewer:
    volumes: [*secure-volume]
    environment:
      RAGNO_SECURE_DIR: /etc/ragno/secure
