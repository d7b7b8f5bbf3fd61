#!/usr/bin/env python3
"""Collects leave-one-scene-out runs into one JSON and Markdown tables.

usage: scripts/loo_table.py RUNS_DIR OUT_PREFIX

Reads RUNS_DIR/<row>/<scene>-s<seed>/results.json, each written by
`dcm-train train --protocol loo --test-scene <scene> --seed <seed> --out ...`
(its best_of models: the trained row and, with maps, <row>-zero-maps; its
single models: sample 0), and writes OUT_PREFIX.json (every figure per row,
scene and seed) and OUT_PREFIX.md: per metric (best-of-K per pedestrian and
per sequence, one random sample, sample 0, in metres) one row per model with
the five scenes and their unweighted average, mean +- standard error over
seeds where there are several (a bare mean for one seed; the average only
over seeds that have all five scenes); KDE-NLL; points off walkable ground;
what training did per run.
"""
import json, math, os, re, sys

SCENES = ["eth", "hotel", "univ", "zara1", "zara2"]
runs_dir, out = sys.argv[1], sys.argv[2]
rows = {}
for row in sorted(os.listdir(runs_dir)):
    d = os.path.join(runs_dir, row)
    if not os.path.isdir(d):
        continue
    for run in sorted(os.listdir(d)):
        m = re.fullmatch(r"(\w+)-s(\d+)", run)
        p = os.path.join(d, run, "results.json")
        if not m or not os.path.exists(p):
            continue
        scene, seed = m.group(1), int(m.group(2))
        r = json.load(open(p))
        for model in r["best_of"]["models"]:
            name = model["model"]
            if name == "cv":
                continue
            samples = model["scenes"][scene]["samples"]
            s = samples["metres"]
            single = next(x for x in r["single"]["models"] if x["model"] == name)
            e = {
                "min_per_agent": [s["min_per_agent"]["ade"], s["min_per_agent"]["fde"]],
                "min_per_window": [s["min_per_window"]["ade"], s["min_per_window"]["fde"]],
                "single_sample": [s["single_sample"]["ade"], s["single_sample"]["fde"]],
                "sample0": [single["scenes"][scene]["metres"]["ade"],
                            single["scenes"][scene]["metres"]["fde"]],
                "kde_nll": s["kde_nll"],
                "agents": samples["agents"],
                "off_walkable": [samples["off_walkable"]["predicted"], samples["off_walkable"]["truth"]],
                "epochs_run": r["training"]["epochs_run"],
                "best_epoch": r["training"]["best_epoch"],
                "train_seconds": r["training"]["seconds"],
                "time_limit_stopped": r["training"]["time_limit_stopped"],
                "source_commit": r.get("source_commit"),
            }
            rows.setdefault(name, {}).setdefault(scene, {})[seed] = e

def mean_se(v):
    n = len(v)
    m = sum(v) / n
    if n < 2:
        return m, None
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (n - 1) / n)

summary = {"rows": rows, "scenes": SCENES}
lines = []
metrics = [("min_per_agent", "best-of-20 per pedestrian"), ("min_per_window", "best-of-20 per sequence"),
           ("single_sample", "one random sample (expected)"), ("sample0", "sample 0 (the mode)")]
def fmt(vals, signed=False):
    a, sa = mean_se([v[0] for v in vals]); f, sf = mean_se([v[1] for v in vals])
    if sa is None:
        return f"{a:+.3f} / {f:+.3f}" if signed else f"{a:.3f} / {f:.3f}"
    sign = "+" if signed else ""
    return f"{a:{sign}.3f}±{sa:.3f} / {f:{sign}.3f}±{sf:.3f}"
for key, title in metrics:
    lines.append(f"### {title}, ADE / FDE (m)\n")
    lines.append("| model | seeds | " + " | ".join(SCENES) + " | average |")
    lines.append("|---|---|" + "---|" * (len(SCENES) + 1))
    for name, per in rows.items():
        cells, avg_seeds = [], None
        seeds = sorted(set().union(*[set(per.get(s, {}).keys()) for s in SCENES]))
        for s in SCENES:
            vals = [per[s][k][key] for k in sorted(per.get(s, {}))]
            cells.append(fmt(vals) if vals else "-")
        # The average over the five scenes per seed, where a seed has all five.
        full = [k for k in seeds if all(k in per.get(s, {}) for s in SCENES)]
        avg = [[sum(per[s][k][key][j] for s in SCENES) / len(SCENES) for j in (0, 1)] for k in full]
        cells.append(fmt(avg) if avg else "-")
        lines.append(f"| {name} | {','.join(map(str, seeds))} | " + " | ".join(cells) + " |")
    lines.append("")
lines.append("### The uploaded map minus the same map zeroed, ADE / FDE (m; negative = the map helps)\n")
lines.append("| model | metric | seeds | " + " | ".join(SCENES) + " |")
lines.append("|---|---|---|" + "---|" * len(SCENES))
for name, per in rows.items():
    zero = rows.get(name + "-zero-maps")
    if zero is None:
        continue
    for key, title in metrics:
        cells, seeds = [], set()
        for s in SCENES:
            common = sorted(set(per.get(s, {})) & set(zero.get(s, {})))
            seeds |= set(common)
            vals = [[per[s][k][key][j] - zero[s][k][key][j] for j in (0, 1)] for k in common]
            cells.append(fmt(vals, signed=True) if vals else "-")
        lines.append(f"| {name} | {title} | {','.join(map(str, sorted(seeds)))} | " + " | ".join(cells) + " |")
lines.append("")
def per_scene_table(title, cell, skip_zeroed=False):
    """One row per model, one column per scene; cell(runs) formats the
    scene's runs (one per seed, in seed order), or None for no runs."""
    lines.append(f"### {title}\n")
    lines.append("| model | " + " | ".join(SCENES) + " |")
    lines.append("|---|" + "---|" * len(SCENES))
    for name, per in rows.items():
        if skip_zeroed and name.endswith("-zero-maps"):
            continue
        runs = [[per[s][k] for k in sorted(per.get(s, {}))] for s in SCENES]
        lines.append(f"| {name} | " + " | ".join(cell(v) if v else "-" for v in runs) + " |")
    lines.append("")

per_scene_table("KDE-NLL (nats, metres; lower is better)",
                lambda v: f"{sum(e['kde_nll'] for e in v) / len(v):.2f}")
per_scene_table("Points off walkable ground or outside the image, 20 samples (predicted / truth, %)",
                lambda v: f"{100 * sum(e['off_walkable'][0] for e in v) / len(v):.1f} / "
                          f"{100 * v[0]['off_walkable'][1]:.1f}")
per_scene_table("Training per run (epochs run / selected epoch / seconds)",
                lambda v: ", ".join(f"{e['epochs_run']}/{e['best_epoch']}/{e['train_seconds']:.0f}s"
                                    for e in v),
                skip_zeroed=True)
open(out + ".json", "w").write(json.dumps(summary, indent=1) + "\n")
open(out + ".md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
