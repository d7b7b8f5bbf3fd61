#!/usr/bin/python3
"""Checks of deploy/ that need no Docker engine and no cluster (issue #5).

Run by ctest (tests/CMakeLists.txt), one TestCase per ctest test:
  /usr/bin/python3 tests/deploy/deploy_test.py SOURCE_DIR BUILD_DIR TestCaseName
Parts that need a built dcm-server, or a tool Debian may lack (shellcheck,
kubectl), skip with a reason when it is absent; promtool, systemd-analyze and
PyYAML are required (scripts/setup installs them).
"""
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import yaml

SRC = BUILD = ""


def deploy(*parts):
    return os.path.join(SRC, "deploy", *parts)


def read(path):
    with open(path) as f:
        return f.read()


sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "deploy", "tools"))
# What kustomize builds, for the subset deploy/k8s uses (resources,
# configMapGenerator, JSON 6902 patches).
from kube_local import kustomize as kustomize_docs, load_all  # noqa: E402


def container_env(docs, container):
    """The environment of `container`: its envFrom ConfigMaps, then env."""
    env = {}
    for ref in container.get("envFrom", []):
        for d in docs:
            if d["kind"] == "ConfigMap" and d["metadata"]["name"] == ref["configMapRef"]["name"]:
                env.update(d["data"])
    env.update({e["name"]: e["value"] for e in container.get("env", [])})
    return env


def pod_spec(doc):
    kind = doc["kind"]
    if kind in ("Deployment", "StatefulSet", "Job"):
        return doc["spec"]["template"]["spec"]
    if kind == "CronJob":
        return doc["spec"]["jobTemplate"]["spec"]["template"]["spec"]
    return None


def server_flags():
    """Long flags `dcm-server --help` lists, or None when it is not built."""
    binary = os.path.join(BUILD, "bin", "dcm-server")
    if not os.access(binary, os.X_OK):
        return None
    out = subprocess.run([binary, "--help"], capture_output=True, text=True, timeout=60)
    return set(re.findall(r"--([a-z][a-z0-9-]*)", out.stdout))


def flag_name(env_key):
    return env_key[len("DCM_FLAG_"):].lower().replace("_", "-")


def run(cmd, env=None, **kw):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run(cmd, capture_output=True, text=True, env=e, timeout=300, **kw)


class YamlTest(unittest.TestCase):
    def test_every_yaml_parses(self):
        files = [f for f in glob.glob(deploy("**", "*.y*ml"), recursive=True)]
        self.assertGreater(len(files), 15)
        for f in files:
            with self.subTest(file=os.path.relpath(f, SRC)):
                self.assertTrue(load_all(f), f"{f} is empty")


