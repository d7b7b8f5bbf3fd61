# kubectl apply -k deploy/k8s/tls
# The single layout with TLS on 50051 (deploy/README.md "TLS and probes").
# The server reads tls.crt and tls.key from the Secret dcm-server-secret,
# which must then also hold them and the CA (ca.crt) the probe verifies with:
#   kubectl create secret generic dcm-server-secret \
#     --from-file=admin-token=./admin-token \
#     --from-file=tls.crt --from-file=tls.key --from-file=ca.crt \
#     --dry-run=client -o yaml | kubectl apply -f -
# (a missing file stops the start with one line: the entrypoint's exit 64).
#
# Kubernetes' native gRPC probes speak plaintext only: against a TLS port
# their handshake fails and the pod would never be ready. So every probe
# here is an exec probe running the image's health check (`dcm health`, one
# grpc.health.v1 Check of service "" over TLS, verifying the server
# certificate against ca.crt for the name in DCM_HEALTH_ARGS; exit 0 only
# when SERVING, so a draining pod leaves the endpoints as before).
# tests/deploy/deploy_test.py runs this probe command against a real TLS
# dcm-server. Under mTLS (DCM_FLAG_TLS_CLIENT_CA) add
# --tls-cert/--tls-key of a client certificate to DCM_HEALTH_ARGS.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../single
patches:
  - target: {kind: Deployment, name: dcm-server}
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/env
        value:
          - {name: DCM_FLAG_TLS_CERT, value: /etc/dcm/secret/tls.crt}
          - {name: DCM_FLAG_TLS_KEY, value: /etc/dcm/secret/tls.key}
          # The name the certificate is issued for (its SAN); the probe
          # connects to 127.0.0.1 and checks the certificate for this name.
          - {name: DCM_HEALTH_ARGS, value: "--tls-ca=/etc/dcm/secret/ca.crt --tls-server-name=dcm-server"}
      - op: replace
        path: /spec/template/spec/containers/0/startupProbe
        value:
          exec: {command: [/usr/local/bin/dcm-entrypoint, health]}
          periodSeconds: 5
          timeoutSeconds: 5
          failureThreshold: 60
      - op: replace
        path: /spec/template/spec/containers/0/readinessProbe
        value:
          exec: {command: [/usr/local/bin/dcm-entrypoint, health]}
          periodSeconds: 5
          timeoutSeconds: 5
          failureThreshold: 2
      - op: replace
        path: /spec/template/spec/containers/0/livenessProbe
        value:
          exec: {command: [/usr/local/bin/dcm-entrypoint, health]}
          periodSeconds: 10
          timeoutSeconds: 5
          failureThreshold: 6
