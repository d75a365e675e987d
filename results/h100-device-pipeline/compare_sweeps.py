"""Compares two `bench sweep` runs.csv files, baseline first: the median and spread of the
per-configuration time ratios (trials averaged), overall and per world, and each run's stage
sums. Usage: compare_sweeps.py BASELINE_CSV NEW_CSV"""
import csv
import statistics
import sys

STAGES = ['generation', 'reject_vs_existing', 'reject_vs_new', 'split_voxels', 'reject_voxels']


def mean_seconds(runs):
    out = {}
    for r in runs:
        out.setdefault((int(r['world']), r['added'], r['threshold']), []).append(float(r['seconds']))
    return {k: statistics.mean(v) for k, v in out.items()}


def summary(label, keys, old, new):
    r = sorted(new[k] / old[k] for k in keys)
    print('%s: median %.3f, min %.3f, max %.3f, slower in %d of %d, sum %.2f s against %.2f s' % (
        label, r[len(r) // 2], r[0], r[-1], sum(x > 1 for x in r), len(r),
        sum(new[k] for k in keys), sum(old[k] for k in keys)))


runs = [list(csv.DictReader(open(path))) for path in sys.argv[1:3]]
old, new = (mean_seconds(r) for r in runs)
common = sorted(set(old) & set(new))
summary('%s / %s, %d configurations' % (sys.argv[2], sys.argv[1], len(common)), common, old, new)
for w in sorted({k[0] for k in common}):
    summary('  world %d' % w, [k for k in common if k[0] == w], old, new)
for path, rows in zip(sys.argv[1:3], runs):
    sums = ', '.join('%s %.2f s' % (st, sum(float(r[st]) for r in rows)) for st in STAGES)
    print('stage sums, %s: %s; iterations %d' % (path, sums, sum(int(r['iterations']) for r in rows)))
