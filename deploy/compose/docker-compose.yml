# dcm with docker compose: the server, a one-shot trainer that publishes into
# the shared store volume, Prometheus scraping the server's /metrics, and
# Grafana with the dcm dashboard provisioned (deploy/grafana/).
#   cd deploy/compose && docker compose up --build
#   docker compose run --rm trainer            # train again: v2 is hot-reloaded
# Ports on the host (loopback only): 50051 gRPC, 9464 /metrics, 9090 Prometheus,
# 3000 Grafana (dashboard "dcm-server", anonymous viewers).
name: dcm

x-image: &image
  image: dcm:dev
  build:
    context: ../..
    dockerfile: deploy/docker/Dockerfile

services:
  server:
    <<: *image
    command: ["server"]
    environment:
      DCM_FLAG_THREADS: "2"
      DCM_FLAG_KEEP_VERSIONS: "3"
      DCM_FLAG_LOG_LEVEL: info
      DCM_FLAG_ADMIN_TOKEN_FILE: /run/secrets/dcm_admin_token
    secrets:
      - dcm_admin_token
    volumes:
      - store:/store
    ports:
      - "127.0.0.1:50051:50051"
      - "127.0.0.1:9464:9464"
    read_only: true
    tmpfs:
      - /tmp
    security_opt:
      - no-new-privileges:true
    cap_drop: [ALL]
    deploy:
      resources:
        limits: {cpus: "2", memory: 4g}
        reservations: {cpus: "1", memory: 1g}
    restart: unless-stopped

  # One training run on a seeded synthetic scene, published into the store.
  # For real data mount it and run e.g.
  #   docker compose run --rm -v /data/ethucy:/data:ro trainer train \
  #     --data-root /data --row ours --out /tmp/run
  trainer:
    <<: *image
    command: ["train-synth", "--epochs", "2", "--threads", "2"]
    volumes:
      - store:/store
    read_only: true
    tmpfs:
      - /tmp
    security_opt:
      - no-new-privileges:true
    cap_drop: [ALL]
    deploy:
      resources:
        limits: {cpus: "2", memory: 6g}
        reservations: {cpus: "1", memory: 2g}
    restart: "no"

  prometheus:
    image: prom/prometheus:v2.42.0
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
    volumes:
      - ../prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ../prometheus/alerts.yml:/etc/prometheus/alerts.yml:ro
      - prometheus:/prometheus
    ports:
      - "127.0.0.1:9090:9090"
    depends_on: [server]
    restart: unless-stopped

  # The dashboard (deploy/grafana/dcm.json) and its Prometheus datasource,
  # provisioned read-only; anonymous users may view, the admin edits.
  grafana:
    image: grafana/grafana:9.5.2
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/dcm.json
    volumes:
      - ../grafana/provisioning:/etc/grafana/provisioning:ro
      - ../grafana/dcm.json:/etc/grafana/dashboards/dcm.json:ro
      - grafana:/var/lib/grafana
    ports:
      - "127.0.0.1:3000:3000"
    security_opt:
      - no-new-privileges:true
    cap_drop: [ALL]
    depends_on: [prometheus]
    restart: unless-stopped

secrets:
  dcm_admin_token:
    file: ./admin-token.example   # replace; one line, the bearer token

volumes:
  store: {}
  prometheus: {}
  grafana: {}
