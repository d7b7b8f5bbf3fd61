#!/usr/bin/env python3
"""Counts the pedestrians of each ETH/UCY scene who appear on both sides of
the 60/10/30 temporal split (dcm's SplitByTime boundaries: floor(0.6 N) and
floor(0.7 N) of the N annotated frames), from the scenes' 4-column
sgan/<name>.txt files (frame, pedestrian, x, y).

usage: scripts/shared_pedestrians.py DATA_ROOT
"""
import glob
import os
import sys


def main(root):
    print('| scene | pedestrians train / val / test | val also in train | test also in train |')
    print('|---|---|---|---|')
    for scene in ['eth', 'hotel', 'zara1', 'zara2', 'students3']:
        files = [f for f in glob.glob(os.path.join(root, scene, 'sgan', '*.txt'))
                 if not f.endswith(('_train.txt', '_val.txt'))]
        rows = [line.split() for f in files for line in open(f) if line.strip()]
        frames = sorted({float(r[0]) for r in rows})
        n = len(frames)
        train_end, val_end = frames[int(0.6 * n)], frames[int(0.7 * n)]
        split = [set(), set(), set()]
        for r in rows:
            f = float(r[0])
            split[0 if f < train_end else 1 if f < val_end else 2].add(r[1])
        train, val, test = split
        print(f'| {scene} | {len(train)} / {len(val)} / {len(test)} | '
              f'{len(val & train)} ({100 * len(val & train) / len(val):.0f}%) | '
              f'{len(test & train)} |')


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else '../shared/data/ethucy')
