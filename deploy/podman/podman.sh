#!/usr/bin/env bash
# podman with deploy/podman/containers.conf (runc, ulimits under the host's
# hard limits, host network). Every deploy script calls podman through this.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
export CONTAINERS_CONF=$here/containers.conf
exec podman --runtime "${DCM_OCI_RUNTIME:-/usr/sbin/runc}" "$@"
