"""End-to-end tests of the installed dcm_client package (client/python)
against real dcm-server processes on 127.0.0.1.

Run by ctest with the virtual environment's python that
install_package.py built (tests/CMakeLists.txt):
  BUILD/python_client/venv/bin/python tests/python_client/dcm_client_test.py \\
      --bin-dir BUILD/bin --source-dir .

Two servers on one tiny untrained model (dcm-test-publish, scene synth
96x128 px at 12 px/m):
  main:  plaintext, admin token, --max-agents 8, and a scene "broken" whose
         only map version fails verification (UNAVAILABLE, FAILED state);
  other: mTLS, --fallback, --max-queue 1 with a 2 s batching delay (queue
         full, expiry while queued), --scenes synth, polling only (Reload).
Every call of the package, every error path of the server that the package
can reach, and predictions equal to the `dcm` C++ CLI's for the same seed.
"""
import argparse
import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import grpc
import numpy as np

import dcm_client
from dcm_client import Client, DcmError, Tls

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testing"))
from dcm_server import DcmServer, metric_names, png, publish_tiny_model, republish  # noqa: E402

ARGS = None
ENV = None
TOKEN = "py-client-test-token"
SCALE = 12.0  # px per metre of synth (its homography is this scaling)
C = grpc.StatusCode
# assertRefused(field=ANY_FIELD): whatever field the message names, if any.
ANY_FIELD = object()


def scene_image(height, width):
    """A reference image: a light floor with a dark obstacle block."""
    img = np.full((height, width, 3), 200, np.uint8)
    img[height // 3:height // 2, width // 3:width // 2] = (60, 40, 40)
    return img


def walk(agents=2, points=10, x0=20.0, y0=30.0):
    """{walker-i: (points, 2)}: straight walks inside synth (96x128 px)."""
    t = np.arange(points, dtype=np.float64)
    return {"walker-%d" % a: np.stack([x0 + 3 * t + 12 * a, y0 + 2 * t + 4 * a], axis=1)
            for a in range(agents)}


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, **kw)


class Environment:
    """The two servers and everything they read, in one temporary directory."""

    def __init__(self):
        self.tmp = tempfile.mkdtemp(prefix="dcm_client_test_")
        self.servers = []
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    def _start(self):
        tmp = self.tmp
        store = publish_tiny_model(ARGS.bin_dir, tmp)
        other_store = os.path.join(tmp, "other-store")
        shutil.copytree(store, other_store)
        # "broken": a map version whose file no longer matches its manifest,
        # so the scene is known but never gets a ready version.
        broken = os.path.join(store, "maps", "broken", "1")
        shutil.copytree(os.path.join(store, "maps", "synth", "1"), broken)
        with open(os.path.join(broken, "manifest.json")) as f:
            victim = json.load(f)["files"][0]["path"]
        with open(os.path.join(broken, victim), "ab") as f:
            f.write(b"corrupted")
        self.certs = os.path.join(tmp, "certs")
        os.mkdir(self.certs)
        for name in ("server", "client"):
            r = run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                     "ec_paramgen_curve:prime256v1", "-nodes", "-days", "1",
                     "-keyout", self.cert(name + ".key"), "-out", self.cert(name + ".crt"),
                     "-subj", "/CN=localhost", "-addext",
                     "subjectAltName=DNS:localhost,IP:127.0.0.1"])
            if r.returncode != 0:
                raise RuntimeError("openssl: " + r.stderr)
        self.main = DcmServer(ARGS.bin_dir, store, tmp, "--admin-token", TOKEN,
                              "--max-agents", "8", name="main")
        self.servers.append(self.main)
        self.other = DcmServer(
            ARGS.bin_dir, other_store, tmp, "--tls-cert", self.cert("server.crt"),
            "--tls-key", self.cert("server.key"), "--tls-client-ca", self.cert("client.crt"),
            "--fallback", "--max-queue", "1", "--max-queue-delay-us", "2000000",
            "--max-batch-agents", "4", "--scenes", "synth", "--no-inotify",
            "--poll-interval", "0", name="other")
        self.servers.append(self.other)
        self.other_store = other_store
        self.main.wait()
        self.other.wait()
        self.client = Client(self.main.address, token=TOKEN)
        self.tls = Tls(root_ca=self.cert("server.crt"), cert=self.cert("client.crt"),
                       key=self.cert("client.key"), server_name="localhost")
        self.other_client = Client(self.other.address, tls=self.tls)
        status = self.client.status()
        self.obs_len, self.pred_len = status.obs_len, status.pred_len

    def cert(self, name):
        return os.path.join(self.certs, name)

    def close(self):
        # Clients first: a server's shutdown waits for connected clients to go.
        for c in (getattr(self, "client", None), getattr(self, "other_client", None)):
            if c is not None:
                c.close()
        for s in self.servers:
            s.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)


def setUpModule():
    global ENV
    ENV = Environment()


def tearDownModule():
    if ENV is not None:
        ENV.close()