class KubernetesTest(unittest.TestCase):
    LAYOUTS = ("single", "sharded", "sharded/envoy", "tls")

    def docs(self, layout):
        return kustomize_docs(deploy("k8s", layout))

    def servers(self, layout):
        return [d for d in self.docs(layout) if d["kind"] == "Deployment"
                and d["metadata"]["labels"].get("app.kubernetes.io/component") == "server"]

    def test_server_probes_use_grpc_health_on_the_grpc_port(self):
        for layout in self.LAYOUTS:
            servers = self.servers(layout)
            self.assertTrue(servers, layout)
            for d in servers:
                c = pod_spec(d)["containers"][0]
                if "DCM_FLAG_TLS_CERT" in container_env(self.docs(layout), c):
                    continue  # test_tls_servers_probe_over_tls
                ports = {p["name"]: p["containerPort"] for p in c["ports"]}
                self.assertEqual(ports.get("grpc"), 50051)
                self.assertEqual(ports.get("metrics"), 9464)
                for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
                    with self.subTest(deployment=d["metadata"]["name"], probe=probe):
                        g = c[probe]["grpc"]
                        self.assertEqual(g["port"], ports["grpc"])
                        # "" = the overall grpc.health.v1 service the server registers.
                        self.assertIn("service", g)
                        self.assertEqual(g["service"], "")

    def test_tls_servers_probe_over_tls(self):
        # Native gRPC probes speak plaintext: on a TLS port they never pass.
        # A server with TLS must probe with the image's health check over
        # TLS, verifying the certificate (and presenting one under mTLS).
        tls_servers = 0
        for layout in self.LAYOUTS:
            docs = self.docs(layout)
            for d in self.servers(layout):
                c = pod_spec(d)["containers"][0]
                env = container_env(docs, c)
                if "DCM_FLAG_TLS_CERT" not in env:
                    continue
                tls_servers += 1
                self.assertIn("DCM_FLAG_TLS_KEY", env)
                args = env.get("DCM_HEALTH_ARGS", "").split()
                self.assertTrue(any(a.startswith("--tls-ca=") for a in args), args)
                self.assertTrue(any(a.startswith("--tls-server-name=") for a in args), args)
                if env.get("DCM_FLAG_TLS_CLIENT_CA"):
                    self.assertTrue(any(a.startswith("--tls-cert=") for a in args), args)
                    self.assertTrue(any(a.startswith("--tls-key=") for a in args), args)
                mounts = {m["mountPath"] for m in c.get("volumeMounts", [])}
                for path in [env["DCM_FLAG_TLS_CERT"], env["DCM_FLAG_TLS_KEY"]] + [
                        a.split("=", 1)[1] for a in args if a.startswith("--tls-c")]:
                    self.assertIn(os.path.dirname(path), mounts, path)
                for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
                    with self.subTest(layout=layout, probe=probe):
                        p = c[probe]
                        self.assertNotIn("grpc", p)
                        self.assertEqual(p["exec"]["command"],
                                         ["/usr/local/bin/dcm-entrypoint", "health"])
                        # dcm health's own deadline is 2 s (entrypoint.sh).
                        self.assertGreater(p.get("timeoutSeconds", 1), 2)
        self.assertGreater(tls_servers, 0, "no layout enables TLS")

    def test_every_container_has_requests_limits_and_runs_as_non_root(self):
        for layout in self.LAYOUTS:
            for d in self.docs(layout):
                spec = pod_spec(d)
                if spec is None:
                    continue
                name = f'{layout}/{d["kind"]}/{d["metadata"]["name"]}'
                psc = spec.get("securityContext", {})
                self.assertIs(psc.get("runAsNonRoot"), True, name)
                self.assertNotEqual(psc.get("runAsUser", 0), 0, name)
                for c in spec["containers"]:
                    with self.subTest(workload=name, container=c["name"]):
                        for part in ("requests", "limits"):
                            self.assertIn("cpu", c["resources"][part])
                            self.assertIn("memory", c["resources"][part])
                        sc = c["securityContext"]
                        self.assertIs(sc["allowPrivilegeEscalation"], False)
                        self.assertIs(sc["readOnlyRootFilesystem"], True)
                        self.assertEqual(sc["capabilities"]["drop"], ["ALL"])

    def test_references_resolve_and_store_is_shared(self):
        for layout in self.LAYOUTS:
            docs = self.docs(layout)
            names = {(d["kind"], d["metadata"]["name"]) for d in docs}
            pvcs = [d for d in docs if d["kind"] == "PersistentVolumeClaim"]
            self.assertEqual([p["spec"]["accessModes"] for p in pvcs], [["ReadWriteMany"]])
            for d in docs:
                spec = pod_spec(d)
                if spec is None:
                    continue
                for v in spec.get("volumes", []):
                    if "persistentVolumeClaim" in v:
                        self.assertIn(("PersistentVolumeClaim", v["persistentVolumeClaim"]["claimName"]), names)
                    if "secret" in v:
                        self.assertIn(("Secret", v["secret"]["secretName"]), names)
                    if "configMap" in v:
                        self.assertIn(("ConfigMap", v["configMap"]["name"]), names)
                for c in spec["containers"]:
                    for ref in c.get("envFrom", []):
                        self.assertIn(("ConfigMap", ref["configMapRef"]["name"]), names)
                    mounts = {m["name"] for m in c.get("volumeMounts", [])}
                    self.assertLessEqual(mounts, {v["name"] for v in spec.get("volumes", [])})
            kinds = {k for k, _ in names}
            self.assertLessEqual({"Job", "CronJob", "Service", "PodDisruptionBudget",
                                  "ConfigMap", "Secret"}, kinds, layout)
            # Every Service and PDB selects the pods of some workload.
            pod_labels = [d["spec"]["template"]["metadata"]["labels"] for d in docs
                          if d["kind"] == "Deployment"]
            for d in docs:
                if d["kind"] in ("Service", "PodDisruptionBudget"):
                    sel = d["spec"]["selector"]
                    sel = sel.get("matchLabels", sel)
                    matched = [l for l in pod_labels if sel.items() <= l.items()]
                    self.assertTrue(matched, f'{d["kind"]} {d["metadata"]["name"]}')

    def test_shards_cover_every_index_once_with_one_service_each(self):
        servers = self.servers("sharded")
        specs = []
        for d in servers:
            env = {e["name"]: e["value"] for e in pod_spec(d)["containers"][0].get("env", [])}
            specs.append((env["DCM_FLAG_SHARD"], d["spec"]["template"]["metadata"]["labels"]))
        counts = {s.split("/")[1] for s, _ in specs}
        self.assertEqual(len(counts), 1)
        n = int(counts.pop())
        self.assertEqual(sorted(int(s.split("/")[0]) for s, _ in specs), list(range(n)))
        services = [d for d in self.docs("sharded") if d["kind"] == "Service"
                    and d["metadata"]["name"].startswith("dcm-server-shard-")]
        self.assertEqual(len(services), n)
        for svc in services:
            selected = [s for s, l in specs if svc["spec"]["selector"].items() <= l.items()]
            self.assertEqual(len(selected), 1, svc["metadata"]["name"])
            self.assertEqual(f'dcm-server-shard-{selected[0].split("/")[0]}', svc["metadata"]["name"])

    def test_configmap_flags_are_flags_dcm_server_accepts(self):
        keys = set()
        for layout in self.LAYOUTS:
            for d in self.docs(layout):
                if d["kind"] == "ConfigMap" and d["metadata"]["name"] == "dcm-server-flags":
                    keys |= {k for k in d["data"] if k.startswith("DCM_FLAG_")}
                spec = pod_spec(d)
                for c in (spec or {}).get("containers", []):
                    keys |= {e["name"] for e in c.get("env", []) if e["name"].startswith("DCM_FLAG_")}
        compose = load_all(deploy("compose", "docker-compose.yml"))[0]
        keys |= {k for k in compose["services"]["server"]["environment"] if k.startswith("DCM_FLAG_")}
        keys |= set(re.findall(r"(DCM_FLAG_[A-Z_]+)=", read(deploy("docker", "Dockerfile"))))
        self.assertIn("DCM_FLAG_ADDRESS", keys)
        unit = read(deploy("systemd", "dcm-server.service"))
        env = read(deploy("systemd", "dcm-server.env"))
        used = {flag_name(k) for k in keys} | {"store"}
        used |= set(re.findall(r"--([a-z][a-z0-9-]*)=", unit + env))
        accepted = server_flags()
        if accepted is None:
            self.skipTest(f"{BUILD}/bin/dcm-server not built")
        self.assertEqual(sorted(used - accepted), [], "flags dcm-server --help does not list")

    def test_kustomize_builds(self):
        kubectl = shutil.which("kubectl")
        if not kubectl:
            self.skipTest("kubectl not installed")
        for layout in self.LAYOUTS:
            r = run([kubectl, "kustomize", deploy("k8s", layout)])
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(len(list(yaml.safe_load_all(r.stdout))), len(self.docs(layout)))


