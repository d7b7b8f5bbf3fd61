#!/usr/bin/env bash
# Makes container images from binaries already built on this Debian 12 host,
# without compiling and without a registry (the CI check of the manifests;
# deploy/README.md "Running it on podman"). The images hold the binaries,
# the shared libraries `ldd` finds for them on the host, and the few programs
# the entrypoint uses; nothing else.
#
#   host-image.sh dcm BIN_DIR TAG      dcm-server, dcm, dcm-train (debug info
#                                      stripped) + deploy/docker/entrypoint.sh,
#                                      as the Dockerfile's runtime stage lays
#                                      them out: user 10001, /store, the
#                                      same ENTRYPOINT, CMD and environment
#   host-image.sh router TAG           the host's /usr/sbin/haproxy, user
#                                      10101, as deploy/docker/Dockerfile.router
#   host-image.sh prometheus TAG       the host's /usr/bin/prometheus (Debian's
#                                      2.42, the version compose names), user
#                                      nobody, as the prom/prometheus image
#
# The libraries (about 520 MB for dcm, most of it LibTorch) are one image of
# their own, tagged localhost/dcm-hostlibs:<hash of the library files' paths,
# sizes and times, and of $libs_layout>, made once (30-80 s here, by load) and
# reused while the host's libraries stay the same; the binaries (debug info
# stripped, 7 MB) go on top of it in a layer of their own. Podman runs
# through deploy/podman/podman.sh (runc, ulimits).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
podman=("$here/../podman/podman.sh")

usage() {
  echo "usage: host-image.sh dcm BIN_DIR TAG | router TAG | prometheus TAG" >&2
  exit 2
}

# Part of the library layer's tag: raise it when base_layout or what the
# layer holds changes.
libs_layout=1

# Programs deploy/docker/entrypoint.sh runs besides the dcm binaries.
entrypoint_programs=(/bin/bash /usr/bin/tr /usr/bin/sort /usr/bin/mktemp /usr/bin/env)

# put SRC DST: SRC dereferenced at DST; a hard link where the file system
# allows (no copy), else a copy.
put() {
  local src=$1 dst=$2
  mkdir -p "$(dirname "$dst")"
  ln -f "$(readlink -f "$src")" "$dst" 2>/dev/null || cp -L "$src" "$dst"
}

libraries_of() {
  ldd "$@" 2>/dev/null | awk '$2 == "=>" && $3 ~ /^\// {print $3} $1 ~ /^\/.*ld-linux/ {print $1}' |
    sort -u
}

base_layout() {
  local root=$1 uid=$2 name=$3
  mkdir -p "$root"/{etc,tmp,usr/lib,usr/bin,usr/sbin,lib64}
  ln -sfn usr/lib "$root/lib"
  ln -sfn usr/bin "$root/bin"
  ln -sfn usr/sbin "$root/sbin"
  chmod 1777 "$root/tmp"
  printf 'root:x:0:0:root:/root:/bin/bash\n%s:x:%s:%s::/nonexistent:/usr/sbin/nologin\n' \
    "$name" "$uid" "$uid" >"$root/etc/passwd"
  printf 'root:x:0:\n%s:x:%s:\n' "$name" "$uid" >"$root/etc/group"
}

