# HAProxy routing gRPC calls to the scene shards by the x-dcm-scene header
# (haproxy.cfg and scenes.map, mounted from the generated ConfigMap
# dcm-router). Clients connect to dcm-router:50051. The image is
# deploy/docker/Dockerfile.router (Debian's haproxy).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dcm-router
  labels: {app.kubernetes.io/name: dcm-router, app.kubernetes.io/component: router}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: dcm-router}
  template:
    metadata:
      labels: {app.kubernetes.io/name: dcm-router, app.kubernetes.io/component: router}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10101
        runAsGroup: 10101
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: haproxy
          image: dcm-router:dev
          env:
            - {name: DCM_ROUTER_ADDRESS, value: "0.0.0.0:8080"}
            - {name: DCM_SHARD_0_ADDRESS, value: "dcm-server-shard-0:50051"}
            - {name: DCM_SHARD_1_ADDRESS, value: "dcm-server-shard-1:50051"}
            - {name: DCM_SHARD_2_ADDRESS, value: "dcm-server-shard-2:50051"}
          ports:
            - {name: grpc, containerPort: 8080}
          readinessProbe:
            tcpSocket: {port: 8080}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: 8080}
            periodSeconds: 10
          resources:
            requests: {cpu: 250m, memory: 128Mi}
            limits: {cpu: "1", memory: 256Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: config, mountPath: /etc/dcm-router, readOnly: true}
      volumes:
        - name: config
          configMap: {name: dcm-router}
---
apiVersion: v1
kind: Service
metadata:
  name: dcm-router
  labels: {app.kubernetes.io/name: dcm-router}
spec:
  selector: {app.kubernetes.io/name: dcm-router}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: dcm-router
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: dcm-router}
