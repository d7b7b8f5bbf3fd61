# Loads deploy/grafana/dcm.json, which compose mounts at
# /etc/grafana/dashboards/dcm.json (deploy/compose/docker-compose.yml).
apiVersion: 1
providers:
  - name: dcm
    folder: dcm
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /etc/grafana/dashboards
