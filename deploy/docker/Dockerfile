# syntax=docker/dockerfile:1
# dcm: multi-stage image on Debian 12. Build from the repository root:
#   docker build -f deploy/docker/Dockerfile -t dcm:dev .
#   podman build --format docker --pull=never --build-arg DCM_BINARIES=build \
#     -f deploy/docker/Dockerfile -t dcm:dev .
# (podman: --format docker keeps the HEALTHCHECK, which the OCI format drops;
# buildah takes the ARG in `FROM ${DCM_BINARIES}` for a stage name only when
# it is given with --build-arg, otherwise it looks for an image "build".)
# Binaries built on a Debian 12 host instead of compiled here:
#   deploy/docker/build-stage.sh --from-build BUILD_DIR . .dcm-prebuilt
#   docker build --build-arg DCM_BINARIES=prebuilt -f deploy/docker/Dockerfile -t dcm:dev .
# (the build stage is then skipped). Every RUN calls a script in deploy/docker/
# so CI runs the same steps on the host (tests/deploy/deploy_test.py):
# build-stage.sh, runtime-stage.sh, entrypoint.sh.
ARG DCM_BINARIES=build

# ---- build: compilers and -dev packages (scripts/setup), scripts/build -------
FROM debian:12 AS build
ENV DEBIAN_FRONTEND=noninteractive
# scripts/setup installs the -dev packages; copied alone first so the layer is
# cached until the package list changes.
COPY scripts/setup /src/scripts/setup
RUN bash /src/scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN DCM_REQUIRE_ALL=1 BUILD_DIR=/build bash /src/deploy/docker/build-stage.sh /src /opt/dcm

# ---- prebuilt: the binaries of build-stage.sh --from-build, from the context --
FROM debian:12 AS prebuilt
COPY .dcm-prebuilt/bin/ /opt/dcm/bin/

FROM ${DCM_BINARIES} AS binaries

# ---- runtime: shared libraries only, non-root ---------------------------------
FROM debian:12 AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/docker/runtime-stage.sh deploy/docker/runtime-packages.txt /tmp/dcm-runtime/
RUN bash /tmp/dcm-runtime/runtime-stage.sh install && rm -rf /tmp/dcm-runtime
COPY --from=binaries /opt/dcm/bin/ /usr/local/bin/

# The store is a volume: share it between the server and the trainer (RWX
# volume, or a directory synced from an object store; deploy/README.md).
VOLUME ["/store"]
ENV DCM_STORE=/store \
    DCM_FLAG_ADDRESS=0.0.0.0:50051 \
    DCM_FLAG_METRICS_ADDRESS=0.0.0.0:9464
# 50051: gRPC (Predict, admin, grpc.health.v1); 9464: HTTP /metrics.
EXPOSE 50051 9464
USER 10001:10001
WORKDIR /store
# grpc.health.v1 Check of the overall service "" (SERVING after the first
# store scan, NOT_SERVING while draining), with the project's own client.
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["/usr/local/bin/dcm-entrypoint", "health"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/dcm-entrypoint"]
CMD ["server"]
