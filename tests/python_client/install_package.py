#!/usr/bin/python3
"""Builds the dcm_client package (client/python) and installs it into a fresh
virtual environment, as a user would: the ctest fixture of
tests/python_client/dcm_client_test.py (tests/CMakeLists.txt).

  /usr/bin/python3 tests/python_client/install_package.py SOURCE_DIR OUT_DIR

1. copies client/python to OUT_DIR/src (so the checkout gets no build/ or
   egg-info),
2. `python3 -m build --no-isolation` there: an sdist, then a wheel built from
   that sdist (proving the sdist carries its protos); stubs generated from
   SOURCE_DIR/proto, offline, with Debian's setuptools / build / grpc-tools,
3. `python3 -m venv --system-site-packages OUT_DIR/venv` (new each run; no pip
   of its own: the system pip installs into it) and `pip install --no-index`
   the wheel, whose dependencies (grpcio, protobuf, numpy) the system has.

Prints the wheel's path and the seconds each step took.
"""
import glob
import os
import shutil
import subprocess
import sys
import time


def step(what, cmd, **kw):
    start = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        sys.exit("install_package: %s failed (exit %d):\n%s\n%s"
                 % (what, r.returncode, r.stdout[-4000:], r.stderr[-4000:]))
    print("%-8s %.1f s" % (what, time.monotonic() - start))
    return r


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    source, out = (os.path.abspath(a) for a in sys.argv[1:])
    package = os.path.join(source, "client", "python")
    src, dist, venv = (os.path.join(out, n) for n in ("src", "dist", "venv"))
    for d in (src, dist, venv):
        shutil.rmtree(d, ignore_errors=True)
    os.makedirs(out, exist_ok=True)
    shutil.copytree(package, src, ignore=shutil.ignore_patterns(
        "build", "dist", "*.egg-info", "__pycache__"))
    env = dict(os.environ, DCM_PROTO_DIR=os.path.join(source, "proto"))
    step("build", [sys.executable, "-m", "build", "--no-isolation", "--outdir", dist, src],
         env=env)
    wheels = glob.glob(os.path.join(dist, "dcm_client-*.whl"))
    sdists = glob.glob(os.path.join(dist, "dcm-client-*.tar.gz")) + glob.glob(
        os.path.join(dist, "dcm_client-*.tar.gz"))
    if len(wheels) != 1 or len(sdists) != 1:
        sys.exit("install_package: expected one wheel and one sdist in %s, got %s"
                 % (dist, os.listdir(dist)))
    step("venv", [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", venv])
    python = os.path.join(venv, "bin", "python")
    step("install", [python, "-m", "pip", "install", "--no-index", "--no-build-isolation",
                     "--disable-pip-version-check", "--quiet", wheels[0]])
    print("wheel    " + wheels[0])


if __name__ == "__main__":
    main()
