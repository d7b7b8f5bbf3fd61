#!/usr/bin/env python3
"""Tables the share of predicted points on non-walkable pixels per scene, with
and without sample selection (`dcm-train eval --select-on ...`), over seeds:
mean +- standard error of the mean, and the ratio to the ground truth's share
(the issue-14 target is <= 1.5x), plus the average best-of-20, KDE-NLL and the
error of one random sample.

usage: scripts/selection_table.py DIR [--seeds 1,2,3,4,5,6]

DIR holds one `dcm-train eval --samples 20 --json` file per run, seed and
selection, named <run>-s<seed>.<selection>.json (docs/results/selection/).
"""
import argparse
import json
import math
import statistics as st

SCENES = ['eth', 'hotel', 'zara1', 'zara2', 'students3']
ROWS = ([('Ours-20v', 'ours20v-mode-m0', t)
         for t in ('none', 'labels', 'map40', 'map', 'oracle', 'exact')] +
        [('S-GAN-P-20v', 'sganp20v-mode-m0', t) for t in ('none', 'labels', 'oracle', 'exact')] +
        [('Ours-20v W300', 'ours-w300', t) for t in ('none', 'map', 'oracle')])


def mean_se(values):
    se = st.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else float('nan')
    return st.mean(values), se


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('dir')
    parser.add_argument('--seeds', default='1,2,3,4,5,6')
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(',')]

    def load(run, seed, tag):
        try:
            with open(f'{args.dir}/{run}-s{seed}.{tag}.json') as f:
                return json.load(f)['models'][0]
        except FileNotFoundError:
            return None

    first = load(ROWS[0][1], seeds[0], ROWS[0][2])
    truth = {s: 100 * first['scenes'][s]['samples']['non_walkable']['truth'] for s in SCENES}
    print('| run | selection | seeds | ' +
          ' | '.join(f'{s.upper()} ({truth[s]:.2f})' for s in SCENES) +
          f' | average ({st.mean(truth.values()):.2f}) | best-of-20 ADE / FDE px '
          '| KDE-NLL m | one random sample ADE px |')
    print('|---' * 11 + '|')
    for name, run, tag in ROWS:
        models = [m for m in (load(run, s, tag) for s in seeds) if m is not None]
        if not models:
            continue
        cells = []
        for s in SCENES:
            m, e = mean_se([100 * x['scenes'][s]['samples']['non_walkable']['predicted']
                            for x in models])
            ratio = f' ({m / truth[s]:.1f}x)' if truth[s] > 0 else ''
            cells.append(f'{m:.2f} +- {e:.2f}{ratio}')
        m, e = mean_se([st.mean(100 * x['scenes'][s]['samples']['non_walkable']['predicted']
                                for s in SCENES) for x in models])
        cells.append(f'{m:.2f} +- {e:.2f}')
        px = [x['average']['samples']['pixels'] for x in models]
        a, ae = mean_se([p['min_per_agent']['ade'] for p in px])
        f, _ = mean_se([p['min_per_agent']['fde'] for p in px])
        cells.append(f'{a:.2f} / {f:.2f} +- {ae:.2f}')
        n, ne = mean_se([x['average']['samples']['metres']['kde_nll'] for x in models])
        cells.append(f'{n:.2f} +- {ne:.2f}')
        r, re_ = mean_se([p['single_sample']['ade'] for p in px])
        cells.append(f'{r:.2f} +- {re_:.2f}')
        print(f'| {name} | {tag} | {len(models)} | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
