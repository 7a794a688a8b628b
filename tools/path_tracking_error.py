#!/usr/bin/python3
"""True path-tracking error of a repeat run: the lateral distance of every repeat ground-truth
pose from the taught path (the teach ground truth as a polyline), as the paper's Table I reports
it. Inputs are relazy-sim --truth CSVs with columns t,x,y,yaw (and possibly more).

usage: tools/path_tracking_error.py TEACH_TRUTH.csv REPEAT_TRUTH.csv
"""
import argparse
import csv
import math
import sys


def read(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [(float(r["x"]), float(r["y"])) for r in rows]


def lateral(p, path):
    best = math.inf
    for (ax, ay), (bx, by) in zip(path, path[1:]):
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        if L2 < 1e-12:
            continue
        t = max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
        cx, cy = ax + t * dx, ay + t * dy
        best = min(best, math.hypot(p[0] - cx, p[1] - cy))
    return best


def main():
    ap = argparse.ArgumentParser(
        description="True path-tracking error of a repeat: the lateral distance of every repeat "
        "ground-truth pose from the taught path (relazy-sim --truth CSVs, columns t,x,y,yaw).")
    ap.add_argument("teach", help="relazy-sim --truth CSV of the teach run")
    ap.add_argument("repeat", help="relazy-sim --truth CSV of the repeat run")
    args = ap.parse_args()
    try:
        teach, repeat = read(args.teach), read(args.repeat)
    except (OSError, KeyError, ValueError) as e:
        ap.error(f"cannot read the truth CSVs: {e}")
    if not teach:
        ap.error(f"{args.teach}: no poses")
    # Thin the teach polyline to ~5 cm spacing (the plant logs at 100 Hz).
    path = [teach[0]]
    for p in teach[1:]:
        if math.hypot(p[0] - path[-1][0], p[1] - path[-1][1]) >= 0.05:
            path.append(p)
    moved, errs = 0.0, []
    for a, b in zip(repeat, repeat[1:]):
        moved += math.hypot(b[0] - a[0], b[1] - a[1])
        errs.append(lateral(b, path))
    if not errs:
        print("no repeat motion recorded")
        return 1
    after = errs[len(errs) // 4:]  # after the start offset has been pulled in
    rms = math.sqrt(sum(e * e for e in after) / len(after))
    print(f"repeat drove {moved:.1f} m; lateral error from the taught path: start {errs[0]:.3f} m, "
          f"RMS {rms:.3f} m and max {max(after):.3f} m over the last three quarters")
    return 0


if __name__ == "__main__":
    sys.exit(main())
