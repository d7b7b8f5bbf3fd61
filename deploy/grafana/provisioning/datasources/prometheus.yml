# Grafana datasource for the compose setup (deploy/compose/docker-compose.yml):
# the Prometheus service that scrapes dcm-server. The dashboard
# (deploy/grafana/dcm.json) refers to it by this uid.
apiVersion: 1
datasources:
  - name: Prometheus
    uid: dcm-prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    editable: false
