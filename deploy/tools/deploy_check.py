#!/usr/bin/python3
"""Runs deploy/ on podman on this host and checks it as a user would, with the
`dcm` CLI and the Python client (dcm_client): scripts/deploy-check (every
phase, on the image `podman build` makes) and the ctest deploy.PodmanTest (the
kube phases, on images of the already-built binaries).

  deploy_check.py --bin-dir DIR --dcm-image IMG [--router-image IMG]
                  [--prometheus-image IMG] [--model train|tiny] PHASE...

PHASE: image | compose | kube-single | kube-sharded (deploy/README.md
"Running it on podman" says what each one checks).

--model train: the trainer publishes (the image's train-synth, as compose and
the manifests run it); tiny: DIR/dcm-test-publish writes an untrained tiny
model into the store volume from the host (fast; the servers hot-reload it).
Run with a python that imports dcm_client (the virtual environment of
tests/python_client/install_package.py). Every container runs through
deploy/podman/podman.sh (host network, runc, ulimits) and binds 127.0.0.1.
Prints one line per check with its time; exits 1 on the first failure, with
the logs of the containers involved. Containers, pods and volumes it made are
removed at the end (and leftovers of an earlier run, by label, at the start).
The pods have the manifests' names: one run at a time on a host.
"""
import argparse
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import zlib

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
DEPLOY = os.path.dirname(HERE)
PODMAN = os.path.join(DEPLOY, "podman", "podman.sh")
sys.path.insert(0, HERE)
import kube_local  # noqa: E402
import shard_of  # noqa: E402

try:
    from dcm_client import Client, DcmError
except ImportError as e:
    sys.exit("deploy_check: the Python client is not importable (%s); run with the python "
             "of tests/python_client/install_package.py's virtual environment" % e)

LABEL = "dcm.deploy-check"
# Uploaded through the router in the sharded layout; with synth (the trained
# or tiny model's scene, shard 2) they cover the 3 shards (shard_of.py).
UPLOADED = ("eth", "gate", "univ", "zara1")
# The trainer's demo scene (train-synth) made short, so that a training run
# takes minutes on a small machine rather than tens of minutes.
SYNTH_FRAMES = "DCM_SYNTH_FRAMES=400"


class CheckFailed(Exception):
    pass


def log(msg):
    print("deploy-check: " + msg, flush=True)


def run(cmd, check=True, timeout=600, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    if check and r.returncode != 0:
        raise CheckFailed("%s: exit %d\n%s%s" % (" ".join(cmd), r.returncode,
                                                 r.stdout[-3000:], r.stderr[-3000:]))
    return r


def podman(*args, check=True, timeout=600):
    return run([PODMAN, *args], check=check, timeout=timeout)


def free_ports(count, start=23100):
    """`count` consecutive 127.0.0.1 TCP ports that nothing listens on, from
    below the ephemeral range (no clash with the suite's port-0 servers)."""
    base = start
    while base + count < 32768:
        ok = True
        for p in range(base, base + count):
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", p))
                except OSError:
                    ok = False
                    break
        if ok:
            return base
        base += count
    raise CheckFailed("no %d free ports below 32768" % count)


def wait_for(what, fn, timeout):
    """Calls fn until it returns a true value; raises with its last error."""
    deadline = time.monotonic() + timeout
    last = None
    while True:
        try:
            v = fn()
            if v:
                return v
        except (CheckFailed, DcmError, OSError, ValueError, KeyError) as e:
            last = e
        if time.monotonic() > deadline:
            raise CheckFailed("%s: not within %d s (last: %s)" % (what, timeout, last))
        time.sleep(0.5)


def png(width, height):
    """An RGB PNG: a light floor with a dark band (a wall) across it."""
    rows = []
    for y in range(height):
        wall = height // 3 <= y < height // 3 + 4
        rows.append(b"\x00" + (b"\x30\x30\x30" if wall else b"\xd0\xd0\xc8") * width)

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"".join(rows))) + chunk(b"IEND", b""))