class ServerTestCase(unittest.TestCase):
    def assertRefused(self, call, code, field=None, agent_id=None):
        """Asserts call() raises DcmError with this code and field; returns the error."""
        with self.assertRaises(DcmError) as caught:
            call()
        e = caught.exception
        self.assertEqual(e.code, code, e)
        if field is not ANY_FIELD:
            self.assertEqual(e.field, field, e)
        self.assertEqual(e.agent_id, agent_id, e)
        self.assertTrue(e.message, e)
        self.assertIn(code.name, str(e))
        return e


class InstalledPackageTest(unittest.TestCase):
    def test_runs_the_installed_wheel_from_a_virtual_environment(self):
        self.assertNotEqual(sys.prefix, sys.base_prefix, "not inside a virtual environment")
        self.assertTrue(os.path.realpath(dcm_client.__file__).startswith(
            os.path.realpath(sys.prefix)), dcm_client.__file__)
        from dcm_client._proto.dcm.v1 import dcm_pb2
        self.assertEqual(dcm_pb2.DESCRIPTOR.package, "dcm.v1")
        self.assertEqual(dcm_client.__version__, "0.1.0")


class PredictTest(ServerTestCase):
    def test_returns_samples_per_agent_and_the_versions_served(self):
        tracks = walk()
        p = ENV.client.predict("synth", tracks, samples=3, seed=11, request_id="py-1")
        self.assertEqual(p.trajectories.shape, (2, 3, ENV.pred_len, 2))
        self.assertEqual(p.trajectories.dtype, np.float64)
        self.assertTrue(np.isfinite(p.trajectories).all())
        self.assertEqual(p.agent_ids, ("walker-0", "walker-1"))
        self.assertEqual((p.weights_version, p.map_version), (1, 1))
        self.assertEqual((p.scene, p.units, p.predictor, p.fallback, p.request_id),
                         ("synth", "pixels", "deep-context-maps", False, "py-1"))
        self.assertEqual((p.obs_len, p.pred_len), (10, 8))
        np.testing.assert_array_equal(p["walker-1"], p.trajectories[1])
        with self.assertRaises(KeyError):
            p["nobody"]
        # The prediction continues from the last observed point, not from elsewhere.
        first = p.trajectories[:, :, 0, :]
        last = np.stack([tracks["walker-0"][-1], tracks["walker-1"][-1]])[:, None, :]
        self.assertLess(np.abs(first - last).max(), 50)

    def test_same_seed_same_answer_and_samples_default_to_one(self):
        a = ENV.client.predict("synth", walk(), samples=4, seed=99)
        b = ENV.client.predict("synth", walk(), samples=4, seed=99)
        np.testing.assert_array_equal(a.trajectories, b.trajectories)
        self.assertEqual(ENV.client.predict("synth", walk()).trajectories.shape,
                         (2, 1, ENV.pred_len, 2))

    def test_walkable_candidates_return_samples_per_agent(self):
        p = ENV.client.predict("synth", walk(), samples=3, seed=11, walkable_candidates=30)
        self.assertEqual(p.trajectories.shape, (2, 3, ENV.pred_len, 2))
        self.assertTrue(np.isfinite(p.trajectories).all())

    def test_array_input_gets_index_ids_and_the_same_answer(self):
        tracks = walk(3)
        as_dict = ENV.client.predict("synth", tracks, samples=2, seed=5)
        as_array = ENV.client.predict("synth", np.stack(list(tracks.values())), samples=2,
                                      seed=5)
        self.assertEqual(as_array.agent_ids, ("0", "1", "2"))
        np.testing.assert_array_equal(as_dict.trajectories, as_array.trajectories)

    def test_equals_the_cpp_client_for_the_same_seed(self):
        tracks = walk(3)
        path = os.path.join(ENV.tmp, "tracks.json")
        for units, factor in (("pixels", 1.0), ("meters", 1 / SCALE)):
            with self.subTest(units=units):
                sent = {k: v * factor for k, v in tracks.items()}
                with open(path, "w") as f:
                    json.dump({"agents": [{"id": k, "observed": v.tolist()}
                                          for k, v in sent.items()]}, f)
                r = run([os.path.join(ARGS.bin_dir, "dcm"), "--address", ENV.main.address,
                         "predict", "--scene", "synth", "--tracks", path, "--units", units,
                         "--samples", "5", "--seed", "4242", "--json"])
                self.assertEqual(r.returncode, 0, r.stderr)
                cpp = json.loads(r.stdout)
                cpp_array = np.array([[[(q["x"], q["y"]) for q in s["points"]]
                                       for s in a["samples"]] for a in cpp["agents"]])
                p = ENV.client.predict("synth", sent, samples=5, units=units, seed=4242)
                self.assertEqual(p.agent_ids, tuple(a["id"] for a in cpp["agents"]))
                self.assertEqual(p.trajectories.shape, (3, 5, ENV.pred_len, 2))
                np.testing.assert_array_equal(p.trajectories, cpp_array)
                self.assertEqual(p.units, units)
                self.assertEqual((int(cpp["weights_version"]), int(cpp["map_version"])),
                                 (p.weights_version, p.map_version))

    def test_meters_are_the_pixels_through_the_homography(self):
        tracks = walk()
        px = ENV.client.predict("synth", tracks, samples=2, seed=8)
        m = ENV.client.predict("synth", {k: v / SCALE for k, v in tracks.items()},
                               samples=2, units="meters", seed=8)
        self.assertEqual(m.units, "meters")
        np.testing.assert_allclose(m.trajectories, px.trajectories / SCALE,
                                   rtol=1e-6, atol=1e-6)

    def test_pinned_versions(self):
        p = ENV.client.predict("synth", walk(), map_version=1, weights_version=1)
        self.assertEqual((p.weights_version, p.map_version), (1, 1))
        self.assertRefused(lambda: ENV.client.predict("synth", walk(), map_version=9),
                           C.NOT_FOUND)
        self.assertRefused(lambda: ENV.client.predict("synth", walk(), weights_version=9),
                           C.NOT_FOUND)

    def test_bad_requests_are_invalid_argument_naming_the_field(self):
        good = walk(1)["walker-0"]
        nan, inf, far = good.copy(), good.copy(), good.copy()
        nan[4, 0] = float("nan")
        inf[2, 1] = float("inf")
        far[7] = (5000.0, 30.0)
        cases = [
            # (what, tracks, keyword arguments, field, agent id)
            ("too few points", {"a": good, "b": good[:3]}, {}, "agents[1].observed", "b"),
            ("too many points", {"a": np.vstack([good, good])}, {}, "agents[0].observed", "a"),
            ("NaN", {"a": good, "b": nan}, {}, "agents[1].observed[4]", "b"),
            ("infinity", {"a": inf}, {}, "agents[0].observed[2]", "a"),
            ("far outside the scene", {"a": good, "b": far}, {}, "agents[1].observed[7]", "b"),
            ("more agents than --max-agents", walk(9), {}, "agents", None),
            ("no agent", {}, {}, "agents", None),
            ("empty id", {"": good}, {}, "agents[0].id", ""),
            ("ids equal once str()ed", {1: good, "1": good}, {}, "agents[1].id", "1"),
            ("samples above --max-samples", walk(1), {"samples": 21}, "num_samples", None),
            ("negative samples", walk(1), {"samples": -1}, "num_samples", None),
            ("negative map version", walk(1), {"map_version": -1}, "map_version", None),
            ("negative weights version", walk(1), {"weights_version": -2},
             "weights_version", None),
            ("candidates above --max-candidates", walk(1), {"walkable_candidates": 101},
             "walkable_candidates", None),
        ]
        for what, tracks, kwargs, field, agent in cases:
            with self.subTest(what):
                self.assertRefused(lambda: ENV.client.predict("synth", tracks, **kwargs),
                                   C.INVALID_ARGUMENT, field, agent)
        self.assertRefused(lambda: ENV.client.predict("", walk()), C.INVALID_ARGUMENT, "scene")

    def test_unknown_scene_is_not_found(self):
        e = self.assertRefused(lambda: ENV.client.predict("atlantis", walk()), C.NOT_FOUND)
        self.assertIn("atlantis", e.message)

    def test_scene_without_a_ready_version_is_unavailable(self):
        e = self.assertRefused(lambda: ENV.client.predict("broken", walk()), C.UNAVAILABLE)
        self.assertIn("broken", e.message)

    def test_meters_on_a_scene_without_homography_is_failed_precondition(self):
        ENV.client.upload_scene("flat", png(scene_image(64, 80)), scale=10.0)
        p = ENV.client.predict("flat", walk(), seed=3)
        self.assertEqual(p.map_version, 1)
        self.assertRefused(lambda: ENV.client.predict("flat", walk(), units="meters"),
                           C.FAILED_PRECONDITION, "units")

    def test_arguments_that_cannot_be_sent_raise_before_any_call(self):
        unreachable = Client("127.0.0.1:1", retries=0)
        for call, error in [
                (lambda: unreachable.predict("synth", walk(), units="feet"), ValueError),
                (lambda: unreachable.predict("synth", walk(), seed=0), ValueError),
                (lambda: unreachable.predict("synth", walk(), seed=2 ** 64), ValueError),
                (lambda: unreachable.predict("synth", walk(), seed=1.5), TypeError),
                (lambda: unreachable.predict("synth", walk(), samples="3"), TypeError),
                (lambda: unreachable.predict("synth", {"a": np.zeros((10, 3))}), ValueError),
                (lambda: unreachable.predict("synth", np.zeros((2, 10))), ValueError),
                (lambda: unreachable.upload_scene("x", b"i", labels=b"l", polygons=b"p"),
                 ValueError),
                (lambda: Client(retries=9), ValueError),
                (lambda: Client(tls=Tls(cert=b"c")), ValueError)]:
            with self.assertRaises(error):
                call()
        unreachable.close()


