# Shard 2 of 3: serves the scenes with dcm::ShardOf(scene, 3) == 2 (common/shard.h).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dcm-server-shard-2
  labels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
spec:
  replicas: 2
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  selector:
    matchLabels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
  template:
    metadata:
      labels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      # Longer than --drain-grace + --shutdown-timeout: health goes
      # NOT_SERVING, the endpoints drop the pod, in-flight calls finish.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: server
          image: dcm:dev
          args: ["server"]
          envFrom:
            - configMapRef: {name: dcm-server-flags}
          env:
            - {name: DCM_FLAG_SHARD, value: "2/3"}
          ports:
            - {name: grpc, containerPort: 50051, protocol: TCP}
            - {name: metrics, containerPort: 9464, protocol: TCP}
          # Native gRPC probes (Kubernetes >= 1.24) on grpc.health.v1. The
          # overall service "" turns SERVING after the first store scan and
          # NOT_SERVING while draining. They speak plaintext only: with TLS on
          # port 50051 use exec probes (deploy/README.md "TLS").
          startupProbe:
            grpc: {port: 50051, service: ""}
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc: {port: 50051, service: ""}
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc: {port: 50051, service: ""}
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: store, mountPath: /store}
            - {name: secret, mountPath: /etc/dcm/secret, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: dcm-store}
        - name: secret
          secret: {secretName: dcm-server-secret, defaultMode: 0440}
        - name: tmp
          emptyDir: {sizeLimit: 256Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: dcm-server-shard-2
  labels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
spec:
  selector: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
    - {name: metrics, port: 9464, targetPort: metrics}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: dcm-server-shard-2
  labels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: dcm, app.kubernetes.io/component: server, dcm.shard: "2"}
