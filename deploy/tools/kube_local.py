#!/usr/bin/python3
"""Renders a deploy/k8s kustomization for `podman kube play` on one host.

  kube_local.py DIR --secrets-dir SDIR [--image FROM=TO]... [--base-port P]
                [--ports-out FILE]

prints the YAML that `podman kube play` plays, and writes FILE (JSON):
{deployment: {port name: host port}} plus {"pods": [pod names]}.

What kustomize does, for the subset deploy/k8s uses: resources (files and
directories, recursively), configMapGenerator (files; no name hash) and
JSON 6902 patches. Then the changes one host with no cluster network needs,
and nothing else (deploy/README.md "Running it on podman"):

* kinds podman plays: Deployment, PersistentVolumeClaim, ConfigMap, Secret;
  a Job becomes a Pod of its template (restartPolicy Never); CronJob,
  Service and PodDisruptionBudget are left out (no scheduler, no cluster
  network);
* every pod shares the host's network namespace (podman kube play
  --network host), so each Deployment runs 1 replica and each container
  port gets its own 127.0.0.1 port (from --base-port on): the servers'
  DCM_FLAG_ADDRESS / DCM_FLAG_METRICS_ADDRESS and the router's
  DCM_ROUTER_ADDRESS bind it, probes use it, and an environment value
  "SERVICE:PORT" naming a Service becomes 127.0.0.1:<the host port of the
  container port that Service targets>; `ports` are dropped (nothing to
  publish);
* envFrom ConfigMaps are inlined into env, under the container's own env
  (Kubernetes' precedence; podman 4.3 gives envFrom the last word);
* native gRPC probes become exec probes running the image's health check
  (`dcm-entrypoint health` against the same port and service), which podman
  runs; podman has no gRPC probe;
* an emptyDir volume is named after its pod (podman 4.3 makes a named
  volume of it, which pods using the same name would share);
* a `secret` volume becomes a hostPath of the Secret's files, written into
  --secrets-dir (owner root, group the pod's fsGroup, the volume's
  defaultMode): podman 4.3 (Debian 12) crashes on secret volumes without
  `optional` and mounts nothing with it (podman issue 16636);
* --image FROM=TO replaces image names (e.g. dcm:dev=localhost/dcm:host).
"""
import base64
import argparse
import copy
import json
import os
import sys

import yaml


