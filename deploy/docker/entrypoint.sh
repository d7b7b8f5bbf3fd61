#!/usr/bin/env bash
# The container's entrypoint (installed as /usr/local/bin/dcm-entrypoint).
#
#   dcm-entrypoint [server] [FLAG...]   dcm-server with the flags from the
#                                       environment (below), then FLAG...
#   dcm-entrypoint train ARG...         dcm-train train --store $DCM_STORE ARG...
#                                       (dcm-train runs as a child that gets
#                                       the container's SIGTERM: run_child)
#   dcm-entrypoint train-synth [ARG...] writes a seeded synthetic scene into a
#                                       temporary directory and trains on it
#                                       (a demo trainer job; ARG... goes to train;
#                                       DCM_SYNTH_SEED, DCM_SYNTH_FRAMES: the
#                                       scene's seed (1) and frames (2000))
#   dcm-entrypoint health [SERVICE]     one grpc.health.v1 Check against the
#                                       local server (the HEALTHCHECK; SERVICE
#                                       "" = overall, "scene/NAME" = one scene);
#                                       exit 0 only when SERVING
#   dcm-entrypoint dcm|dcm-server|dcm-train|dcm-bench ARG...   that binary
#   dcm-entrypoint PROGRAM ARG...       anything else runs as given
#
# Server flags from the environment, so a Kubernetes ConfigMap or a compose
# file sets them without rewriting the command:
#   DCM_STORE (default /store)        -> --store
#   DCM_FLAG_<NAME>=VALUE             -> --<name>=VALUE, NAME lower-cased with
#                                        '_' -> '-' (DCM_FLAG_KEEP_VERSIONS=3
#                                        -> --keep-versions=3); VALUE "true"
#                                        gives the bare flag, "false" or empty
#                                        omits it
#   An admin-token or TLS file that cannot be read is an error, so a missing
#   Secret fails the start with one clear line (exit 64).
# DCM_ENTRYPOINT_DRY_RUN=1 prints the command (one argument per line) instead
# of running it; tests use it.
set -euo pipefail

store=${DCM_STORE:-/store}
bindir=${DCM_BIN_DIR:-/usr/local/bin}

run() {
  if [ "${DCM_ENTRYPOINT_DRY_RUN:-0}" = "1" ]; then
    printf '%s\n' "$@"
    exit 0
  fi
  exec "$@"
}

# Runs the command as a child and passes SIGTERM (and SIGINT) on to it; exits with
# its status. For programs that install no SIGTERM handler (dcm-train): as a
# container's PID 1 they would ignore the engine's SIGTERM and be killed only
# after the grace period.
run_child() {
  if [ "${DCM_ENTRYPOINT_DRY_RUN:-0}" = "1" ]; then
    printf '%s\n' "$@"
    exit 0
  fi
  "$@" &
  local child=$! status=0
  # SIGINT too goes on as SIGTERM: a background child ignores SIGINT.
  trap 'kill -TERM "$child" 2>/dev/null' TERM INT
  # wait returns early when a trapped signal arrives; wait again for the
  # child's own exit status.
  wait "$child" || status=$?
  while kill -0 "$child" 2>/dev/null; do
    status=0
    wait "$child" || status=$?
  done
  exit "$status"
}

# Prints the --flag=value arguments of every DCM_FLAG_* variable, sorted by
# name so the command line is deterministic.
env_flags() {
  local var name value
  while IFS= read -r var; do
    name=${var#DCM_FLAG_}
    name=$(tr '[:upper:]_' '[:lower:]-' <<<"$name")
    value=${!var}
    case "$value" in
      "" | false) continue ;;
      true) printf -- '--%s\n' "$name" ;;
      *)
        case "$name" in
          admin-token-file | tls-cert | tls-key | tls-client-ca)
            if [ ! -r "$value" ]; then
              echo "dcm-entrypoint: $var: cannot read $value" >&2
              exit 64
            fi
            ;;
        esac
        printf -- '--%s=%s\n' "$name" "$value"
        ;;
    esac
  done < <(compgen -v DCM_FLAG_ | sort)
}

cmd=${1:-server}
if [ $# -gt 0 ]; then shift; fi
case "$cmd" in
  -*)
    set -- "$cmd" "$@"
    cmd=server
    ;;
esac

case "$cmd" in
  server)
    flags_text=$(env_flags)  # set -e: a bad flag file stops here
    flags=()
    if [ -n "$flags_text" ]; then mapfile -t flags <<<"$flags_text"; fi
    run "$bindir/dcm-server" "--store=$store" "${flags[@]}" "$@"
    ;;
  train)
    run_child "$bindir/dcm-train" train "--store=$store" "$@"
    ;;
  train-synth)
    work=$(mktemp -d "${TMPDIR:-/tmp}/dcm-synth.XXXXXX")
    if [ "${DCM_ENTRYPOINT_DRY_RUN:-0}" != "1" ]; then
      "$bindir/dcm-train" data synth --out "$work/data" --seed "${DCM_SYNTH_SEED:-1}" \
        --frames "${DCM_SYNTH_FRAMES:-2000}"
    fi
    run_child "$bindir/dcm-train" train --data-root "$work/data" \
      --scene-file "$work/data/scenes.json" --out "$work/run" "--store=$store" "$@"
    ;;
  health)
    address=${DCM_HEALTH_ADDRESS:-127.0.0.1:${DCM_GRPC_PORT:-50051}}
    # DCM_HEALTH_ARGS: extra global dcm flags, e.g. "--tls-ca=/etc/dcm/tls/ca.crt
    # --tls-server-name=dcm" when the server has TLS.
    read -r -a extra <<<"${DCM_HEALTH_ARGS:-}"
    service=()
    if [ -n "${1:-}" ]; then service=("--service=$1"); fi
    run "$bindir/dcm" "--address=$address" --deadline-ms=2000 --retries=0 "${extra[@]}" \
      health "${service[@]}"
    ;;
  dcm-train)
    run_child "$bindir/$cmd" "$@"
    ;;
  dcm | dcm-server | dcm-bench)
    run "$bindir/$cmd" "$@"
    ;;
  *)
    run "$cmd" "$@"
    ;;
esac
