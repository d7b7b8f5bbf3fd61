#!/usr/bin/env python3
"""Compares two groups of training runs (e.g. several seeds of S-GAN-P and of
Ours) scene by scene: the mean and standard deviation of each group's test
ADE / FDE (pixels, single sample, from each run's results.json), the
difference of the means (second group minus first) and its standard error
(Welch: sqrt(sd_a^2 / n_a + sd_b^2 / n_b)), and whether the difference is
beyond two standard errors. Runs with different seeds are independent draws,
so the comparison is unpaired.

usage: scripts/compare_runs.py NAME_A=RUN_DIR[,RUN_DIR...] NAME_B=RUN_DIR[,...]
       [--metric single|best_of|best_of_eval|kde_nll|off_walkable|non_walkable|spread]
       [--json FILE]

A run directory is what `dcm-train train --out DIR` writes; its
results.json holds constant velocity and the trained model: `single` (the
default) and `best_of` compare its ADE / FDE tables. The sample metrics
(docs/metrics.md) come from RUN_DIR/eval20.json, written by
`dcm-train eval --checkpoint RUN_DIR/best --samples 20 --seed S --json
RUN_DIR/eval20.json`: `kde_nll` (metres; the second value is the same in
pixels), `off_walkable` / `non_walkable` (share of predicted points, in
percent; the second value is the ground truth's), `spread` (metres, pixels),
`best_of_eval` (best-of-K per agent, ADE / FDE in pixels, of that
evaluation: what `best_of` says of the run's own results.json, for an
evaluation with other flags, e.g. `eval --select-on map`).
"""
import argparse
import json
import math
import statistics
import sys

SCENES = ['eth', 'hotel', 'zara1', 'zara2', 'students3']


# Per metric: (the file, its table, the pair of values a scene gives, their
# names).
SAMPLE_METRICS = {
    'kde_nll': (lambda s: (s['metres']['kde_nll'], s['pixels']['kde_nll']),
                ('NLL m', 'NLL px')),
    'off_walkable': (lambda s: (100 * s['off_walkable']['predicted'],
                                100 * s['off_walkable']['truth']),
                     ('off walkable %', 'truth %')),
    'non_walkable': (lambda s: (100 * s['non_walkable']['predicted'],
                                100 * s['non_walkable']['truth']),
                     ('non-walkable %', 'truth %')),
    'spread': (lambda s: (s['metres']['spread'], s['pixels']['spread']),
               ('spread m', 'spread px')),
    'best_of_eval': (lambda s: (s['pixels']['min_per_agent']['ade'],
                                s['pixels']['min_per_agent']['fde']),
                     ('best-of-K ADE px', 'FDE px')),
}


def the_trained_model(models, where):
    trained = [m for m in models if m['model'] != 'cv']
    if len(trained) != 1:
        sys.exit(f'{where}: expected one trained model')
    return trained[0]


def load(run_dir, metric):
    if metric in SAMPLE_METRICS:
        with open(f'{run_dir}/eval20.json') as f:
            m = the_trained_model(json.load(f)['models'], f'{run_dir}/eval20.json')
        pick = SAMPLE_METRICS[metric][0]
        row = {s: pick(m['scenes'][s]['samples']) for s in SCENES}
        if metric in ('off_walkable', 'non_walkable'):
            # The unweighted mean over scenes, as the ADE's average.
            row['average'] = tuple(
                statistics.mean(row[s][k] for s in SCENES) for k in range(2))
        else:
            row['average'] = pick(m['average']['samples'])
        return row
    with open(f'{run_dir}/results.json') as f:
        m = the_trained_model(json.load(f)[metric]['models'],
                              f'{run_dir}/results.json')
    row = {s: (m['scenes'][s]['pixels']['ade'], m['scenes'][s]['pixels']['fde'])
           for s in SCENES}
    avg = m['average']['pixels'] if 'pixels' in m['average'] else m['average']
    row['average'] = (avg['ade'], avg['fde'])
    return row


def group(arg, metric):
    name, _, dirs = arg.partition('=')
    if not dirs:
        sys.exit(f'expected NAME=DIR[,DIR...], got {arg!r}')
    runs = [load(d, metric) for d in dirs.split(',')]
    if len(runs) < 2:
        sys.exit(f'{name}: need at least two runs for a standard deviation')
    return name, runs


def describe(values):
    return statistics.mean(values), statistics.stdev(values)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('a')
    parser.add_argument('b')
    parser.add_argument('--metric', default='single',
                        choices=['single', 'best_of'] + list(SAMPLE_METRICS))
    parser.add_argument('--json')
    args = parser.parse_args()
    (name_a, runs_a) = group(args.a, args.metric)
    (name_b, runs_b) = group(args.b, args.metric)
    names = (SAMPLE_METRICS[args.metric][1] if args.metric in SAMPLE_METRICS
             else ('ADE', 'FDE'))
    what = (f'test {args.metric} ({names[0]}, {names[1]})'
            if args.metric in SAMPLE_METRICS else
            f'test ADE / FDE px ({args.metric})')
    print(f'{name_a}: {len(runs_a)} runs, {name_b}: {len(runs_b)} runs; '
          f'{what}, mean (sd); difference = {name_b} - {name_a}\n')
    print(f'| scene | metric | {name_a} | {name_b} | difference | SE | |')
    print('|---|---|---|---|---|---|---|')
    out = {'a': name_a, 'b': name_b, 'n_a': len(runs_a), 'n_b': len(runs_b),
           'metric': args.metric, 'rows': []}
    for scene in SCENES + ['average']:
        for k, metric in enumerate(names):
            ma, sa = describe([r[scene][k] for r in runs_a])
            mb, sb = describe([r[scene][k] for r in runs_b])
            diff = mb - ma
            se = math.sqrt(sa ** 2 / len(runs_a) + sb ** 2 / len(runs_b))
            verdict = ''
            if abs(diff) > 2 * se:
                if args.metric == 'spread':
                    verdict = f'{name_b} wider' if diff > 0 else f'{name_a} wider'
                else:
                    verdict = (f'{name_b} better' if diff < 0 else
                               f'{name_a} better')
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