class StreamTest(ServerTestCase):
    def steps(self, count, agents=("a", "b")):
        return [{agent: (20.0 + 3 * t + 12 * i, 30.0 + 2 * t + 4 * i)
                 for i, agent in enumerate(agents)} for t in range(count)]

    def test_answers_every_step_once_agents_have_obs_len_positions(self):
        steps = self.steps(ENV.obs_len + 2)
        del steps[ENV.obs_len]["b"]  # b loses its history at this step
        out = list(ENV.client.stream("synth", steps, samples=3, seed=21))
        self.assertEqual([o.step for o in out], list(range(len(steps))))
        for o in out[:ENV.obs_len - 1]:
            self.assertEqual(o.prediction.trajectories.shape, (0, 3, ENV.pred_len, 2))
        self.assertEqual(out[ENV.obs_len - 1].prediction.agent_ids, ("a", "b"))
        self.assertEqual(out[ENV.obs_len].prediction.agent_ids, ("a",))
        self.assertEqual(out[ENV.obs_len + 1].prediction.agent_ids, ("a",))
        # The step's answer is predict() of the same obs_len positions and seed.
        window = steps[:ENV.obs_len]
        tracks = {k: np.array([s[k] for s in window]) for k in ("a", "b")}
        p = ENV.client.predict("synth", tracks, samples=3, seed=21)
        np.testing.assert_array_equal(out[ENV.obs_len - 1].prediction.trajectories,
                                      p.trajectories)
        # Kept on walkable ground the same way.
        kept = list(ENV.client.stream("synth", window, samples=3, seed=21,
                                      walkable_candidates=24))
        np.testing.assert_array_equal(
            kept[-1].prediction.trajectories,
            ENV.client.predict("synth", tracks, samples=3, seed=21,
                               walkable_candidates=24).trajectories)
        self.assertEqual(out[ENV.obs_len - 1].prediction.map_version, 1)

    def test_array_steps_and_a_live_generator(self):
        def live():
            for s in self.steps(ENV.obs_len):
                yield np.array(list(s.values()))
        out = list(ENV.client.stream("synth", live(), seed=2))
        self.assertEqual(out[-1].prediction.agent_ids, ("0", "1"))
        self.assertEqual(out[-1].prediction.trajectories.shape, (2, 1, ENV.pred_len, 2))

    def test_a_bad_step_ends_the_stream_with_the_field_after_the_answers_before_it(self):
        steps = self.steps(4)
        steps[3]["b"] = (float("nan"), 1.0)
        answered = []
        with self.assertRaises(DcmError) as caught:
            for o in ENV.client.stream("synth", steps):
                answered.append(o.step)
        self.assertEqual(answered, [0, 1, 2])
        e = caught.exception
        self.assertEqual((e.code, e.field, e.agent_id, e.method),
                         (C.INVALID_ARGUMENT, "agents[1].position", "b", "PredictStream"))

    def test_other_refused_steps(self):
        cases = [
            ("unknown scene", "atlantis", self.steps(1), C.NOT_FOUND, None),
            ("too many agents", "synth", self.steps(1, agents=[str(i) for i in range(9)]),
             C.INVALID_ARGUMENT, "agents"),
            ("empty id", "synth", [{"": (1.0, 2.0)}], C.INVALID_ARGUMENT, "agents[0].id"),
            ("ids equal once str()ed", "synth", [{1: (1.0, 2.0), "1": (3.0, 4.0)}],
             C.INVALID_ARGUMENT, "agents[1].id"),
            ("no ready version", "broken", self.steps(1), C.UNAVAILABLE, None),
        ]
        for what, scene, steps, code, field in cases:
            with self.subTest(what):
                e = self.assertRefused(lambda: list(ENV.client.stream(scene, steps)), code,
                                       field, agent_id=step_agent_id(field, steps))
                self.assertEqual(e.method, "PredictStream")

    def test_a_step_that_cannot_be_sent_is_raised_after_the_answers_before_it(self):
        steps = self.steps(3) + [{"a": (1.0, 2.0, 3.0)}]
        answered = []
        with self.assertRaises(ValueError) as caught:
            for o in ENV.client.stream("synth", steps):
                answered.append(o.step)
        self.assertEqual(answered, [0, 1, 2])
        self.assertIn("steps[3]", str(caught.exception))


