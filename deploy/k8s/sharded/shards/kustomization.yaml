# The 3 scene shards (Deployment + Service + PDB each); used by .. (HAProxy
# router) and ../envoy (Envoy router), not applied on its own.
# To change the count: copy a shard file, set DCM_FLAG_SHARD=i/N in every
# shard, and regenerate the routers' tables (deploy/tools/shard_of.py).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - server-shard-0.yaml
  - server-shard-1.yaml
  - server-shard-2.yaml