class ShardRoutingTest(unittest.TestCase):
    # The golden values of common/shard_test.cc (counts 1, 2, 3, 4, 8, 16):
    # the Python router tool must agree with dcm::ShardOf.
    GOLDEN = {"eth": [0, 0, 0, 0, 4, 4], "hotel": [0, 0, 2, 2, 2, 2],
              "zara1": [0, 1, 2, 3, 3, 3], "zara2": [0, 0, 0, 0, 0, 11],
              "students3": [0, 0, 0, 0, 0, 8], "synth": [0, 1, 2, 3, 4, 15],
              "": [0, 0, 0, 3, 3, 3], "a": [0, 0, 2, 3, 5, 5]}

    def test_python_shard_of_equals_the_cpp_golden_values(self):
        import shard_of
        for scene, want in self.GOLDEN.items():
            self.assertEqual([shard_of.shard_of(scene, n) for n in (1, 2, 3, 4, 8, 16)], want, scene)
        self.assertRaises(ValueError, shard_of.shard_of, "eth", 0)

    def test_envoy_routes_send_each_scene_to_its_shard(self):
        import shard_of
        cfg = load_all(deploy("k8s", "sharded", "envoy", "envoy-config.yaml"))[0]
        hcm = cfg["static_resources"]["listeners"][0]["filter_chains"][0]["filters"][0]["typed_config"]
        routes = hcm["route_config"]["virtual_hosts"][0]["routes"]
        clusters = {c["name"]: c for c in cfg["static_resources"]["clusters"]}
        n = len(clusters)
        self.assertEqual(set(clusters), {f"dcm-shard-{i}" for i in range(n)})
        for name, c in clusters.items():
            ep = c["load_assignment"]["endpoints"][0]["lb_endpoints"][0]["endpoint"]["address"]["socket_address"]
            self.assertEqual((ep["address"], ep["port_value"]), (name.replace("dcm-shard", "dcm-server-shard"), 50051))
            self.assertEqual(c["health_checks"][0]["grpc_health_check"]["service_name"], "")
        listed = []
        for r in routes[:-1]:
            header = r["match"]["headers"][0]
            self.assertEqual(header["name"], "x-dcm-scene")
            regex = header["string_match"]["safe_regex"]["regex"]
            scenes = [re.sub(r"\\(.)", r"\1", s) for s in regex[2:-2].split("|")]
            for s in scenes:
                self.assertEqual(r["route"]["cluster"], f"dcm-shard-{shard_of.shard_of(s, n)}", s)
            listed += scenes
        self.assertEqual(len(listed), len(set(listed)))
        self.assertEqual(routes[-1]["match"], {"prefix": "/"})
        # The committed routes are what the tool generates for these scenes,
        # which are the scenes of the HAProxy table (one table, two routers).
        self.assertIn(shard_of.envoy_routes(listed, n),
                      read(deploy("k8s", "sharded", "envoy", "envoy-config.yaml")))
        self.assertEqual(sorted(listed), sorted(self.haproxy_table()))

    def haproxy_table(self):
        lines = [line.split() for line in read(deploy("k8s", "sharded", "scenes.map")).splitlines()
                 if line.strip() and not line.startswith("#")]
        self.assertTrue(all(len(f) == 2 for f in lines), lines)
        return dict(lines)

    def test_haproxy_table_sends_each_scene_to_its_shard(self):
        import shard_of
        table = self.haproxy_table()
        cfg = read(deploy("k8s", "sharded", "haproxy.cfg"))
        backends = re.findall(r"^backend (\S+)$", cfg, re.M)
        n = len(backends)
        self.assertEqual(backends, [f"dcm-shard-{i}" for i in range(n)])
        self.assertEqual(n, len(KubernetesTest().servers("sharded")))
        for scene, backend in table.items():
            self.assertEqual(backend, f"dcm-shard-{shard_of.shard_of(scene, n)}", scene)
        # The header picks the backend through the table, shard 0 otherwise.
        self.assertIn("use_backend %[req.hdr(x-dcm-scene),map(/etc/dcm-router/scenes.map,"
                      "dcm-shard-0)]", cfg)
        self.assertIn("default_backend dcm-shard-0", cfg)
        self.assertEqual(read(deploy("k8s", "sharded", "scenes.map")).rstrip("\n"),
                         shard_of.haproxy_map(list(table), n))
        # router.yaml gives each backend its shard's Service and mounts the table.
        docs = kustomize_docs(deploy("k8s", "sharded"))
        router = next(d for d in docs if d["kind"] == "Deployment"
                      and d["metadata"]["name"] == "dcm-router")
        env = container_env(docs, pod_spec(router)["containers"][0])
        for i in range(n):
            self.assertEqual(env[f"DCM_SHARD_{i}_ADDRESS"], f"dcm-server-shard-{i}:50051")
        cm = next(d for d in docs if d["kind"] == "ConfigMap" and d["metadata"]["name"] == "dcm-router")
        self.assertEqual(sorted(cm["data"]), ["haproxy.cfg", "scenes.map"])

    def test_haproxy_starts_under_a_1024_open_files_limit(self):
        # deploy/podman/containers.conf (and many hosts) give containers
        # nofile=1024: a fixed maxconn that needs more files stops HAProxy
        # at start ("Cannot raise FD limit").
        haproxy = "/usr/sbin/haproxy"
        if not os.access(haproxy, os.X_OK):
            self.skipTest("haproxy not installed")
        import socket
        with tempfile.TemporaryDirectory() as d:
            cfg = read(deploy("k8s", "sharded", "haproxy.cfg")).replace("/etc/dcm-router/", d + "/")
            with open(os.path.join(d, "haproxy.cfg"), "w") as f:
                f.write(cfg)
            shutil.copy(deploy("k8s", "sharded", "scenes.map"), d)
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                port = s.getsockname()[1]
            env = dict(os.environ, DCM_ROUTER_ADDRESS=f"127.0.0.1:{port}",
                       **{f"DCM_SHARD_{i}_ADDRESS": "127.0.0.1:1" for i in range(3)})
            p = subprocess.Popen(["prlimit", "--nofile=1024:1024", haproxy, "-db", "-f",
                                  os.path.join(d, "haproxy.cfg")], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            try:
                deadline = time.monotonic() + 20
                while True:
                    if p.poll() is not None:
                        self.fail("haproxy exited %d: %s" % (p.returncode, p.stdout.read()))
                    try:
                        socket.create_connection(("127.0.0.1", port), timeout=1).close()
                        break
                    except OSError:
                        self.assertLess(time.monotonic(), deadline, "haproxy does not listen")
                        time.sleep(0.2)
            finally:
                p.kill()
                p.wait()


class PrometheusTest(unittest.TestCase):
    def promtool(self, *args):
        r = run(["promtool", *args], cwd=deploy("prometheus"))
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        return r.stdout

    def test_config_is_valid(self):
        self.assertIn("SUCCESS", self.promtool("check", "config", "prometheus.yml"))

    def test_rules_are_valid_and_name_real_metrics(self):
        self.assertIn("4 rules found", self.promtool("check", "rules", "alerts.yml"))
        text = read(deploy("prometheus", "alerts.yml"))
        metrics_cc = read(os.path.join(SRC, "server", "metrics.cc"))
        for metric in set(re.findall(r"\b(dcm_[a-z_]+?)(?:_bucket)?\b", text)):
            self.assertIn(f'"{metric}"', metrics_cc, f"{metric} is not a server metric")

    def test_alert_unit_tests_pass(self):
        self.assertIn("SUCCESS", self.promtool("test", "rules", "alerts_test.yml"))


class SystemdTest(unittest.TestCase):
    def test_units_verify(self):
        tool = shutil.which("systemd-analyze")
        if not tool:
            self.skipTest("systemd-analyze not installed")
        with tempfile.TemporaryDirectory() as tmp:
            units = []
            for f in sorted(glob.glob(deploy("systemd", "*.service")) + glob.glob(deploy("systemd", "*.timer"))):
                text = read(f)
                if f.endswith(".service"):
                    self.assertIn("NoNewPrivileges=yes", text)
                # verify checks that ExecStart is executable: point it at the
                # built binary, or at /bin/true where it is not built.
                for b in ("dcm-server", "dcm-train"):
                    built = os.path.join(BUILD, "bin", b)
                    text = text.replace(f"/usr/local/bin/{b}", built if os.access(built, os.X_OK) else "/bin/true")
                p = os.path.join(tmp, os.path.basename(f))
                with open(p, "w") as f:
                    f.write(text)
                units.append(p)
            r = run([tool, "verify", "--man=no", *units], cwd=tmp)
            self.assertEqual(r.returncode, 0, r.stderr)
            # Unknown or misspelt keys are warnings only: fail on any.
            self.assertEqual([l for l in r.stderr.splitlines() if tmp in l or ".service" in l or ".timer" in l], [])

    def test_server_writes_only_the_store(self):
        text = read(deploy("systemd", "dcm-server.service"))
        for key in ("ProtectSystem=strict", "PrivateTmp=yes", "ProtectHome=yes", "User=dcm"):
            self.assertIn(key, text)
        self.assertEqual(re.findall(r"^ReadWritePaths=(.*)$", text, re.M), ["/var/lib/dcm/store"])
        self.assertIn("--store=/var/lib/dcm/store", text)


class DockerTest(unittest.TestCase):
    def dockerfile(self):
        return read(deploy("docker", "Dockerfile"))

    def test_dockerfile_shape(self):
        text = self.dockerfile()
        stages = re.findall(r"^FROM (\S+) AS (\S+)", text, re.M)
        self.assertEqual(stages, [("debian:12", "build"), ("debian:12", "prebuilt"),
                                  ("${DCM_BINARIES}", "binaries"), ("debian:12", "runtime")])
        # The binaries come from the build stage unless DCM_BINARIES=prebuilt.
        self.assertRegex(text, r"(?m)^ARG DCM_BINARIES=build$")
        # podman's buildah takes `FROM ${DCM_BINARIES}` for a stage only when the
        # argument is on the command line (the first real compiling build failed
        # with "build: image not known"): deploy-check passes it in both modes.
        check = read(os.path.join(SRC, "scripts", "deploy-check"))
        self.assertIn("args+=(--build-arg DCM_BINARIES=build)", check)
        self.assertIn("args+=(--build-arg DCM_BINARIES=prebuilt)", check)
        self.assertIn("COPY --from=binaries /opt/dcm/bin/ /usr/local/bin/", text)
        runtime = text.split("AS runtime", 1)[1]
        self.assertIn("EXPOSE 50051 9464", runtime)
        self.assertRegex(runtime, r"\nUSER 10001:10001\n")
        self.assertIn('VOLUME ["/store"]', runtime)
        self.assertIn('HEALTHCHECK', runtime)
        self.assertNotRegex(runtime, r"-dev\b|build-essential|g\+\+")
        # Every RUN calls a project script, and every COPY source exists.
        for cmd in re.findall(r"^RUN (.*)$", text, re.M):
            self.assertRegex(cmd, r"(scripts/setup|deploy/docker/[a-z-]+\.sh|/tmp/dcm-runtime/runtime-stage\.sh)")
        prebuilt = text.split("AS prebuilt", 1)[1].split("\nFROM ", 1)[0]
        self.assertIn("COPY .dcm-prebuilt/bin/ /opt/dcm/bin/", prebuilt)
        for src in re.findall(r"^COPY (?!--from)(.*) \S+$", text.replace(prebuilt, ""), re.M):
            for s in src.split():
                self.assertTrue(os.path.exists(os.path.join(SRC, s)), s)

    def test_build_and_runtime_stage_on_the_host(self):
        with tempfile.TemporaryDirectory() as out:
            r = run(["bash", deploy("docker", "build-stage.sh"), "--from-build", BUILD, SRC, out])
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertTrue(os.access(os.path.join(out, "bin", "dcm-entrypoint"), os.X_OK))
            if not os.path.exists(os.path.join(out, "bin", "dcm-train")):
                self.skipTest(f"nothing built in {BUILD}/bin")
            r = run(["bash", deploy("docker", "runtime-stage.sh"), "--check", os.path.join(out, "bin")])
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
            self.assertIn("packages cover the libraries of", r.stdout)

    def test_runtime_check_catches_a_missing_library_package(self):
        # The check must fail when the list lacks what the binaries link.
        with tempfile.TemporaryDirectory() as tmp:
            d = os.path.join(tmp, "docker")
            os.mkdir(d)
            shutil.copy(deploy("docker", "runtime-stage.sh"), d)
            with open(os.path.join(d, "runtime-packages.txt"), "w") as f:
                f.write("ca-certificates\n")
            os.mkdir(os.path.join(tmp, "bin"))
            shutil.copy(os.path.realpath("/usr/bin/python3"), os.path.join(tmp, "bin"))
            r = run(["bash", os.path.join(d, "runtime-stage.sh"), "--check", os.path.join(tmp, "bin")])
            self.assertNotEqual(r.returncode, 0, r.stdout)
            self.assertIn("which runtime-packages.txt does not pull in", r.stderr)

    def entry(self, *args, env=None):
        e = {"DCM_ENTRYPOINT_DRY_RUN": "1", "DCM_BIN_DIR": "/opt/b"}
        e.update(env or {})
        for k in list(os.environ):
            if k.startswith("DCM_FLAG_"):
                e[k] = ""
        return run(["bash", deploy("docker", "entrypoint.sh"), *args], env=e)

    def test_entrypoint_maps_environment_to_server_flags(self):
        with tempfile.NamedTemporaryFile() as token:
            r = self.entry("--threads", "2", env={
                "DCM_FLAG_ADDRESS": "0.0.0.0:50051", "DCM_FLAG_KEEP_VERSIONS": "3",
                "DCM_FLAG_FALLBACK": "true", "DCM_FLAG_NO_INOTIFY": "false",
                "DCM_FLAG_ADMIN_TOKEN_FILE": token.name, "DCM_STORE": "/s"})
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(r.stdout.splitlines(), [
                "/opt/b/dcm-server", "--store=/s", "--address=0.0.0.0:50051",
                f"--admin-token-file={token.name}", "--fallback", "--keep-versions=3",
                "--threads", "2"])

    def test_entrypoint_refuses_a_missing_secret_file(self):
        r = self.entry("server", env={"DCM_FLAG_ADMIN_TOKEN_FILE": "/nonexistent/token"})
        self.assertEqual(r.returncode, 64)
        self.assertEqual(r.stdout, "")
        self.assertEqual(r.stderr.strip(), "dcm-entrypoint: DCM_FLAG_ADMIN_TOKEN_FILE: cannot read /nonexistent/token")

    def test_entrypoint_passes_sigterm_to_the_trainer(self):
        # As a container's PID 1 a program without a SIGTERM handler ignores
        # the engine's SIGTERM (found with podman: the trainer was killed
        # after the grace period). The entrypoint runs dcm-train as a child
        # and passes the signal on. PID 1 of a new PID namespace, as in a
        # container.
        if os.geteuid() != 0 or not shutil.which("unshare"):
            self.skipTest("needs root and unshare for a PID namespace")
        with tempfile.TemporaryDirectory() as bindir:
            fake = os.path.join(bindir, "dcm-train")
            with open(fake, "w") as f:
                f.write("#!/bin/bash\nexec sleep 60\n")
            os.chmod(fake, 0o755)
            for args in (["train", "--data-root", "/data"], ["dcm-train", "train"]):
                p = subprocess.Popen(["unshare", "--pid", "--fork", "--kill-child", "bash",
                                      deploy("docker", "entrypoint.sh")] + args,
                                     env=dict(os.environ, DCM_BIN_DIR=bindir))
                try:
                    # Until the fake trainer (sleep) runs: PID 1 itself or its child.
                    deadline = time.monotonic() + 10
                    while True:
                        init = (self.children(p.pid) or [None])[0]
                        if init and "sleep" in [self.comm(q) for q in [init] + self.children(init)]:
                            break
                        self.assertLess(time.monotonic(), deadline, "the trainer did not start")
                        time.sleep(0.05)
                    os.kill(init, 15)
                    try:
                        code = p.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        self.fail(f"entrypoint {args[0]}: SIGTERM to PID 1 ignored for 10 s")
                    self.assertEqual(code, 128 + 15, args)
                finally:
                    p.kill()
                    p.wait()

    @staticmethod
    def children(pid):
        try:
            with open(f"/proc/{pid}/task/{pid}/children") as f:
                return [int(c) for c in f.read().split()]
        except OSError:
            return []

    @staticmethod
    def comm(pid):
        try:
            with open(f"/proc/{pid}/comm") as f:
                return f.read().strip()
        except OSError:
            return ""

    def test_entrypoint_subcommands(self):
        self.assertEqual(self.entry().stdout.splitlines(), ["/opt/b/dcm-server", "--store=/store"])
        self.assertEqual(self.entry("train", "--data-root", "/d").stdout.splitlines(),
                         ["/opt/b/dcm-train", "train", "--store=/store", "--data-root", "/d"])
        synth = self.entry("train-synth", "--epochs", "1").stdout.splitlines()
        self.assertEqual(synth[:2], ["/opt/b/dcm-train", "train"])
        self.assertEqual(synth[-3:], ["--store=/store", "--epochs", "1"])
        self.assertEqual(self.entry("health", "scene/eth").stdout.splitlines(),
                         ["/opt/b/dcm", "--address=127.0.0.1:50051", "--deadline-ms=2000",
                          "--retries=0", "health", "--service=scene/eth"])
        self.assertEqual(self.entry("health").stdout.splitlines()[-1], "health")  # overall ""
        self.assertEqual(self.entry("dcm", "scenes").stdout.splitlines(), ["/opt/b/dcm", "scenes"])
        self.assertEqual(self.entry("sh", "-c", "x").stdout.splitlines(), ["sh", "-c", "x"])

    def test_entrypoint_train_synth_scene_size_from_the_environment(self):
        # train-synth makes its scene with `dcm-train data synth` first (not in
        # dry-run mode): a stand-in dcm-train records both calls.
        with tempfile.TemporaryDirectory() as bindir:
            calls = os.path.join(bindir, "calls")
            fake = os.path.join(bindir, "dcm-train")
            with open(fake, "w") as f:
                f.write(f'#!/bin/bash\necho "$*" >> {calls}\n')
            os.chmod(fake, 0o755)
            for env, frames in (({}, "2000"), ({"DCM_SYNTH_FRAMES": "400"}, "400")):
                open(calls, "w").close()
                r = run(["bash", deploy("docker", "entrypoint.sh"), "train-synth", "--epochs", "1"],
                        env=dict(env, DCM_BIN_DIR=bindir, TMPDIR=bindir))
                self.assertEqual(r.returncode, 0, r.stderr)
                synth, train = read(calls).splitlines()
                self.assertRegex(synth, rf"^data synth --out \S+/data --seed 1 --frames {frames}$")
                self.assertRegex(train, r"^train --data-root \S+/data .*--epochs 1$")

    def test_entrypoint_health_probe_fails_when_nothing_listens(self):
        # The HEALTHCHECK command without the dry run, against nothing
        # listening: it must fail (exit non-zero) rather than report healthy.
        dcm = os.path.join(BUILD, "bin", "dcm")
        if not os.access(dcm, os.X_OK):
            self.skipTest(f"{dcm} not built")
        r = run(["bash", deploy("docker", "entrypoint.sh"), "health"],
                env={"DCM_BIN_DIR": os.path.join(BUILD, "bin"), "DCM_HEALTH_ADDRESS": "127.0.0.1:1"})
        self.assertNotEqual(r.returncode, 0, r.stdout)

    def test_entrypoint_starts_a_real_server_that_the_healthcheck_sees(self):
        # The image's command line on the host: flags from DCM_FLAG_* (shard,
        # admin token file), then the HEALTHCHECK command against it.
        bindir = os.path.join(BUILD, "bin")
        if not (os.access(os.path.join(bindir, "dcm-server"), os.X_OK)
                and os.access(os.path.join(bindir, "dcm"), os.X_OK)):
            self.skipTest(f"dcm-server or dcm not built in {bindir}")
        import time
        with tempfile.TemporaryDirectory() as tmp:
            store, port_file, token = (os.path.join(tmp, n) for n in ("store", "port", "token"))
            os.mkdir(store)
            with open(token, "w") as f:
                f.write("secret-token\n")
            env = dict(os.environ, DCM_BIN_DIR=bindir, DCM_STORE=store,
                       DCM_FLAG_ADDRESS="127.0.0.1:0", DCM_FLAG_PORT_FILE=port_file,
                       DCM_FLAG_ADMIN_TOKEN_FILE=token, DCM_FLAG_SHARD="1/3")
            # --metrics-address "" turns /metrics off (no fixed port in tests).
            server = subprocess.Popen(["bash", deploy("docker", "entrypoint.sh"), "server",
                                       "--metrics-address", ""], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                for _ in range(600):  # bounded wait for the port file, not a timing assertion
                    if os.path.exists(port_file) or server.poll() is not None:
                        break
                    time.sleep(0.1)
                self.assertTrue(os.path.exists(port_file), server.stderr.read() if server.poll() is not None else "no port file")
                with open(port_file) as f:
                    address = "127.0.0.1:" + f.read().strip()
                probe = dict(DCM_BIN_DIR=bindir, DCM_HEALTH_ADDRESS=address)
                r = run(["bash", deploy("docker", "entrypoint.sh"), "health"], env=probe)
                self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
                self.assertEqual(r.stdout.strip(), "SERVING")
                r = run(["bash", deploy("docker", "entrypoint.sh"), "health", "scene/not-a-scene"], env=probe)
                self.assertNotEqual(r.returncode, 0)
            finally:
                server.terminate()
                server.communicate(timeout=60)
            self.assertEqual(server.returncode, 0)

    def test_tls_layout_probe_sees_a_real_tls_server(self):
        # deploy/k8s/tls on the host: the server started with the manifest's
        # TLS flags (Secret paths moved to a temporary directory), then the
        # probe's exec command with the manifest's DCM_HEALTH_ARGS. A
        # plaintext check (what a native gRPC probe does) must fail there.
        bindir = os.path.join(BUILD, "bin")
        openssl = shutil.which("openssl")
        if not (os.access(os.path.join(bindir, "dcm-server"), os.X_OK)
                and os.access(os.path.join(bindir, "dcm"), os.X_OK) and openssl):
            self.skipTest(f"dcm-server, dcm (in {bindir}) or openssl missing")
        import time
        docs = kustomize_docs(deploy("k8s", "tls"))
        server = [d for d in docs if d["kind"] == "Deployment"
                  and d["metadata"]["name"] == "dcm-server"][0]
        c = pod_spec(server)["containers"][0]
        env = container_env(docs, c)
        secret_dir = "/etc/dcm/secret"
        with tempfile.TemporaryDirectory() as tmp:
            name = env["DCM_HEALTH_ARGS"].split("--tls-server-name=")[1].split()[0]
            ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
            steps = [
                ["req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.crt", "-days", "1",
                 "-subj", "/CN=dcm-test-ca"],
                ["req", *ec, "-keyout", "tls.key", "-out", "tls.csr", "-subj", f"/CN={name}"],
                ["x509", "-req", "-in", "tls.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
                 "-CAcreateserial", "-out", "tls.crt", "-days", "1", "-extfile", "san.ext"]]
            with open(os.path.join(tmp, "san.ext"), "w") as f:
                f.write(f"subjectAltName=DNS:{name}\n")
            with open(os.path.join(tmp, "admin-token"), "w") as f:
                f.write("secret-token\n")
            for step in steps:
                r = run([openssl, *step], cwd=tmp)
                self.assertEqual(r.returncode, 0, r.stderr)
            store, port_file = os.path.join(tmp, "store"), os.path.join(tmp, "port")
            os.mkdir(store)
            moved = {k: v.replace(secret_dir, tmp) for k, v in env.items()}
            # Loopback, picked ports, no drain wait; --metrics-address ""
            # below turns /metrics off (no fixed port in tests).
            moved.update(DCM_BIN_DIR=bindir, DCM_STORE=store, DCM_FLAG_ADDRESS="127.0.0.1:0",
                         DCM_FLAG_PORT_FILE=port_file, DCM_FLAG_METRICS_ADDRESS="",
                         DCM_FLAG_DRAIN_GRACE="0")
            proc = subprocess.Popen(["bash", deploy("docker", "entrypoint.sh"), "server",
                                     "--metrics-address", ""],
                                    env=dict(os.environ, **moved), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            try:
                for _ in range(600):  # bounded wait for the port file, not a timing assertion
                    if os.path.exists(port_file) or proc.poll() is not None:
                        break
                    time.sleep(0.1)
                self.assertTrue(os.path.exists(port_file),
                                proc.stderr.read() if proc.poll() is not None else "no port file")
                with open(port_file) as f:
                    address = "127.0.0.1:" + f.read().strip()
                for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
                    command = c[probe]["exec"]["command"]
                    self.assertEqual(command[0], "/usr/local/bin/dcm-entrypoint")
                    r = run(["bash", deploy("docker", "entrypoint.sh"), *command[1:]],
                            env=dict(DCM_BIN_DIR=bindir, DCM_HEALTH_ADDRESS=address,
                                     DCM_HEALTH_ARGS=moved["DCM_HEALTH_ARGS"]))
                    self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
                    self.assertEqual(r.stdout.strip(), "SERVING")
                plaintext = run(["bash", deploy("docker", "entrypoint.sh"), "health"],
                                env=dict(DCM_BIN_DIR=bindir, DCM_HEALTH_ADDRESS=address,
                                         DCM_HEALTH_ARGS=""))
                self.assertNotEqual(plaintext.returncode, 0, plaintext.stdout)
            finally:
                proc.terminate()
                proc.communicate(timeout=60)
            self.assertEqual(proc.returncode, 0)

    def test_scripts_pass_shellcheck(self):
        tool = shutil.which("shellcheck")
        if not tool:
            self.skipTest("shellcheck not installed")
        r = run([tool, "-S", "warning", *glob.glob(deploy("docker", "*.sh")),
                 *glob.glob(deploy("podman", "*.sh")), *glob.glob(deploy("tools", "*.sh")),
                 os.path.join(SRC, "scripts", "deploy-check")])
        self.assertEqual(r.returncode, 0, r.stdout)


if __name__ == "__main__":
    SRC, BUILD = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    unittest.main(argv=[sys.argv[0], "-v", *sys.argv[3:]])
