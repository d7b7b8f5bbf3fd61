#!/usr/bin/python3
"""Checks of the Grafana dashboard (deploy/grafana/dcm.json) and its
provisioning for the compose setup, without Grafana or Docker (issue #18).

Run by ctest (tests/CMakeLists.txt, deploy.GrafanaTest):
  /usr/bin/python3 tests/deploy/grafana_test.py SOURCE_DIR BUILD_DIR [TestCase...]

* the JSON parses, every panel queries the provisioned Prometheus datasource,
  and the dashboard covers what issue #18 asks for;
* every metric its PromQL names is one a live dcm-server exports (its
  /metrics after one prediction; skipped while dcm-server is not built);
* `promtool check rules` accepts every expression, written as recording
  rules into a temporary file (Grafana's $variables replaced by values);
* compose mounts the provisioning and the dashboard where the provisioning
  files say, and the datasource points at compose's Prometheus.
"""
import json
import os
import re
import subprocess
import sys
import tempfile
import unittest

import yaml

SRC = BUILD = ""

# Grafana's variables, as values PromQL (and so promtool) accepts.
GRAFANA_VARIABLES = {"$__rate_interval": "1m", "$__interval": "1m", "$__range": "1h",
                     "$scene": ".*"}

# PromQL words that are not metric names (functions, aggregations, keywords).
PROMQL_FUNCTIONS = {
    "abs", "absent", "absent_over_time", "avg_over_time", "ceil", "changes", "clamp",
    "clamp_max", "clamp_min", "count_over_time", "day_of_month", "day_of_week", "delta",
    "deriv", "exp", "floor", "histogram_quantile", "holt_winters", "hour", "idelta",
    "increase", "irate", "label_join", "label_replace", "last_over_time", "ln", "log10",
    "log2", "max_over_time", "min_over_time", "minute", "month", "predict_linear",
    "quantile_over_time", "rate", "resets", "round", "scalar", "sgn", "sort", "sort_desc",
    "sqrt", "stddev_over_time", "stdvar_over_time", "sum_over_time", "time", "timestamp",
    "vector", "year",
    # aggregations
    "avg", "bottomk", "count", "count_values", "group", "max", "min", "quantile", "stddev",
    "stdvar", "sum", "topk"}
PROMQL_KEYWORDS = {"by", "without", "on", "ignoring", "group_left", "group_right", "bool",
                   "and", "or", "unless", "offset", "inf", "nan"}


def path(*parts):
    return os.path.join(SRC, "deploy", *parts)


def load_dashboard():
    with open(path("grafana", "dcm.json")) as f:
        return json.load(f)


def panels(dashboard):
    """Every panel, rows' nested panels included."""
    out = []
    for p in dashboard["panels"]:
        out.append(p)
        out += p.get("panels", [])
    return out


def expressions(dashboard):
    """(where, PromQL) of every panel target."""
    found = []
    for p in panels(dashboard):
        for t in p.get("targets", []):
            found.append(("panel %r %s" % (p["title"], t.get("refId")), t["expr"]))
    return found


def variable_metrics(dashboard):
    """(variable, metric selector) of every label_values(SELECTOR, label) query variable."""
    found = []
    for v in dashboard.get("templating", {}).get("list", []):
        if v.get("type") != "query":
            continue
        query = v["query"]["query"] if isinstance(v["query"], dict) else v["query"]
        m = re.fullmatch(r"label_values\((.*),\s*\w+\)", query.strip())
        if m is None:
            raise AssertionError("variable %s: expected label_values(selector, label), got %r"
                                 % (v["name"], query))
        found.append((v["name"], m.group(1)))
    return found


def substitute(expr):
    for name in sorted(GRAFANA_VARIABLES, key=len, reverse=True):
        expr = expr.replace(name, GRAFANA_VARIABLES[name])
    if "$" in expr:
        raise AssertionError("unknown Grafana variable in %r" % expr)
    return expr


