"""scripts/serve-windows --table-only on hand-made dcm-bench serve files.

    python3 serve_windows_test.py PROJECT_SOURCE_DIR
"""
import os
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(sys.argv.pop(1) if len(sys.argv) > 1 else ".", "scripts", "serve-windows")

HEADER = "| batching | placement | agents | req/s | p50 ms | p90 | p99 | p99.9 | errors |\n"


def latency(placement, agents, p50, p99):
    return "| on | %s | %d | 50 | %s | 0 | %s | 0 | 0 | x |\n" % (placement, agents, p50, p99)


def throughput(rate, p99, errors):
    return "| on | pinned | 10 | %d | 19990 | 1999 | 1.0 | %s | 20.0 | %s | x |\n" % (
        rate, p99, errors)


class ServeWindowsTableTest(unittest.TestCase):
    def write(self, d, w, when, fast):
        with open(os.path.join(d, "w%d.time" % w), "w") as f:
            f.write(when + "\n")
        files = {
            "plain": [latency("pinned", 1, "0.5" if fast else "0.7", "2.0"),
                      latency("pinned", 10, "0.9" if fast else "1.2", "2.5" if fast else "4.0")],
            "spin": [latency("pinned", 1, "0.45", "2.0"), latency("pinned", 10, "0.8", "2.4")],
            "s20": [latency("pinned", 10, "1.4", "3.0")],
            "thr": [latency("shared", 10, "0.9", "3.0"), latency("pinned", 10, "0.9", "3.0"),
                    throughput(20000, "8.0" if fast else "16.0",
                               "0" if fast else "RESOURCE_EXHAUSTED 3")],
        }
        for name, lines in files.items():
            with open(os.path.join(d, "w%d-%s.md" % (w, name)), "w") as f:
                f.write("# dcm-bench serve\n\n" + HEADER + "|---|\n" + "".join(lines))

    def table(self, d):
        r = subprocess.run([sys.executable, SCRIPT, "--table-only", "--out", d],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        return {line.split("|")[1].strip(): [c.strip() for c in line.strip().strip("|").split("|")[1:]]
                for line in r.stdout.splitlines() if line.startswith("| ")}

    def test_medians_and_windows_meeting_each_target(self):
        with tempfile.TemporaryDirectory() as d:
            self.write(d, 1, "10:00:00", fast=True)
            self.write(d, 2, "10:05:00", fast=False)
            self.write(d, 3, "10:10:00", fast=True)
            t = self.table(d)
            self.assertEqual(t["10:05:00"][0], "1.2")
            # Columns: 10 agents p50, p99, 1 agent p50, ..., 20,000/s p99, errors.
            self.assertEqual(t["median"][0], "0.900")
            self.assertEqual(t["median"][8], "8.000")
            self.assertEqual(t["windows meeting"][0], "2 / 3")   # 1.2 > 1.0
            self.assertEqual(t["windows meeting"][1], "2 / 3")   # 4.0 > 3.0
            self.assertEqual(t["windows meeting"][2], "2 / 3")   # 0.7 > 0.6
            self.assertEqual(t["windows meeting"][3], "3 / 3")   # spin
            self.assertEqual(t["windows meeting"][8], "2 / 3")   # 16 > 15
            self.assertEqual(t["windows meeting"][9], "2 / 3")   # errors in window 2
            self.assertEqual(t["target"][0], "1.0")

    def test_an_incomplete_window_is_left_out_and_none_is_an_error(self):
        with tempfile.TemporaryDirectory() as d:
            self.write(d, 1, "10:00:00", fast=True)
            os.remove(os.path.join(d, "w1-s20.md"))
            r = subprocess.run([sys.executable, SCRIPT, "--table-only", "--out", d],
                               capture_output=True, text=True)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("no complete window", r.stderr)


if __name__ == "__main__":
    unittest.main()