class Checker:
    def __init__(self, a):
        self.a = a
        self.dcm = os.path.join(a.bin_dir, "dcm")
        self.work = tempfile.mkdtemp(prefix="dcm-deploy-check.")
        self.token = os.path.join(self.work, "token")
        with open(self.token, "w") as f:
            f.write("deploy-check-%d\n" % os.getpid())
        os.chmod(self.token, 0o644)  # uid 10001 reads it through the bind mount
        self.containers, self.volumes, self.kube_files = [], [], []

    # -- helpers -------------------------------------------------------------

    def step(self, phase, what, fn, *args, **kw):
        start = time.monotonic()
        v = fn(*args, **kw)
        log("%s: %s ok (%.1f s)" % (phase, what, time.monotonic() - start))
        return v

    def cli(self, address, *args, token=False, check=True):
        cmd = [self.dcm, "--address=" + address, "--deadline-ms=10000"]
        if token:
            cmd.append("--token-file=" + self.token)
        return run(cmd + list(args), check=check, timeout=60)

    def serving(self, address):
        return self.cli(address, "health", check=False).stdout.strip() == "SERVING"

    def tracks(self, address, scene):
        """An observed straight walk in the middle of the scene (obs_len points)."""
        status = Client(address, timeout=10).status()
        s = next(x for x in status.scenes if x.name == scene)
        n = status.obs_len
        return [(s.width * (0.4 + 0.02 * i), s.height * (0.6 - 0.01 * i)) for i in range(n)]

    def predict_both(self, address, scene, status_address=None):
        """Predict with the CLI and with the Python client; returns the weights version."""
        points = self.tracks(status_address or address, scene)
        csv = os.path.join(self.work, "tracks-%s.csv" % scene)
        with open(csv, "w") as f:
            f.writelines("ped,%.2f,%.2f\n" % p for p in points)
        out = json.loads(self.cli(address, "predict", "--scene", scene, "--tracks", csv,
                                  "--samples", "2", "--seed", "7", "--json").stdout)
        if (out["scene"] != scene or len(out["agents"]) != 1 or out["fallback"]
                or int(out["weights_version"]) <= 0):
            raise CheckFailed("dcm predict %s: %s" % (scene, json.dumps(out)[:400]))
        p = Client(address, timeout=10).predict(scene, {"ped": points}, samples=2, seed=7)
        if p.trajectories.shape[:2] != (1, 2) or p.weights_version <= 0:
            raise CheckFailed("dcm_client predict %s: %s, weights %d"
                              % (scene, p.trajectories.shape, p.weights_version))
        return p.weights_version

    def stream_one(self, address, scene, status_address=None):
        """PredictStream with the Python client: one agent, obs_len steps; the last
        step's answer must predict it. Returns the weights version."""
        points = self.tracks(status_address or address, scene)
        out = list(Client(address, timeout=30).stream(scene, ({"ped": p} for p in points),
                                                      samples=2, seed=7))
        last = out[-1].prediction if len(out) == len(points) else None
        if last is None or last.trajectories.shape[:2] != (1, 2) or last.weights_version <= 0:
            raise CheckFailed("dcm_client stream %s: %d answers for %d steps, last %s"
                              % (scene, len(out), len(points),
                                 None if last is None else last.trajectories.shape))
        return last.weights_version

    def volume_path(self, name):
        return podman("volume", "inspect", "--format", "{{.Mountpoint}}", name).stdout.strip()

    def publish_tiny(self, volume, scenes):
        store = self.volume_path(volume)
        cmd = [os.path.join(self.a.bin_dir, "dcm-test-publish"), "--store", store,
               "--model-dir", os.path.join(self.work, "tiny-model")]
        for s in scenes:
            cmd += ["--scene", "%s:96x128:12" % s]
        run(cmd, timeout=120)
        run(["chown", "-R", "10001:10001", store])

    def logs(self, name):
        r = podman("logs", "--tail", "30", name, check=False)
        return "---- podman logs %s\n%s%s" % (name, r.stdout, r.stderr)

    def cleanup(self):
        """Removes what this check made, and what an earlier run left: the
        pods of every container labelled LABEL, those containers, the
        volumes labelled LABEL or named by this run."""
        for f in self.kube_files:
            podman("kube", "down", f, check=False)
        labelled = podman("ps", "-a", "--format", "{{.ID}} {{.Pod}}", "--filter",
                          "label=" + LABEL, check=False).stdout.split("\n")
        pods = sorted({line.split()[1] for line in labelled if len(line.split()) == 2})
        if pods:
            podman("pod", "rm", "-f", "-t", "0", *pods, check=False)
        ids = [line.split()[0] for line in labelled if line.strip()]
        if ids:
            podman("rm", "-f", "-t", "0", *ids, check=False)
        vols = podman("volume", "ls", "-q", "--filter", "label=" + LABEL, check=False)
        self.volumes += vols.stdout.split()
        for c in self.containers:
            podman("rm", "-f", "-t", "0", c, check=False)
        for v in self.volumes:
            podman("volume", "rm", "-f", v, check=False)
        self.containers, self.volumes, self.kube_files = [], [], []

    # -- 1. the image alone --------------------------------------------------

    def phase_image(self):
        ph = "image"
        base = free_ports(2)
        addr, metrics = "127.0.0.1:%d" % base, "127.0.0.1:%d" % (base + 1)
        vol, name = "dcmcheck-image-store", "dcmcheck-image"
        podman("volume", "create", "--label", LABEL, vol)
        self.volumes.append(vol)
        if self.a.model == "train":
            self.step(ph, "train-synth publishes into the store volume", podman, "run", "--rm",
                      "--label", LABEL, "-v", vol + ":/store", "-e", SYNTH_FRAMES,
                      self.a.dcm_image, "train-synth",
                      "--epochs", "1", "--threads", "2", timeout=1800)
        else:
            self.publish_tiny(vol, ["synth"])
        self.containers.append(name)
        podman("run", "-d", "--name", name, "--label", LABEL, "--read-only", "--tmpfs", "/tmp",
               "--cap-drop", "ALL", "--security-opt", "no-new-privileges",
               "-v", vol + ":/store", "-v", self.token + ":/run/secrets/token:ro",
               "-e", "DCM_FLAG_ADMIN_TOKEN_FILE=/run/secrets/token",
               "-e", "DCM_FLAG_ADDRESS=" + addr, "-e", "DCM_FLAG_METRICS_ADDRESS=" + metrics,
               "-e", "DCM_HEALTH_ADDRESS=" + addr, self.a.dcm_image)
        try:
            self.step(ph, "health SERVING (dcm health)", wait_for, "health of " + addr,
                      lambda: self.serving(addr), 90)
            users = podman("top", name, "user", "huser").stdout.split()[2:]
            if not users or any(u not in ("dcm", "10001") for u in users):
                raise CheckFailed("server runs as %s, not uid 10001" % users)
            log("%s: server process runs as %s (uid 10001)" % (ph, users[0]))
            hc = podman("inspect", "--format", "{{json .Config.Healthcheck}}", name).stdout
            if "dcm-entrypoint" not in hc:
                raise CheckFailed("the image has no HEALTHCHECK (podman build --format docker?): "
                                  + hc)
            self.step(ph, "HEALTHCHECK command (podman healthcheck run)", podman,
                      "healthcheck", "run", name)
            self.step(ph, "predict synth (dcm CLI + dcm_client)", self.predict_both, addr, "synth")
            scenes = self.cli(addr, "scenes", token=True).stdout
            if "synth" not in scenes:
                raise CheckFailed("dcm scenes with the token: no synth in %r" % scenes)
            refused = self.cli(addr, "scenes", check=False)
            if refused.returncode == 0:
                raise CheckFailed("dcm scenes without the admin token was answered")
            log("%s: admin call needs the token (without: %s)" % (ph, refused.stderr.strip()[:80]))
            self.step(ph, "podman stop (SIGTERM, drain)", podman, "stop", "-t", "30", name)
            code = podman("inspect", "--format", "{{.State.ExitCode}}", name).stdout.strip()
            if code != "0":
                raise CheckFailed("dcm-server exited %s after SIGTERM\n%s" % (code, self.logs(name)))
            log("%s: exit code 0 after SIGTERM" % ph)
        except (CheckFailed, DcmError) as e:
            raise CheckFailed("%s\n%s" % (e, self.logs(name)))

    # -- 2. compose ------------------------------------------------------------

    def phase_compose(self):
        ph = "compose"
        base = free_ports(3)
        addr, metrics, prom = ("127.0.0.1:%d" % (base + i) for i in range(3))
        compose_dir = os.path.join(DEPLOY, "compose")
        with open(os.path.join(DEPLOY, "prometheus", "prometheus.yml")) as f:
            pcfg = yaml.safe_load(f)
        pcfg["global"]["scrape_interval"] = "2s"
        job = next(j for j in pcfg["scrape_configs"] if j["job_name"] == "dcm")
        job["static_configs"][0]["targets"] = [metrics]
        pfile = os.path.join(self.work, "prometheus-host.yml")
        with open(pfile, "w") as f:
            yaml.safe_dump(pcfg, f)
        os.chmod(pfile, 0o644)
        host = {"labels": {LABEL: "1"}}
        # The project's network is the host's (deploy/podman/compose-podman.sh).
        override = {"networks": {"default": {"external": True, "name": "host"}}, "services": {
            "server": dict(host, image=self.a.dcm_image, environment={
                "DCM_FLAG_ADDRESS": addr, "DCM_FLAG_METRICS_ADDRESS": metrics,
                "DCM_HEALTH_ADDRESS": addr}),
            "trainer": dict(host, image=self.a.dcm_image,
                            environment=dict([SYNTH_FRAMES.split("=")])),
            # podman-compose 1.0.3 appends an override's command to the base
            # one and replaces a volume by its target: add a flag, swap the file.
            "prometheus": dict(host, image=self.a.prometheus_image,
                               command=["--web.listen-address=" + prom],
                               volumes=[pfile + ":/etc/prometheus/prometheus.yml:ro"]),
        }}
        ofile = os.path.join(self.work, "compose-host.yml")
        with open(ofile, "w") as f:
            yaml.safe_dump(override, f)
        project = "dcmcheck"
        compose = ["podman-compose", "--podman-path",
                   os.path.join(DEPLOY, "podman", "compose-podman.sh"), "-p", project, "-f",
                   os.path.join(compose_dir, "docker-compose.yml"), "-f", ofile]
        env = dict(os.environ, CONTAINERS_CONF=os.path.join(DEPLOY, "podman", "containers.conf"))

        def up(*args, timeout=600):
            return run(compose + list(args), timeout=timeout, env=env, cwd=compose_dir)
        self.compose_down = lambda: run(compose + ["down", "-v"], check=False, env=env,
                                        cwd=compose_dir)
        try:
            self.step(ph, "podman-compose up server prometheus", up, "up", "-d", "--no-build",
                      "server", "prometheus")
            self.step(ph, "server health SERVING (empty store)", wait_for, "health of " + addr,
                      lambda: self.serving(addr), 90)
            if self.a.model == "train":
                self.step(ph, "trainer (train-synth) publishes", up, "run", "--rm", "--no-deps",
                          "trainer", timeout=1800)
            else:
                vol = project + "_store"
                self.publish_tiny(vol, ["synth"])

            def reloaded():
                st = Client(addr, timeout=5).status()
                return any(s.name == "synth" and s.state == "SERVING" for s in st.scenes)
            self.step(ph, "server hot-reloads the publish", wait_for, "synth serving", reloaded, 60)
            self.step(ph, "predict synth (dcm CLI + dcm_client)", self.predict_both, addr, "synth")

            def scraped():
                q = run(["curl", "-sf", "http://%s/api/v1/query?query=%s" % (
                    prom, "dcm_scenes_serving%7Bjob%3D%22dcm%22%7D")], check=False).stdout
                r = json.loads(q)["data"]["result"] if q else []
                return r and float(r[0]["value"][1]) >= 1 and r
            result = self.step(ph, "Prometheus scrapes /metrics (API on loopback)", wait_for,
                               "dcm_scenes_serving in Prometheus", scraped, 60)
            log("%s: Prometheus: dcm_scenes_serving%s = %s" % (
                ph, json.dumps(result[0]["metric"], sort_keys=True), result[0]["value"][1]))
            rules = json.loads(run(["curl", "-sf", "http://%s/api/v1/rules" % prom]).stdout)
            alerts = sorted(r["name"] for g in rules["data"]["groups"] for r in g["rules"])
            log("%s: Prometheus loaded the alert rules %s" % (ph, ", ".join(alerts)))
        except (CheckFailed, DcmError) as e:
            names = podman("ps", "-a", "--format", "{{.Names}}", "--filter",
                           "label=" + LABEL, check=False).stdout
            raise CheckFailed("%s\n%s" % (e, "".join(self.logs(n) for n in names.split())))
        finally:
            self.compose_down()

    # -- 3. Kubernetes manifests ----------------------------------------------

    def play(self, directory, tag, overrides=None, jobs=True):
        sdir = os.path.join(self.work, "secrets-" + tag)
        images = {"dcm:dev": self.a.dcm_image}
        if self.a.router_image:
            images["dcm-router:dev"] = self.a.router_image
        # The admin token replaced, as the Secret's comment asks.
        overrides = dict(overrides or {}, **{"dcm-server-secret": {
            "admin-token": open(self.token).read().strip()}})
        docs, ports = kube_local.render(os.path.join(DEPLOY, "k8s", directory), images,
                                        free_ports(16), sdir, overrides)
        for d in docs:
            d["metadata"].setdefault("labels", {})[LABEL] = "1"
            if d["kind"] == "Deployment":
                d["spec"]["template"]["metadata"].setdefault("labels", {})[LABEL] = "1"
        if not jobs:
            docs = [d for d in docs if d["kind"] != "Pod"]
        for d in docs:
            if d["kind"] == "Pod":
                for c in d["spec"]["containers"]:
                    name, value = SYNTH_FRAMES.split("=")
                    c.setdefault("env", []).append({"name": name, "value": value})
        path = os.path.join(self.work, tag + ".yaml")
        with open(path, "w") as f:
            yaml.safe_dump_all(docs, f, sort_keys=False)
        self.kube_files.append(path)
        for d in docs:
            if d["kind"] == "PersistentVolumeClaim":
                self.volumes.append(d["metadata"]["name"])
            spec = d["spec"]["template"]["spec"] if d["kind"] == "Deployment" else d.get("spec", {})
            # podman makes a named volume of each emptyDir and of each ConfigMap
            # mounted as one.
            self.volumes += [v["name"] for v in spec.get("volumes", []) if "emptyDir" in v]
            self.volumes += [v["configMap"]["name"] for v in spec.get("volumes", [])
                             if "configMap" in v]
        podman("kube", "play", "--network", "host", path)
        return ports

    def wait_trainer_pod(self):
        """Waits for the Job's pod (dcm-train) to exit 0."""
        def done():
            state = podman("inspect", "--format", "{{.State.Status}} {{.State.ExitCode}}",
                           "dcm-train-trainer").stdout.split()
            if state[0] == "exited" and state[1] != "0":
                raise CheckFailed("dcm-train exited %s" % state[1])
            return state == ["exited", "0"]
        wait_for("dcm-train to exit", done, 1800)

    def kube_logs(self):
        names = podman("ps", "-a", "--format", "{{.Names}}", "--filter", "label=" + LABEL,
                       check=False).stdout.split()
        return "".join(self.logs(n) for n in names if not n.endswith("-infra"))

    def phase_kube_single(self):
        ph = "kube single"
        try:
            ports = self.step(ph, "podman kube play deploy/k8s/single", self.play, "single",
                              "single", None, self.a.model == "train")
            addr = "127.0.0.1:%d" % ports["dcm-server"]["grpc"]
            ctr = "dcm-server-pod-0-server"
            self.step(ph, "Deployment dcm-server health SERVING", wait_for, "health of " + addr,
                      lambda: self.serving(addr), 90)
            if self.a.model == "train":
                self.step(ph, "Job dcm-train publishes", self.wait_trainer_pod)
            else:
                self.publish_tiny("dcm-store", ["synth"])

            def reloaded():
                return any(s.name == "synth" and s.state == "SERVING"
                           for s in Client(addr, timeout=5).status().scenes)
            self.step(ph, "server hot-reloads the publish", wait_for, "synth serving", reloaded, 60)
            self.step(ph, "probes (podman healthcheck run: dcm-entrypoint health)", podman,
                      "healthcheck", "run", ctr)
            self.step(ph, "predict synth (dcm CLI + dcm_client)", self.predict_both, addr, "synth")
            before = int(podman("inspect", "--format", "{{.RestartCount}}", ctr).stdout)
            # SIGKILL to the process from the host, as a crash or the OOM killer
            # would end it (`podman kill` counts as stopped by the user: no restart).
            os.kill(int(podman("inspect", "--format", "{{.State.Pid}}", ctr).stdout), 9)
            self.step(ph, "SIGKILLed server restarted (restartPolicy Always)", wait_for,
                      "restart of " + ctr, lambda: int(podman(
                          "inspect", "--format", "{{.RestartCount}}", ctr).stdout) > before, 60)
            self.step(ph, "restarted server SERVING", wait_for, "health of " + addr,
                      lambda: self.serving(addr), 90)
            self.step(ph, "predict synth after the restart", self.predict_both, addr, "synth")
        except (CheckFailed, DcmError) as e:
            raise CheckFailed("%s\n%s" % (e, self.kube_logs()))
        finally:
            self.cleanup()

    def phase_kube_sharded(self):
        ph = "kube sharded"
        scenes = sorted(UPLOADED + ("synth",))
        owner = {s: shard_of.shard_of(s, 3) for s in scenes}
        if sorted(set(owner.values())) != [0, 1, 2]:
            raise CheckFailed("scenes %s do not cover the 3 shards: %s" % (scenes, owner))
        # The router's table for these scenes, as an operator makes it.
        table = shard_of.haproxy_map(scenes, 3) + "\n"
        try:
            ports = self.step(ph, "podman kube play deploy/k8s/sharded (3 shards + HAProxy)",
                              self.play, "sharded", "sharded",
                              {"dcm-router": {"scenes.map": table}}, self.a.model == "train")
            shard = {i: "127.0.0.1:%d" % ports["dcm-server-shard-%d" % i]["grpc"] for i in range(3)}
            router = "127.0.0.1:%d" % ports["dcm-router"]["grpc"]
            for i, a in shard.items():
                self.step(ph, "shard %d health SERVING" % i, wait_for, "health of " + a,
                          lambda a=a: self.serving(a), 90)
            if self.a.model == "train":
                self.step(ph, "Job dcm-train publishes", self.wait_trainer_pod)
            else:
                self.publish_tiny("dcm-store", ["synth"])
            expected = {i: [] for i in range(3)}
            expected[owner["synth"]] = ["synth"]

            # Every shard loads the weights (an upload needs them to encode its
            # map); each serves the published scenes it owns.
            def loaded(i):
                st = Client(shard[i], timeout=5).status()
                names = sorted(s.name for s in st.scenes if s.state == "SERVING")
                return (names == expected[i] and any(v.loaded for v in st.weights_versions)
                        or None)
            for i in range(3):
                self.step(ph, "shard %d loads the weights, serves %s" % (i, expected[i]),
                          wait_for, "scenes of shard %d" % i, lambda i=i: loaded(i), 60)
            c = Client(router, token=open(self.token).read().strip(), timeout=60)
            # HAProxy marks a shard DOWN when its first TCP check comes before
            # the shard listens, and UP again at its next check (within 1 s,
            # haproxy.cfg): until then it answers 503 (UNAVAILABLE), so the
            # upload is retried.
            for s in UPLOADED:
                r = self.step(ph, "upload %s through the router (owner: shard %d)" % (s, owner[s]),
                              wait_for, "upload %s through the router" % s,
                              lambda s=s: c.upload_scene(s, png(128, 96), scale=12.0), 30)
                if r.map_version <= 0:
                    raise CheckFailed("upload %s: map version %d" % (s, r.map_version))
                expected[owner[s]].append(s)
            for i in range(3):
                listed = sorted(line.split()[0] for line in self.cli(
                    shard[i], "scenes", token=True).stdout.splitlines()[1:] if line.strip())
                if listed != sorted(expected[i]):
                    raise CheckFailed("dcm scenes on shard %d: %s, expected %s"
                                      % (i, listed, sorted(expected[i])))
            log("%s: dcm scenes on each shard = its scenes: %s" % (
                ph, "; ".join("%d: %s" % (i, ",".join(sorted(expected[i]))) for i in range(3))))
            for s in scenes:
                self.step(ph, "predict %s through the router (shard %d)" % (s, owner[s]),
                          self.predict_both, router, s, shard[owner[s]])
                # A stream names its scene in the x-dcm-scene header as well:
                # HAProxy sees headers, not messages.
                self.step(ph, "stream %s through the router (shard %d)" % (s, owner[s]),
                          self.stream_one, router, s, shard[owner[s]])
                wrong = shard[(owner[s] + 1) % 3]
                p = self.cli(wrong, "predict", "--scene", s, "--tracks",
                             os.path.join(self.work, "tracks-%s.csv" % s), check=False)
                if p.returncode == 0 or "NOT_FOUND" not in p.stdout + p.stderr:
                    raise CheckFailed("shard %s answered predict %s: %s%s"
                                      % (wrong, s, p.stdout, p.stderr))
            log("%s: a shard that does not own a scene answers NOT_FOUND for it" % ph)
        except (CheckFailed, DcmError) as e:
            raise CheckFailed("%s\n%s" % (e, self.kube_logs()))
        finally:
            self.cleanup()


