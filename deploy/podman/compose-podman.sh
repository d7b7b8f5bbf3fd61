#!/usr/bin/env bash
# The podman that podman-compose runs (podman-compose --podman-path THIS):
# deploy/podman/podman.sh, with a compose project on the host's network.
# podman-compose 1.0.3 (Debian 12) puts every container on the project's
# networks (--net NET --network-alias SERVICE) even with network_mode: host,
# which podman refuses. So the override file names the project's network
# "host" (external: true, name: host); this script answers podman-compose's
# `network exists host` and drops the aliases, which podman allows on bridge
# networks only. Nothing else changes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
if [ "$*" = "network exists host" ]; then exit 0; fi
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --network-alias) shift 2 ;;
    --network-alias=*) shift ;;
    *) args+=("$1"); shift ;;
  esac
done
exec "$here/podman.sh" "${args[@]}"