# stage_libraries ROOT FILE...: every library ldd resolves for the FILEs, at
# the path ldd names under ROOT (/lib is /usr/lib in Debian 12's merged /usr).
stage_libraries() {
  local root=$1
  shift
  local lib
  while IFS= read -r lib; do
    case "$lib" in
      /lib/*) put "$lib" "$root/usr$lib" ;;
      /lib64/*) put "$lib" "$root$lib" ;;
      *) put "$lib" "$root$lib" ;;
    esac
  done < <(libraries_of "$@")
}

import() {
  local root=$1 tag=$2
  shift 2
  local changes=()
  for c in "$@"; do changes+=(--change "$c"); done
  tar -C "$root" --numeric-owner -c . | "${podman[@]}" import -q "${changes[@]}" - "$tag" >/dev/null
}

# program_image BINARY PACKAGE UID USER CONFIG_DIR TAG CHANGE...: an image
# of one host program and its libraries, run as UID (named USER), with an
# empty CONFIG_DIR and, for prometheus, a /prometheus owned by UID.
program_image() {
  local binary=$1 package=$2 uid=$3 user=$4 config_dir=$5 tag=$6
  shift 6
  [ -x "$binary" ] || { echo "host-image: $binary is missing (apt-get install $package)" >&2; exit 1; }
  local root=$work/$package
  base_layout "$root" "$uid" "$user"
  stage_libraries "$root" "$binary"
  put "$binary" "$root$binary"
  mkdir -p "$root$config_dir"
  if [ "$package" = prometheus ]; then install -d -o "$uid" -g "$uid" -m 0755 "$root/prometheus"; fi
  import "$root" "$tag" "$@"
  echo "host-image: made $tag from $binary"
}

work=$(mktemp -d "${TMPDIR:-/tmp}/dcm-host-image.XXXXXX")
trap 'rm -rf "$work"' EXIT

case "${1:-}" in
  dcm)
    [ $# -eq 3 ] || usage
    bin_dir=$2 tag=$3
    binaries=()
    for b in dcm-server dcm dcm-train; do
      if [ ! -x "$bin_dir/$b" ]; then
        echo "host-image: $bin_dir/$b is not built" >&2
        exit 1
      fi
      binaries+=("$bin_dir/$b")
    done
    for p in "${entrypoint_programs[@]}"; do
      [ -x "$p" ] || { echo "host-image: $p is missing on this host" >&2; exit 1; }
    done
    # The library layer, keyed by what it holds.
    key=$(libraries_of "${binaries[@]}" "${entrypoint_programs[@]}" | xargs readlink -f |
      xargs stat -L -c '%n %s %Y' | cat - <(stat -L -c '%n %s %Y' "${entrypoint_programs[@]}") \
        <(echo "layout $libs_layout") |
      sha256sum | cut -c1-16)
    libs_tag=localhost/dcm-hostlibs:$key
    if ! "${podman[@]}" image exists "$libs_tag"; then
      start=$SECONDS
      root=$work/libs
      base_layout "$root" 10001 dcm
      stage_libraries "$root" "${binaries[@]}" "${entrypoint_programs[@]}"
      for p in "${entrypoint_programs[@]}"; do put "$p" "$root/usr/bin/$(basename "$p")"; done
      # /bin/sh runs HEALTHCHECK CMD-SHELL (podman turns exec probes into it).
      ln -s bash "$root/usr/bin/sh"
      install -d -o 10001 -g 10001 -m 0750 "$root/store"
      install -d -o 0 -g 10001 -m 0750 "$root/etc/dcm"
      import "$root" "$libs_tag"
      echo "host-image: made $libs_tag ($(du -sh "$root" | cut -f1), $((SECONDS - start)) s)"
    fi
    ctx=$work/ctx
    mkdir -p "$ctx/bin"
    for b in "${binaries[@]}"; do objcopy --strip-debug "$b" "$ctx/bin/$(basename "$b")"; done
    install -m 0755 "$here/../docker/entrypoint.sh" "$ctx/bin/dcm-entrypoint"
    # The runtime stage of deploy/docker/Dockerfile on the library layer: its
    # instructions but the package installation (RUN, COPY) and apt's ENV.
    {
      echo "FROM $libs_tag"
      echo "COPY bin/ /usr/local/bin/"
      sed -n '/^FROM debian:12 AS runtime$/,$p' "$here/../docker/Dockerfile" | tail -n +2 |
        grep -v -e '^RUN ' -e '^COPY ' -e '^ENV DEBIAN_FRONTEND=' -e '^#'
    } >"$ctx/Containerfile"
    # --format docker: the OCI format has no HEALTHCHECK.
    "${podman[@]}" build -q --format docker --pull=never -f "$ctx/Containerfile" -t "$tag" "$ctx" >/dev/null
    echo "host-image: made $tag from $bin_dir"
    ;;
  router)
    [ $# -eq 2 ] || usage
    # As deploy/docker/Dockerfile.router.
    program_image /usr/sbin/haproxy haproxy 10101 dcm-router /etc/dcm-router "$2" \
      'USER=10101:10101' \
      'ENTRYPOINT=["/usr/sbin/haproxy","-W","-db","-f","/etc/dcm-router/haproxy.cfg"]' \
      'STOPSIGNAL=SIGUSR1'
    ;;
  prometheus)
    [ $# -eq 2 ] || usage
    # As the prom/prometheus image: user nobody, data in /prometheus.
    program_image /usr/bin/prometheus prometheus 65534 nobody /etc/prometheus "$2" \
      'USER=65534:65534' 'WORKDIR=/prometheus' 'ENTRYPOINT=["/usr/bin/prometheus"]' \
      'CMD=["--config.file=/etc/prometheus/prometheus.yml","--storage.tsdb.path=/prometheus"]'
    ;;
  *) usage ;;
esac
