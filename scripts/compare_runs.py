#!/usr/bin/env python3
"""Compares two groups of training runs (e.g. several seeds of S-GAN-P and of
Ours) scene by scene: the mean and standard deviation of each group's test
ADE / FDE (pixels, single sample, from each run's results.json), the
difference of the means (second group minus first) and its standard error
(Welch: sqrt(sd_a^2 / n_a + sd_b^2 / n_b)), and whether the difference is
beyond two standard errors. Runs with different seeds are independent draws,
so the comparison is unpaired.

usage: scripts/compare_runs.py NAME_A=RUN_DIR[,RUN_DIR...] NAME_B=RUN_DIR[,...]
       [--json FILE]

A run directory is what `dcm-train train --out DIR` writes; its
results.json holds constant velocity and the trained model.
"""
import argparse
import json
import math
import statistics
import sys

SCENES = ['eth', 'hotel', 'zara1', 'zara2', 'students3']


def load(run_dir):
    with open(f'{run_dir}/results.json') as f:
        models = json.load(f)['single']['models']
    trained = [m for m in models if m['model'] != 'cv']
    if len(trained) != 1:
        sys.exit(f'{run_dir}: expected one trained model in results.json')
    m = trained[0]
    row = {s: (m['scenes'][s]['pixels']['ade'], m['scenes'][s]['pixels']['fde'])
           for s in SCENES}
    avg = m['average']['pixels'] if 'pixels' in m['average'] else m['average']
    row['average'] = (avg['ade'], avg['fde'])
    return row


def group(arg):
    name, _, dirs = arg.partition('=')
    if not dirs:
        sys.exit(f'expected NAME=DIR[,DIR...], got {arg!r}')
    runs = [load(d) for d in dirs.split(',')]
    if len(runs) < 2:
        sys.exit(f'{name}: need at least two runs for a standard deviation')
    return name, runs


def describe(values):
    return statistics.mean(values), statistics.stdev(values)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('a')
    parser.add_argument('b')
    parser.add_argument('--json')
    args = parser.parse_args()
    (name_a, runs_a), (name_b, runs_b) = group(args.a), group(args.b)
    print(f'{name_a}: {len(runs_a)} runs, {name_b}: {len(runs_b)} runs; '
          f'test ADE / FDE px, mean (sd); difference = {name_b} - {name_a}\n')
    print(f'| scene | metric | {name_a} | {name_b} | difference | SE | |')
    print('|---|---|---|---|---|---|---|')
    out = {'a': name_a, 'b': name_b, 'n_a': len(runs_a), 'n_b': len(runs_b),
           'rows': []}
    for scene in SCENES + ['average']:
        for k, metric in enumerate(['ADE', 'FDE']):
            ma, sa = describe([r[scene][k] for r in runs_a])
            mb, sb = describe([r[scene][k] for r in runs_b])
            diff = mb - ma
            se = math.sqrt(sa ** 2 / len(runs_a) + sb ** 2 / len(runs_b))
            verdict = ''
            if abs(diff) > 2 * se:
                verdict = f'{name_b} better' if diff < 0 else f'{name_a} better'
            print(f'| {scene} | {metric} | {ma:.2f} ({sa:.2f}) | {mb:.2f} ({sb:.2f}) '
                  f'| {diff:+.2f} | {se:.2f} | {verdict} |')
            out['rows'].append({'scene': scene, 'metric': metric,
                                'mean_a': ma, 'sd_a': sa, 'mean_b': mb,
                                'sd_b': sb, 'difference': diff, 'se': se})
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
            f.write('\n')


if __name__ == '__main__':
    main()