def metric_names_in(expr):
    """The metric names a PromQL expression selects.

    Strips strings, label matchers, ranges, durations, numbers and the label
    lists of by/without/on/ignoring/group_*; what is left that is not a
    function, aggregation or keyword is a metric name. AssertionError for a
    call of an unknown function (a typo would otherwise hide there).
    """
    e = re.sub(r'"(?:[^"\\]|\\.)*"', '""', expr)
    e = re.sub(r"\{[^}]*\}", " ", e)
    e = re.sub(r"\[[^\]]*\]", " ", e)
    e = re.sub(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", " ", e)
    e = re.sub(r"\boffset\s+\w+", " ", e)
    e = re.sub(r"(?<![\w.])\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", " ", e)
    names = set()
    for m in re.finditer(r"[A-Za-z_:][A-Za-z0-9_:]*", e):
        word = m.group(0)
        if word in PROMQL_KEYWORDS:
            continue
        if e[m.end():].lstrip().startswith("("):
            if word not in PROMQL_FUNCTIONS:
                raise AssertionError("unknown PromQL function %r in %r" % (word, expr))
            continue
        names.add(word)
    return names


def promtool_check(exprs):
    """Runs `promtool check rules` on recording rules of `exprs`; returns (exit code, output)."""
    rules = {"groups": [{"name": "dcm_dashboard", "rules": [
        {"record": "dcm_dashboard:expr_%d" % i, "expr": substitute(e)}
        for i, e in enumerate(exprs)]}]}
    with tempfile.NamedTemporaryFile("w", suffix=".yml") as f:
        yaml.safe_dump(rules, f)
        f.flush()
        r = subprocess.run(["promtool", "check", "rules", f.name], capture_output=True,
                           text=True, timeout=120)
    return r.returncode, r.stdout + r.stderr


class DashboardTest(unittest.TestCase):
    def test_parses_and_every_panel_queries_the_provisioned_datasource(self):
        d = load_dashboard()
        self.assertEqual(d["uid"], "dcm-server")
        with open(path("grafana", "provisioning", "datasources", "prometheus.yml")) as f:
            sources = yaml.safe_load(f)["datasources"]
        self.assertEqual([(s["type"], s["uid"]) for s in sources], [("prometheus", "dcm-prometheus")])
        uid = sources[0]["uid"]
        ids = [p["id"] for p in panels(d)]
        self.assertEqual(len(ids), len(set(ids)), "panel ids repeat")
        graphs = [p for p in panels(d) if p["type"] != "row"]
        self.assertGreaterEqual(len(graphs), 10)
        for p in graphs:
            with self.subTest(panel=p["title"]):
                self.assertEqual(p["datasource"]["uid"], uid)
                self.assertTrue(p["targets"])
                for t in p["targets"]:
                    self.assertEqual(t["datasource"]["uid"], uid)
                    self.assertTrue(t["expr"].strip())
                g = p["gridPos"]
                self.assertLessEqual(g["x"] + g["w"], 24)
        for v in d["templating"]["list"]:
            self.assertEqual(v["datasource"]["uid"], uid)

    def test_covers_what_an_operator_watches(self):
        d = load_dashboard()
        exprs = [e for _, e in expressions(d)]
        used = set().union(*(metric_names_in(e) for e in exprs))
        for metric in ("dcm_requests_total", "dcm_stage_seconds_bucket", "dcm_batch_agents_bucket",
                       "dcm_queue_depth", "dcm_reloads_total", "dcm_resident_bytes",
                       "dcm_stage_seconds_count", "dcm_scenes_serving"):
            self.assertIn(metric, used)
        joined = "\n".join(exprs)
        for needle in ("sum by (code)", "histogram_quantile(0.5, sum by (scene, le)",
                       "histogram_quantile(0.99, sum by (scene, le)",
                       'result="failed"', "by (scene, weights_version, map_version)"):
            self.assertIn(needle, joined)

    def test_promtool_accepts_every_expression_as_a_recording_rule(self):
        d = load_dashboard()
        exprs = [e for _, e in expressions(d)] + [s for _, s in variable_metrics(d)]
        code, out = promtool_check(exprs)
        self.assertEqual(code, 0, out)
        self.assertIn("%d rules found" % len(exprs), out)

    def test_promtool_check_fails_on_a_broken_expression(self):
        code, out = promtool_check(['sum by (code (rate(dcm_requests_total[1m]))'])
        self.assertNotEqual(code, 0, out)

    def test_metric_name_extraction(self):
        self.assertEqual(metric_names_in(
            'histogram_quantile(0.99, sum by (scene, le) (rate(dcm_stage_seconds_bucket'
            '{stage="total", scene=~"a|b"}[5m]))) / clamp_min(sum(rate(dcm_x_total[1m])), 1e-9)'),
            {"dcm_stage_seconds_bucket", "dcm_x_total"})
        self.assertEqual(metric_names_in("dcm_queue_depth offset 5m > bool 2"), {"dcm_queue_depth"})
        with self.assertRaises(AssertionError):
            metric_names_in("sum(rat(dcm_requests_total[1m]))")

    def test_every_metric_is_one_a_live_server_exports(self):
        bin_dir = os.path.join(BUILD, "bin")
        needed = ("dcm-server", "dcm", "dcm-test-publish")
        if not all(os.access(os.path.join(bin_dir, b), os.X_OK) for b in needed):
            self.skipTest("%s not built in %s" % (", ".join(needed), bin_dir))
        sys.dont_write_bytecode = True  # no __pycache__ in the source tree
        sys.path.insert(0, os.path.join(SRC, "tests", "testing"))
        from dcm_server import DcmServer, metric_names, publish_tiny_model
        d = load_dashboard()
        wanted = {}
        for where, expr in expressions(d) + variable_metrics(d):
            for name in metric_names_in(expr):
                wanted.setdefault(name, where)
        with tempfile.TemporaryDirectory(prefix="dcm_grafana_test_") as tmp:
            store = publish_tiny_model(bin_dir, tmp)
            with DcmServer(bin_dir, store, tmp) as server:
                # One prediction, so the per-request families have series.
                tracks = os.path.join(tmp, "tracks.csv")
                with open(tracks, "w") as f:
                    f.writelines("a,%d,%d\n" % (20 + 3 * t, 30 + 2 * t) for t in range(10))
                r = subprocess.run([os.path.join(bin_dir, "dcm"), "--address", server.address,
                                    "predict", "--scene", "synth", "--tracks", tracks],
                                   capture_output=True, text=True, timeout=60)
                self.assertEqual(r.returncode, 0, r.stderr)
                exported = metric_names(server.metrics())
        self.assertIn("dcm_requests_total", exported)
        missing = {name: where for name, where in wanted.items() if name not in exported}
        self.assertEqual(missing, {}, "metrics the dashboard names that dcm-server does not "
                         "export (exported: %s)" % sorted(exported))


class ComposeProvisioningTest(unittest.TestCase):
    def test_compose_mounts_the_provisioning_and_the_dashboard_where_they_are_read(self):
        with open(path("compose", "docker-compose.yml")) as f:
            compose = yaml.safe_load(f)
        grafana = compose["services"]["grafana"]
        mounts = {}
        for v in grafana["volumes"]:
            source, target = v.split(":")[:2]
            mounts[target] = source
        compose_dir = path("compose")
        provisioning = os.path.normpath(os.path.join(compose_dir, mounts["/etc/grafana/provisioning"]))
        self.assertEqual(provisioning, path("grafana", "provisioning"))
        with open(os.path.join(provisioning, "dashboards", "dcm.yml")) as f:
            providers = yaml.safe_load(f)["providers"]
        self.assertEqual(len(providers), 1)
        dashboards_dir = providers[0]["options"]["path"]
        mounted = [(t, s) for t, s in mounts.items() if os.path.dirname(t) == dashboards_dir]
        self.assertEqual(len(mounted), 1, mounts)
        self.assertEqual(os.path.normpath(os.path.join(compose_dir, mounted[0][1])),
                         path("grafana", "dcm.json"))
        with open(os.path.join(provisioning, "datasources", "prometheus.yml")) as f:
            url = yaml.safe_load(f)["datasources"][0]["url"]
        self.assertIn("prometheus", compose["services"])
        prometheus_port = compose["services"]["prometheus"]["ports"][0].rsplit(":", 1)[1]
        self.assertEqual(url, "http://prometheus:%s" % prometheus_port)
        self.assertIn("grafana", compose["volumes"])
        self.assertTrue(all(p.startswith("127.0.0.1:") for p in grafana["ports"]))


if __name__ == "__main__":
    SRC, BUILD = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    unittest.main(argv=[sys.argv[0], "-v", *sys.argv[3:]])
