"""dcm-server as a child process on 127.0.0.1 for the Python end-to-end tests
(the Python client package's and the Grafana dashboard's); the Python twin of
bench/server_process.h. Standard library only.

    store = publish_tiny_model(bin_dir, tmp)         # weights v1, map v1 of synth
    with DcmServer(bin_dir, store, tmp, "--admin-token", "t") as server:
        server.address, server.metrics_address        # "127.0.0.1:<port>"
        server.metrics()                              # the text of GET /metrics
"""
import os
import signal
import struct
import subprocess
import time
import urllib.request
import zlib

# A scene of 96x128 pixels at 12 pixels per metre (dcm-test-publish gives it
# the homography of pure scaling, so metre requests work).
TINY_SCENE = "synth:96x128:12"


def publish_tiny_model(bin_dir, tmp, scenes=(TINY_SCENE,), seed=1):
    """Publishes an untrained tiny model into tmp/store (dcm-test-publish); returns the store."""
    store = os.path.join(tmp, "store")
    cmd = [os.path.join(bin_dir, "dcm-test-publish"), "--store", store,
           "--model-dir", os.path.join(tmp, "model"), "--seed", str(seed)]
    for scene in scenes:
        cmd += ["--scene", scene]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise RuntimeError("dcm-test-publish failed: " + r.stderr)
    return store


def republish(bin_dir, store, model_dir):
    """Publishes model_dir into the store again: the next weights and map versions."""
    r = subprocess.run([os.path.join(bin_dir, "dcm-test-publish"), "--store", store,
                        "--republish", model_dir], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise RuntimeError("dcm-test-publish --republish failed: " + r.stderr)


class DcmServer:
    """A running dcm-server: gRPC and /metrics on free ports of 127.0.0.1.

    The constructor starts the process; wait() returns once the server has
    written its port files (its first store scan is done then) and fills
    address and metrics_address ("127.0.0.1:<port>"). A `with` block waits
    first. stop() (or leaving the `with`) sends SIGTERM and waits, then SIGKILL.
    """

    def __init__(self, bin_dir, store, log_dir, *flags, name="server", metrics=True,
                 preexec_fn=None):
        self.log_path = os.path.join(log_dir, name + ".log")
        self._port_file = os.path.join(log_dir, name + ".port")
        self._metrics_file = os.path.join(log_dir, name + ".metrics-port") if metrics else None
        self.address = self.metrics_address = None
        cmd = [os.path.join(bin_dir, "dcm-server"), "--store", store,
               "--address", "127.0.0.1:0", "--port-file", self._port_file,
               "--drain-grace", "0", "--log-level", "warn"]
        cmd += (["--metrics-address", "127.0.0.1:0", "--metrics-port-file", self._metrics_file]
                if metrics else ["--metrics-address", ""])
        cmd += list(flags)
        self._log = open(self.log_path, "w+")
        self.process = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                        preexec_fn=preexec_fn)

    def wait(self, timeout=60):
        """Waits until the server serves (RuntimeError with its log if it exits or times out)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:  # a bounded wait for the file, not a timing assertion
            if self.process.poll() is not None:
                raise RuntimeError("dcm-server exited (%s): %s" % (self.process.returncode, self.log()))
            text = _read(self._port_file)
            if text.endswith("\n"):
                self.address = "127.0.0.1:%d" % int(text)
                if self._metrics_file:
                    self.metrics_address = "127.0.0.1:%d" % int(_read(self._metrics_file))
                return self
            time.sleep(0.02)
        self.stop()
        raise RuntimeError("dcm-server did not bind within %s s: %s" % (timeout, self.log()))

    def log(self):
        """Returns what the server wrote to stdout and stderr so far."""
        with open(self.log_path) as f:
            return f.read()

    def metrics(self, timeout=10):
        """Returns the text of GET /metrics."""
        with urllib.request.urlopen("http://%s/metrics" % self.metrics_address,
                                    timeout=timeout) as r:
            return r.read().decode()

    def stop(self, grace=20):
        """SIGTERM, SIGKILL after `grace` seconds; returns the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def __enter__(self):
        return self.wait()

    def __exit__(self, *exc):
        self.stop()


def png(pixels):
    """PNG bytes of a uint8 numpy array (H, W) (grayscale) or (H, W, 3) (RGB)."""
    pixels = pixels.astype("uint8", copy=False)
    height, width = pixels.shape[:2]
    color = 0 if pixels.ndim == 2 else 2
    raw = b"".join(b"\x00" + pixels[r].tobytes() for r in range(height))

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, color, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def metric_names(text):
    """Returns the metric names that have samples in a Prometheus text exposition."""
    names = set()
    for line in text.splitlines():
        if line and not line.startswith("#"):
            names.add(line.split("{", 1)[0].split(" ", 1)[0])
    return names


def _read(path):
    try:
        with open(path) as f:
            return f.read()
    except FileNotFoundError:
        return ""


