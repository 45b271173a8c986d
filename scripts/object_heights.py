#!/usr/bin/env python3
"""The heights the alarm logic sees (app/alarm.hpp person_min_height_m), per object, from the
tracking.csv of `vigil sim` runs: the first filter's confirmed frames whose nearest truth blob is
the object's, within 15 px of its centroid (docs/anomaly.md "A person's height").
usage: scripts/object_heights.py RUN_DIR [RUN_DIR ...]"""
import csv, sys

for run in sys.argv[1:]:
    heights = {}
    for r in csv.DictReader(open(f'{run}/tracking.csv')):
        h = float(r['estimate_height_m'])
        if r['nearest_object'] in ('-', '') or h < 0 or not 0 <= float(r['nearest_error_px']) <= 15:
            continue
        heights.setdefault(r['nearest_object'], []).append(h)
    for kind, v in sorted(heights.items()):
        v.sort()
        n = len(v)
        print(f'{run} {kind}: {n} sightings, 5th percentile {v[int(0.05 * n)]:.2f} m, '
              f'median {v[n // 2]:.2f} m, 95th {v[max(0, int(0.95 * n) - 1)]:.2f} m, max {v[-1]:.2f} m')
