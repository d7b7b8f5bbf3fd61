#!/usr/bin/python3
"""ctest deploy.PodmanTest: plays deploy/k8s (single, then sharded behind the
HAProxy router) on podman with images of the already-built binaries, and
checks them with the dcm CLI and the Python client (no second compile).

  /usr/bin/python3 tests/deploy/podman_test.py SOURCE_DIR BUILD_DIR

1. deploy/tools/host-image.sh makes localhost/dcm:ci from BUILD_DIR/bin and
   localhost/dcm-router:ci from the host's haproxy (the library layer is made
   once and kept; see the script);
2. deploy/tools/deploy_check.py --model tiny kube-single kube-sharded, with
   the python of the python_client.install fixture (BUILD_DIR/python_client).

Exits 77 (ctest: skipped) with the reason when podman cannot run containers
here: not root, or podman, runc, catatonit or haproxy missing (scripts/setup
installs them), or `podman info` failing.
"""
import os
import shutil
import subprocess
import sys
import time

SKIP = 77


def skip(reason):
    print("deploy.PodmanTest skipped: " + reason, flush=True)
    sys.exit(SKIP)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, build = (os.path.abspath(a) for a in sys.argv[1:])
    deploy = os.path.join(src, "deploy")
    podman = os.path.join(deploy, "podman", "podman.sh")
    if os.geteuid() != 0:
        skip("needs root (rootless podman is not what deploy/ runs on)")
    for tool in ("podman", "/usr/sbin/runc", "catatonit", "/usr/sbin/haproxy"):
        if shutil.which(tool) is None and not os.access(tool, os.X_OK):
            skip("%s is not installed (scripts/setup installs podman, runc, catatonit, haproxy)"
                 % tool)
    info = subprocess.run([podman, "info", "--format", "{{.Host.OCIRuntime.Name}}"],
                          capture_output=True, text=True, timeout=120)
    if info.returncode != 0:
        skip("podman info fails: " + (info.stderr.strip().splitlines() or ["?"])[-1])
    python = os.path.join(build, "python_client", "venv", "bin", "python")
    if not os.access(python, os.X_OK):
        sys.exit("deploy.PodmanTest: %s is missing (the python_client.install fixture)" % python)

    start = time.monotonic()
    images = [["dcm", os.path.join(build, "bin"), "localhost/dcm:ci"],
              ["router", "localhost/dcm-router:ci"]]
    for args in images:
        r = subprocess.run(["bash", os.path.join(deploy, "tools", "host-image.sh")] + args,
                           timeout=900)
        if r.returncode != 0:
            sys.exit("deploy.PodmanTest: host-image.sh %s failed (exit %d)"
                     % (" ".join(args), r.returncode))
    print("deploy.PodmanTest: images made in %.1f s" % (time.monotonic() - start), flush=True)
    r = subprocess.run([python, os.path.join(deploy, "tools", "deploy_check.py"),
                        "--bin-dir", os.path.join(build, "bin"),
                        "--dcm-image", "localhost/dcm:ci", "--router-image", "localhost/dcm-router:ci",
                        "--model", "tiny", "kube-single", "kube-sharded"], timeout=900)
    print("deploy.PodmanTest: %.1f s in all" % (time.monotonic() - start), flush=True)
    return r.returncode


if __name__ == "__main__":
    sys.exit(main())