def step_agent_id(field, steps):
    """The agent id a stream error about agents[i] of the first step names."""
    m = re.match(r"agents\[(\d+)\]", field or "")
    return [str(k) for k in steps[0]][int(m.group(1))] if m else None


class AdminTest(ServerTestCase):
    def test_upload_scene_with_labels_then_predict_on_it(self):
        h, w = 72, 96
        labels = np.full((h, w), 128, np.uint8)
        labels[:, : w // 2] = 255
        labels[h // 3:h // 2, w // 3:w // 2] = 0
        path = os.path.join(ENV.tmp, "lobby.png")
        with open(path, "wb") as f:
            f.write(png(scene_image(h, w)))
        homography = np.diag([0.1, 0.1, 1.0])
        r = ENV.client.upload_scene("lobby", path, homography=homography, labels=png(labels))
        self.assertEqual((r.scene, r.map_version, r.weights_version, r.height, r.width),
                         ("lobby", 1, 1, h, w))
        p = ENV.client.predict("lobby", {k: v * 0.1 for k, v in walk().items()},
                               units="meters", seed=1)
        self.assertEqual((p.map_version, p.weights_version, p.units), (1, 1, "meters"))
        scenes = {s.name: s for s in ENV.client.scenes()}
        self.assertEqual((scenes["lobby"].height, scenes["lobby"].width), (h, w))
        self.assertTrue(scenes["lobby"].has_homography)
        self.assertEqual(scenes["lobby"].state, "SERVING")

    def test_upload_with_polygons_and_an_image_larger_than_a_chunk(self):
        h, w = 400, 500
        noise = np.random.default_rng(3).integers(0, 255, (h, w, 3), dtype=np.uint8)
        image = png(noise)
        self.assertGreater(len(image), 3 * dcm_client.UPLOAD_CHUNK_BYTES)
        polygons = {"image_size": [w, h],
                    "walkable": {"positive": [[[0, 0], [200, 0], [200, 300], [0, 300]]]}}
        r = ENV.client.upload_scene("plaza", image, scale=8.0, polygons=polygons)
        self.assertEqual((r.height, r.width), (h, w))
        r = ENV.client.upload_scene("plaza", image, scale=8.0,
                                    polygons=json.dumps(polygons).encode())
        self.assertEqual(r.map_version, 2)

    def test_bad_uploads_are_invalid_argument_naming_the_field(self):
        image = png(scene_image(48, 64))
        cases = [
            ("bad name", dict(scene="Bad Name!", image=image, scale=5.0), "header.scene"),
            ("empty name", dict(scene="", image=image, scale=5.0), "header.scene"),
            ("6 homography numbers", dict(scene="x", image=image, homography=np.ones((2, 3))),
             "header.world_from_pixel"),
            ("singular homography", dict(scene="x", image=image, homography=np.zeros((3, 3))),
             "world_from_pixel"),
            ("no image", dict(scene="x", image=b"", scale=5.0), "header.image_bytes"),
            ("not an image", dict(scene="x", image=b"not an image at all", scale=5.0), "image"),
            ("too small", dict(scene="x", image=png(scene_image(8, 8)), scale=5.0), "image"),
            ("neither scale nor homography", dict(scene="x", image=image), "scale"),
            ("negative scale", dict(scene="x", image=image, scale=-1.0), "scale"),
            ("labels of another size",
             dict(scene="x", image=image, scale=5.0, labels=png(np.zeros((10, 10), np.uint8))),
             "labels"),
            ("RGB labels", dict(scene="x", image=image, scale=5.0,
                                labels=png(scene_image(48, 64))), "labels"),
            ("polygons not JSON", dict(scene="x", image=image, scale=5.0, polygons=b"{"),
             "labels"),
        ]
        for what, kwargs, field in cases:
            with self.subTest(what):
                self.assertRefused(lambda: ENV.client.upload_scene(**kwargs),
                                   C.INVALID_ARGUMENT, field)
        self.assertNotIn("x", [s.name for s in ENV.client.scenes()])

    def test_versions(self):
        v = ENV.client.versions()
        self.assertEqual([(x.version, x.loaded, x.serving) for x in v.weights], [(1, True, True)])
        self.assertEqual(v.maps, ())
        v = ENV.client.versions("synth")
        self.assertEqual([(m.version, m.weights_version, m.loaded, m.serving) for m in v.maps],
                         [(1, 1, True, True)])
        broken = ENV.client.versions("broken").maps
        self.assertEqual([(m.version, m.loaded) for m in broken], [(1, False)])
        self.assertTrue(broken[0].error)
        self.assertRefused(lambda: ENV.client.versions("nowhere"), C.NOT_FOUND, "scene")

    def test_scenes(self):
        scenes = {s.name: s for s in ENV.client.scenes()}
        synth = scenes["synth"]
        self.assertEqual((synth.state, synth.weights_version, synth.map_version,
                          synth.pinned_map_version, synth.height, synth.width),
                         ("SERVING", 1, 1, 0, 96, 128))
        self.assertAlmostEqual(synth.scale, SCALE)
        self.assertEqual(scenes["broken"].state, "FAILED")

    def test_pin_and_rollback(self):
        image = png(scene_image(48, 64))
        for expected in (1, 2):
            self.assertEqual(ENV.client.upload_scene("hall", image, scale=6.0).map_version,
                             expected)
        self.assertEqual(ENV.client.predict("hall", walk(1, x0=10, y0=10)).map_version, 2)
        self.assertEqual(ENV.client.predict("hall", walk(1, x0=10, y0=10),
                                            map_version=1).map_version, 1)
        rolled = ENV.client.rollback("hall")
        self.assertEqual([(s.name, s.map_version, s.pinned_map_version) for s in rolled],
                         [("hall", 1, 1)])
        self.assertEqual(ENV.client.predict("hall", walk(1, x0=10, y0=10)).map_version, 1)
        self.assertRefused(lambda: ENV.client.rollback("hall"), C.FAILED_PRECONDITION)
        s = ENV.client.pin("hall", 0)
        self.assertEqual((s.map_version, s.pinned_map_version), (2, 0))
        s = ENV.client.pin("hall", 1)
        self.assertEqual((s.map_version, s.pinned_map_version), (1, 1))
        self.assertEqual(ENV.client.pin("hall", 0).map_version, 2)
        self.assertRefused(lambda: ENV.client.pin("hall", 7), C.NOT_FOUND)
        self.assertRefused(lambda: ENV.client.pin("hall", -1), C.INVALID_ARGUMENT, "map_version")
        self.assertRefused(lambda: ENV.client.pin("", 1), C.INVALID_ARGUMENT, "scene")
        self.assertRefused(lambda: ENV.client.pin("nowhere", 1), C.NOT_FOUND)
        self.assertRefused(lambda: ENV.client.rollback("nowhere"), C.NOT_FOUND)

    def test_admin_calls_need_the_token_and_predictions_do_not(self):
        for token, code in ((None, C.UNAUTHENTICATED), ("wrong", C.PERMISSION_DENIED)):
            with Client(ENV.main.address, token=token) as c:
                for what, call in [("scenes", c.scenes), ("versions", c.versions),
                                   ("reload", c.reload), ("rollback", c.rollback),
                                   ("pin", lambda: c.pin("synth", 0)),
                                   ("upload", lambda: c.upload_scene(
                                       "tokenless", png(scene_image(48, 64)), scale=5.0))]:
                    with self.subTest(token=token, call=what):
                        self.assertRefused(call, code, "authorization")
                self.assertEqual(c.predict("synth", walk()).map_version, 1)
                self.assertEqual(c.health(), "SERVING")
                self.assertTrue(c.status().serving)

    def test_reload_reports_nothing_new(self):
        r = ENV.client.reload()
        self.assertEqual((r.loaded, r.failed), ((), ()))


class HealthTest(ServerTestCase):
    def test_check(self):
        self.assertEqual(ENV.client.health(), "SERVING")
        self.assertEqual(ENV.client.health("synth"), "SERVING")
        self.assertEqual(ENV.client.health("broken"), "NOT_SERVING")
        e = self.assertRefused(lambda: ENV.client.health("nowhere"), C.NOT_FOUND, ANY_FIELD)
        self.assertIn("scene/nowhere", e.message)

    def test_watch_sees_an_uploaded_scene_turn_serving(self):
        watch = ENV.client.watch_health("watched", timeout=60)
        self.assertEqual(next(watch), "SERVICE_UNKNOWN")
        ENV.client.upload_scene("watched", png(scene_image(48, 64)), scale=5.0)
        seen = []
        for status in watch:  # bounded by the watch's deadline
            seen.append(status)
            if status == "SERVING":
                break
        watch.close()
        self.assertEqual(seen[-1], "SERVING", seen)


class StatusTest(ServerTestCase):
    def test_status_describes_the_server(self):
        ENV.client.predict("synth", walk())
        s = ENV.client.status()
        self.assertTrue(s.serving)
        self.assertTrue(s.server_version.startswith("dcm-server"), s.server_version)
        self.assertEqual((s.obs_len, s.pred_len), (10, 8))
        self.assertTrue(s.store_root)
        scenes = {x.name: x for x in s.scenes}
        self.assertEqual((scenes["synth"].state, scenes["synth"].map_version), ("SERVING", 1))
        self.assertEqual(scenes["broken"].state, "FAILED")
        self.assertEqual([(w.version, w.serving) for w in s.weights_versions], [(1, True)])
        self.assertGreaterEqual(s.reloads_ok, 2)  # weights v1, maps/synth v1
        self.assertGreaterEqual(s.reloads_failed, 1)  # maps/broken v1
        self.assertTrue(s.last_reload_error)
        self.assertGreaterEqual(s.requests_by_code.get("OK", 0), 1)
        self.assertGreater(s.resident_bytes, 0)
        self.assertGreater(s.uptime_seconds, 0)


class TlsFallbackQueueTest(ServerTestCase):
    """The other server: mTLS, --fallback, --max-queue 1, 2 s batching delay."""

    def four(self):
        return walk(4, x0=10.0, y0=10.0)  # = --max-batch-agents: computed at once

    def test_mtls_predict_and_health(self):
        p = ENV.other_client.predict("synth", self.four(), seed=6)
        self.assertEqual(p.trajectories.shape, (4, 1, ENV.pred_len, 2))
        self.assertGreaterEqual(p.map_version, 1)
        self.assertEqual(ENV.other_client.health("synth"), "SERVING")

    def test_plaintext_and_certificate_less_clients_are_refused(self):
        for what, tls in [("plaintext", False),
                          ("no client certificate",
                           Tls(root_ca=ENV.cert("server.crt"), server_name="localhost")),
                          ("untrusted server", Tls(root_ca=ENV.cert("client.crt"),
                                                   cert=ENV.cert("client.crt"),
                                                   key=ENV.cert("client.key"),
                                                   server_name="localhost"))]:
            with self.subTest(what), Client(ENV.other.address, tls=tls, retries=0,
                                            timeout=5) as c:
                self.assertRefused(c.health, C.UNAVAILABLE)

    def test_pem_bytes_work_like_paths(self):
        def read(name):
            with open(ENV.cert(name), "rb") as f:
                return f.read()
        tls = Tls(root_ca=read("server.crt"), cert=read("client.crt"), key=read("client.key"),
                  server_name="localhost")
        with Client(ENV.other.address, tls=tls) as c:
            self.assertEqual(c.health(), "SERVING")

    def test_unknown_scene_gets_the_fallback(self):
        tracks = walk(2)
        p = ENV.other_client.predict("atlantis", tracks, samples=2)
        self.assertEqual((p.fallback, p.predictor, p.weights_version, p.map_version),
                         (True, "constant-velocity", 0, 0))
        self.assertEqual(p.trajectories.shape, (2, 2, ENV.pred_len, 2))
        steps = np.arange(1, ENV.pred_len + 1)[:, None]
        for i, track in enumerate(tracks.values()):
            expected = track[-1] + steps * (track[-1] - track[-2])
            np.testing.assert_allclose(p.trajectories[i, 0], expected, atol=1e-9)

    def test_upload_of_a_scene_this_server_does_not_serve_is_failed_precondition(self):
        self.assertRefused(lambda: ENV.other_client.upload_scene(
            "elsewhere", png(scene_image(48, 64)), scale=5.0), C.FAILED_PRECONDITION)

    def test_full_queue_is_resource_exhausted_and_expired_windows_are_dropped(self):
        # Also the client's DEADLINE_EXCEEDED: here the answer cannot beat the
        # deadline (a 2 s batching wait), where a 1 us deadline on a fast
        # server raced gRPC's millisecond timers and sometimes got the answer.
        before = self.dropped()
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            # One agent waits up to the 2 s delay for a batch of 4 and holds
            # the only queue slot; its 0.5 s deadline passes while it waits.
            waiting = pool.submit(ENV.other_client.predict, "synth", walk(1), timeout=0.5)
            self.wait_for(lambda: self.metric("dcm_queue_depth") == 1 or waiting.done())
            self.assertFalse(waiting.done(), "the first request was not queued")
            e = self.assertRefused(lambda: ENV.other_client.predict("synth", walk(1)),
                                   C.RESOURCE_EXHAUSTED)
            self.assertIn("queue", e.message)
            with self.assertRaises(DcmError) as caught:
                waiting.result()
            self.assertEqual(caught.exception.code, C.DEADLINE_EXCEEDED)
        # The server drops it without computing it when the batch is taken.
        self.wait_for(lambda: self.dropped() == before + 1)
        self.wait_for(lambda: self.metric("dcm_queue_depth") == 0)

    def test_reload_loads_new_versions_and_reports_refused_ones(self):
        republish(ARGS.bin_dir, ENV.other_store, os.path.join(ENV.tmp, "model"))
        # A version copied by hand: its manifest names version 1, so it is refused.
        maps = os.path.join(ENV.other_store, "maps", "synth")
        shutil.copytree(os.path.join(maps, "1"), os.path.join(maps, "9"))
        r = ENV.other_client.reload()
        self.assertEqual((sorted(r.loaded), r.failed),
                         (["maps/synth/2", "weights/2"], ("maps/synth/9",)))
        p = ENV.other_client.predict("synth", self.four())
        self.assertEqual((p.weights_version, p.map_version), (2, 2))
        refused = {m.version: m for m in ENV.other_client.versions("synth").maps}[9]
        self.assertFalse(refused.loaded)
        self.assertIn("version 1", refused.error)
        self.assertIn("version 1", ENV.other_client.status().last_reload_error)
        rolled = ENV.other_client.rollback()  # every scene
        self.assertEqual([(s.name, s.weights_version, s.map_version) for s in rolled],
                         [("synth", 1, 1)])
        self.assertEqual(ENV.other_client.predict("synth", self.four()).map_version, 1)
        self.assertEqual(ENV.other_client.pin("synth", 0).map_version, 2)
        self.assertEqual(ENV.other_client.reload(), dcm_client.ReloadResult((), ()))

    def metric(self, name):
        for line in ENV.other.metrics().splitlines():
            if line.startswith(name + " ") or line.startswith(name + "{"):
                return float(line.rsplit(" ", 1)[1])
        self.fail("%s not in /metrics (%s)" % (name, sorted(metric_names(ENV.other.metrics()))))

    def dropped(self):
        return self.metric("dcm_dropped_expired_total")

    def wait_for(self, condition, timeout=20):
        deadline = time.monotonic() + timeout
        while not condition():  # polls a condition, bounded
            self.assertLess(time.monotonic(), deadline, "condition not met in %s s" % timeout)
            time.sleep(0.01)


class RetryTest(unittest.TestCase):
    """Retries on UNAVAILABLE against an in-process gRPC server that fails on purpose."""

    def serve(self, failures, code):
        from dcm_client._proto.dcm.v1 import dcm_pb2
        calls = []

        def get_status(request, context):
            calls.append(1)
            if len(calls) <= failures:
                context.abort(code, "fake: failing on purpose")
            return dcm_pb2.GetStatusResponse(server_version="fake", obs_len=10)

        handler = grpc.method_handlers_generic_handler("dcm.v1.PredictionService", {
            "GetStatus": grpc.unary_unary_rpc_method_handler(
                get_status, request_deserializer=dcm_pb2.GetStatusRequest.FromString,
                response_serializer=dcm_pb2.GetStatusResponse.SerializeToString)})
        server = grpc.server(concurrent.futures.ThreadPoolExecutor(2))
        server.add_generic_rpc_handlers((handler,))
        port = server.add_insecure_port("127.0.0.1:0")
        server.start()
        self.addCleanup(server.stop, None)
        return "127.0.0.1:%d" % port, calls

    def test_unavailable_is_retried_within_the_budget(self):
        address, calls = self.serve(2, C.UNAVAILABLE)
        with Client(address, retries=2) as c:
            self.assertEqual(c.status().server_version, "fake")
        self.assertEqual(len(calls), 3)

    def test_no_retries_and_other_codes_are_raised_at_once(self):
        address, calls = self.serve(1, C.UNAVAILABLE)
        with Client(address, retries=0) as c:
            with self.assertRaises(DcmError) as caught:
                c.status()
        self.assertEqual((caught.exception.code, caught.exception.message),
                         (C.UNAVAILABLE, "fake: failing on purpose"))
        address, calls = self.serve(1, C.INVALID_ARGUMENT)
        with Client(address, retries=3) as c:
            with self.assertRaises(DcmError):
                c.status()
        self.assertEqual(len(calls), 1)

    def test_nothing_listening_is_unavailable(self):
        with Client("127.0.0.1:1", retries=1, timeout=5) as c:
            with self.assertRaises(DcmError) as caught:
                c.health()
        self.assertEqual((caught.exception.code, caught.exception.field), (C.UNAVAILABLE, None))


class DcmErrorTest(unittest.TestCase):
    def test_field_is_the_prefix_the_server_names(self):
        for message, field, detail in [
                ("agents[1].observed: expected 10 points, got 3", "agents[1].observed",
                 "expected 10 points, got 3"),
                ("agents[0].observed[4]: coordinates must be finite, got (nan, 1)",
                 "agents[0].observed[4]", "coordinates must be finite, got (nan, 1)"),
                ("header.world_from_pixel: expected 9 numbers", "header.world_from_pixel",
                 "expected 9 numbers"),
                ("chunks[3].image: more bytes than header.image_bytes = 5", "chunks[3].image",
                 "more bytes than header.image_bytes = 5"),
                ("num_samples: 21 is out of range 1..20 (0 means 1)", "num_samples",
                 "21 is out of range 1..20 (0 means 1)"),
                ("unknown scene 'atlantis'", None, "unknown scene 'atlantis'"),
                ("scene 'x' map v9 is not loaded; loaded: v1", None,
                 "scene 'x' map v9 is not loaded; loaded: v1"),
                ("server is starting: the first store scan is not done", None,
                 "server is starting: the first store scan is not done"),
                ("prediction queue full (1 windows waiting); retry later", None,
                 "prediction queue full (1 windows waiting); retry later"),
                ("failed to connect to all addresses; last error: UNKNOWN: ipv4:127.0.0.1:1",
                 None, "failed to connect to all addresses; last error: UNKNOWN: ipv4:127.0.0.1:1"),
                ("", None, "")]:
            with self.subTest(message):
                e = DcmError(C.INVALID_ARGUMENT, message, "Predict")
                self.assertEqual((e.field, e.detail, e.message, e.code_name),
                                 (field, detail, message, "INVALID_ARGUMENT"))
                self.assertEqual(str(e), "Predict: INVALID_ARGUMENT: " + message)

    def test_pickles(self):
        import pickle
        e = pickle.loads(pickle.dumps(DcmError(C.NOT_FOUND, "scene: 'x' is not served", "M", "a")))
        self.assertEqual((e.code, e.field, e.method, e.agent_id), (C.NOT_FOUND, "scene", "M", "a"))


class ReadmeExampleTest(unittest.TestCase):
    def test_the_readme_example_plots_samples_over_the_scene_image(self):
        """Runs the example of client/python/README.md as written, on an uploaded scene."""
        with open(os.path.join(ARGS.source_dir, "client", "python", "README.md")) as f:
            readme = f.read()
        code = re.search(r"<!-- example -->\s*```python\n(.*?)```", readme, re.S).group(1)
        lines = [l for l in code.splitlines() if l.strip()]
        self.assertLessEqual(len(lines), 10, code)
        self.assertIn('"127.0.0.1:50051"', code)
        self.assertIn('"zara1"', code)
        # The example's scene, named zara1, uploaded with zara1's image size.
        work = os.path.join(ENV.tmp, "readme")
        os.mkdir(work)
        with open(os.path.join(work, "zara1.png"), "wb") as f:
            f.write(png(scene_image(576, 720)))
        ENV.client.upload_scene("zara1", os.path.join(work, "zara1.png"),
                                homography=np.diag([0.025, 0.025, 1.0]))
        script = os.path.join(work, "example.py")
        with open(script, "w") as f:
            f.write(code.replace('"127.0.0.1:50051"', '"%s"' % ENV.main.address))
        r = run([sys.executable, script], cwd=work, env=dict(os.environ, MPLBACKEND="Agg"))
        self.assertEqual(r.returncode, 0, r.stderr)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        img = plt.imread(os.path.join(work, "prediction.png"))[..., :3]
        # The observed track in blue and the samples in green over the grey image.
        self.assertGreater(((img[..., 2] - img[..., 0]) > 0.5).sum(), 20)
        self.assertGreater(((img[..., 1] - img[..., 0]) > 0.1).sum(), 20)
        self.assertGreater((np.abs(img - 200 / 255) < 0.02).all(axis=2).sum(), img.size // 12)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin-dir", required=True)
    parser.add_argument("--source-dir", required=True)
    ARGS, rest = parser.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)