PHASES = {"image": Checker.phase_image, "compose": Checker.phase_compose,
          "kube-single": Checker.phase_kube_single, "kube-sharded": Checker.phase_kube_sharded}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bin-dir", required=True, help="the host's dcm (and dcm-test-publish)")
    p.add_argument("--dcm-image", required=True)
    p.add_argument("--router-image")
    p.add_argument("--prometheus-image")
    p.add_argument("--model", choices=["train", "tiny"], default="train")
    p.add_argument("phases", nargs="+", choices=sorted(PHASES))
    a = p.parse_args()
    if "kube-sharded" in a.phases and not a.router_image:
        p.error("kube-sharded needs --router-image")
    if "compose" in a.phases and not a.prometheus_image:
        p.error("compose needs --prometheus-image")
    c = Checker(a)
    c.cleanup()
    start = time.monotonic()
    try:
        for phase in a.phases:
            t = time.monotonic()
            try:
                PHASES[phase](c)
            finally:
                c.cleanup()
            log("%s: passed (%.1f s)" % (phase, time.monotonic() - t))
    except (CheckFailed, DcmError) as e:
        log("FAILED: %s" % e)
        return 1
    finally:
        shutil.rmtree(c.work, ignore_errors=True)
    log("all of %s passed (%.1f s)" % (" ".join(a.phases), time.monotonic() - start))
    return 0


if __name__ == "__main__":
    sys.exit(main())