def load_all(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def json_patch(doc, ops):
    """Applies RFC 6902 add / replace / remove operations to `doc` in place."""
    for op in ops:
        *parents, last = [p.replace("~1", "/").replace("~0", "~")
                          for p in op["path"].lstrip("/").split("/")]
        node = doc
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node[p]
        if isinstance(node, list):
            i = len(node) if last == "-" else int(last)
            if op["op"] == "add":
                node.insert(i, op["value"])
            elif op["op"] == "replace":
                node[i] = op["value"]
            else:
                del node[i]
        elif op["op"] == "remove":
            del node[last]
        else:
            if op["op"] == "replace" and last not in node:
                raise KeyError(f'replace of missing {op["path"]}')
            node[last] = op["value"]


def kustomize(directory):
    """The documents the kustomization in `directory` builds."""
    k = load_all(os.path.join(directory, "kustomization.yaml"))[0]
    docs = []
    for r in k.get("resources", []):
        p = os.path.normpath(os.path.join(directory, r))
        docs += kustomize(p) if os.path.isdir(p) else load_all(p)
    for g in k.get("configMapGenerator", []):
        data = {}
        for f in g.get("files", []):
            with open(os.path.join(directory, f)) as fh:
                data[os.path.basename(f)] = fh.read()
        docs.append({"apiVersion": "v1", "kind": "ConfigMap",
                     "metadata": {"name": g["name"]}, "data": data})
    for patch in k.get("patches", []):
        target = patch["target"]
        matched = [d for d in docs if d["kind"] == target["kind"]
                   and d["metadata"]["name"] == target["name"]]
        if not matched:
            raise ValueError(f"{directory}: patch target {target} matches nothing")
        for d in matched:
            json_patch(d, yaml.safe_load(patch["patch"]))
    return docs


def _pod_spec(doc):
    return doc["spec"]["template"]["spec"]


def _selects(selector, labels):
    return all(labels.get(k) == v for k, v in selector.items())


def write_secret_volumes(docs, secrets_dir):
    """Replaces the pods' secret volumes by hostPaths of files in secrets_dir."""
    secrets = {d["metadata"]["name"]: d for d in docs if d["kind"] == "Secret"}
    for d in docs:
        if d["kind"] not in ("Deployment", "Pod"):
            continue
        spec = _pod_spec(d) if d["kind"] == "Deployment" else d["spec"]
        group = spec.get("securityContext", {}).get("fsGroup", 0)
        for v in spec.get("volumes", []):
            if "secret" not in v:
                continue
            src = v.pop("secret")
            secret = secrets.get(src["secretName"])
            if secret is None:
                raise ValueError(f"volume {v['name']}: no Secret {src['secretName']}")
            path = os.path.join(secrets_dir, d["metadata"]["name"], v["name"])
            os.makedirs(path, exist_ok=True)
            files = {k: val.encode() for k, val in secret.get("stringData", {}).items()}
            files.update({k: base64.b64decode(val) for k, val in secret.get("data", {}).items()})
            for key, content in files.items():
                f = os.path.join(path, key)
                with open(f, "wb") as fh:
                    fh.write(content)
                if os.geteuid() == 0:
                    os.chown(f, 0, group)
                    os.chmod(f, src.get("defaultMode", 0o644))
                else:
                    os.chmod(f, 0o644)
            os.chmod(path, 0o755)
            v["hostPath"] = {"path": path, "type": "Directory"}


def _own_empty_dirs(owner, spec):
    """Renames the emptyDir volumes of a pod spec to OWNER-NAME: podman 4.3
    makes a named volume of each, shared by every pod using that name."""
    renamed = {}
    for v in spec.get("volumes", []):
        if "emptyDir" in v:
            renamed[v["name"]] = v["name"] = f"{owner}-{v['name']}"
    for c in spec.get("containers", []):
        for m in c.get("volumeMounts", []):
            m["name"] = renamed.get(m["name"], m["name"])


def render(directory, images=None, base_port=50100, secrets_dir=None, data=None):
    """Returns (documents for podman kube play, {deployment: {port: host port}}).

    data: {ConfigMap or Secret name: {key: value}} replaces entries (a
    Secret's as stringData) before anything is written.
    """
    images = images or {}
    docs = kustomize(directory)
    for d in docs:
        extra = (data or {}).get(d["metadata"]["name"])
        if extra and d["kind"] == "ConfigMap":
            d.setdefault("data", {}).update(extra)
        elif extra and d["kind"] == "Secret":
            d.setdefault("stringData", {}).update(extra)
            for k in extra:
                d.get("data", {}).pop(k, None)
    services = {d["metadata"]["name"]: d for d in docs if d["kind"] == "Service"}
    configmaps = {d["metadata"]["name"]: d for d in docs if d["kind"] == "ConfigMap"}
    out, ports = [], {}
    next_port = base_port
    deployments = [copy.deepcopy(d) for d in docs if d["kind"] == "Deployment"]

    # Host ports, in document order: (deployment, container port) -> port.
    by_container_port = {}
    for d in deployments:
        name = d["metadata"]["name"]
        ports[name] = {}
        for c in _pod_spec(d)["containers"]:
            for p in c.get("ports", []):
                ports[name][p.get("name", str(p["containerPort"]))] = next_port
                by_container_port[(name, p["containerPort"])] = next_port
                by_container_port[(name, p.get("name"))] = next_port
                next_port += 1

    def service_address(value):
        host, sep, port = value.rpartition(":")
        svc = services.get(host)
        if not sep or svc is None:
            return None
        for sp in svc["spec"]["ports"]:
            if str(sp["port"]) != port:
                continue
            target = sp.get("targetPort", sp["port"])
            for d in deployments:
                labels = d["spec"]["template"]["metadata"].get("labels", {})
                if _selects(svc["spec"]["selector"], labels):
                    key = (d["metadata"]["name"], target)
                    if key in by_container_port:
                        return f"127.0.0.1:{by_container_port[key]}"
        raise ValueError(f"{value}: Service {host} port {port} targets no container port")

    for d in deployments:
        name = d["metadata"]["name"]
        d["spec"]["replicas"] = 1
        spec = _pod_spec(d)
        for c in spec["containers"]:
            c["image"] = images.get(c["image"], c["image"])
            local = {p["containerPort"]: by_container_port[(name, p["containerPort"])]
                     for p in c.get("ports", [])}
            # envFrom inlined, then env over it (Kubernetes' precedence; podman
            # 4.3 lets envFrom win).
            env = []
            for ref in c.pop("envFrom", []):
                cm = configmaps.get(ref.get("configMapRef", {}).get("name"))
                if cm is None:
                    raise ValueError(f"{name}: envFrom {ref} names no ConfigMap")
                env += [{"name": k, "value": str(v)} for k, v in cm.get("data", {}).items()]
            own = [e for e in c.get("env", [])]
            env = [e for e in env if e["name"] not in {o["name"] for o in own}] + own
            for e in env:
                if "value" in e:
                    replaced = service_address(str(e["value"]))
                    if replaced:
                        e["value"] = replaced
            named = {p.get("name"): local[p["containerPort"]] for p in c.get("ports", [])}
            overrides = {}
            if "grpc" in named and "metrics" in named:
                overrides = {"DCM_FLAG_ADDRESS": f"127.0.0.1:{named['grpc']}",
                             "DCM_FLAG_METRICS_ADDRESS": f"127.0.0.1:{named['metrics']}"}
            elif "DCM_ROUTER_ADDRESS" in {e["name"] for e in env}:
                overrides = {"DCM_ROUTER_ADDRESS": f"127.0.0.1:{named['grpc']}"}
            env = [e for e in env if e["name"] not in overrides]
            env += [{"name": k, "value": v} for k, v in overrides.items()]
            c["env"] = env
            for probe_name in ("startupProbe", "readinessProbe", "livenessProbe"):
                probe = c.get(probe_name)
                if not probe:
                    continue
                if "grpc" in probe:
                    g = probe.pop("grpc")
                    port = local.get(g["port"], g["port"])
                    command = ["/usr/local/bin/dcm-entrypoint", "health"]
                    if g.get("service"):
                        command.append(g["service"])
                    probe["exec"] = {"command": command}
                    c["env"] = [e for e in c["env"] if e["name"] != "DCM_HEALTH_ADDRESS"]
                    c["env"].append({"name": "DCM_HEALTH_ADDRESS", "value": f"127.0.0.1:{port}"})
                elif "tcpSocket" in probe:
                    p = probe["tcpSocket"]["port"]
                    probe["tcpSocket"] = {"host": "127.0.0.1",
                                          "port": local.get(p, named.get(p, p))}
            c.pop("ports", None)
        _own_empty_dirs(name, spec)
        out.append(d)

    for d in docs:
        kind = d["kind"]
        if kind in ("PersistentVolumeClaim", "ConfigMap"):
            out.append(copy.deepcopy(d))
        elif kind == "Job":
            job = copy.deepcopy(d)
            pod = {"apiVersion": "v1", "kind": "Pod",
                   "metadata": {"name": job["metadata"]["name"],
                                "labels": job["spec"]["template"]["metadata"].get("labels", {})},
                   "spec": job["spec"]["template"]["spec"]}
            pod["spec"]["restartPolicy"] = "Never"
            _own_empty_dirs(pod["metadata"]["name"], pod["spec"])
            for c in pod["spec"]["containers"]:
                c["image"] = images.get(c["image"], c["image"])
            out.append(pod)
    if secrets_dir is not None:
        write_secret_volumes(out + [d for d in docs if d["kind"] == "Secret"], secrets_dir)
    # podman creates what a pod refers to (volumes, ConfigMaps) first.
    order = {"PersistentVolumeClaim": 0, "ConfigMap": 1, "Pod": 2, "Deployment": 2}
    out.sort(key=lambda d: order[d["kind"]])
    return out, ports


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("directory", help="a kustomization directory under deploy/k8s")
    p.add_argument("--image", action="append", default=[], metavar="FROM=TO")
    p.add_argument("--base-port", type=int, default=50100)
    p.add_argument("--ports-out", help="write the host ports (JSON) here")
    p.add_argument("--secrets-dir", required=True,
                   help="directory for the files of the Secrets the pods mount")
    a = p.parse_args()
    images = dict(i.split("=", 1) for i in a.image)
    try:
        docs, ports = render(a.directory, images, a.base_port, a.secrets_dir)
    except (OSError, ValueError, KeyError) as e:
        print(f"kube_local.py: {a.directory}: {e}", file=sys.stderr)
        return 1
    if a.ports_out:
        pods = [f'{d["metadata"]["name"]}-pod' if d["kind"] == "Deployment"
                else d["metadata"]["name"] for d in docs if d["kind"] in ("Deployment", "Pod")]
        with open(a.ports_out, "w") as f:
            json.dump({"ports": ports, "pods": pods}, f, indent=1)
    yaml.safe_dump_all(docs, sys.stdout, sort_keys=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
