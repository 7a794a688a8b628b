#!/usr/bin/python3
"""Dead reckoning in closed loop (issue #10): over the stretch where tools/experiment/
dead_reckoning.sh blinds the camera and silences the GNSS receiver, does relazy's estimate hold
the truth within its sigma, and does the robot stop only when that sigma passes the limit?

Inputs, in the run directory: teach-truth.csv, repeat-truth.csv (relazy-sim --truth),
repeat-estimates.csv (relazy replay --estimates), sim-repeat.log (relazy-sim's "t0_mono_ns" line
puts truth time and relazy's CLOCK_MONOTONIC stamps side by side).

usage: tools/experiment/dead_reckoning.py DIR START_S DURATION_S [--max-sigma M]

Per frame in the stretch: the true lateral offset from the taught path (teach truth as a
polyline, left positive), relazy's estimated one (the live frame in its teach vertex's frame,
y), and sigma_xy = sqrt(var x + var y) of the estimate (>= its lateral sigma). Between keyframes
on a curve that y includes the arc's sagitta from the vertex; the keyframe line has none.
"""
import argparse
import bisect
import csv
import math
import os
import re


def read_truth(path):
    """(t on relazy's clock after t0_mono_ns, x, y, yaw): relazy-sim's mono_s column (t plus the
    clock's slips when its host stalled), t in files without it."""
    with open(path) as f:
        return [(float(r.get("mono_s") or r["t"]), float(r["x"]), float(r["y"]), float(r["yaw"]))
                for r in csv.DictReader(f)]


def signed_lateral(teach, x, y, hint):
    """Signed distance (left of the teach direction positive) from the teach polyline, searched
    around index `hint`; returns (offset, index)."""
    best, best_i, best_d = None, hint, float("inf")
    lo, hi = max(0, hint - 4000), min(len(teach) - 1, hint + 4000)
    for i in range(lo, hi):
        x0, y0, x1, y1 = teach[i][1], teach[i][2], teach[i + 1][1], teach[i + 1][2]
        dx, dy = x1 - x0, y1 - y0
        L2 = dx * dx + dy * dy
        if L2 < 1e-12:
            continue
        a = max(0.0, min(1.0, ((x - x0) * dx + (y - y0) * dy) / L2))
        px, py = x0 + a * dx, y0 + a * dy
        d = math.hypot(x - px, y - py)
        if d < best_d:
            L = math.sqrt(L2)
            best_d, best_i = d, i
            best = ((dx * (y - y0) - dy * (x - x0)) / L)
    return best, best_i


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("start", type=float)
    ap.add_argument("duration", type=float)
    ap.add_argument("--max-sigma", type=float, default=0.5)
    a = ap.parse_args()
    d = a.dir
    teach = read_truth(os.path.join(d, "teach-truth.csv"))
    rep = read_truth(os.path.join(d, "repeat-truth.csv"))
    rep_t = [r[0] for r in rep]
    t0 = None
    with open(os.path.join(d, "sim-repeat.log")) as f:
        for line in f:
            m = re.search(r"t0_mono_ns (-?\d+)", line)
            if m:
                t0 = int(m.group(1))
    if t0 is None:
        raise SystemExit("sim-repeat.log has no t0_mono_ns line")
    with open(os.path.join(d, "repeat-estimates.csv")) as f:
        est = list(csv.DictReader(f))
    rows, hint, first_unsafe = [], 0, None
    odo0 = None
    for e in est:
        t = (int(e["t_mono_ns"]) - t0) * 1e-9
        if e["safe"] != "1" and first_unsafe is None and t >= a.start:
            first_unsafe = (t, float(e["sigma_xy"]))
        if not (a.start <= t <= a.start + a.duration):
            continue
        i = bisect.bisect_left(rep_t, t)
        if i >= len(rep):
            break
        _, x, y, _ = rep[i]
        true_lat, hint = signed_lateral(teach, x, y, hint)
        # The estimate: T_qm (m into q); the live frame in m's frame is T_qm^-1.
        ex, ey, yaw = float(e["x"]), float(e["y"]), float(e["yaw"])
        c, s = math.cos(yaw), math.sin(yaw)
        est_lat = -(-s * ex + c * ey)  # y of -C^T r
        if odo0 is None:
            odo0 = (x, y)
        rows.append((t, math.hypot(x - odo0[0], y - odo0[1]), true_lat, est_lat,
                     float(e["sigma_xy"]), e["safe"] == "1", e["keyframe"] == "1",
                     e["source"] == "1"))
    if not rows:
        raise SystemExit("no estimates in the stretch")
    # The statistics: frames whose estimate is dead-reckoned (the last keyframe had neither vision
    # nor GNSS; msg::LocalizationSource::dead_reckoning), not the ones before the first lost
    # keyframe or after vision is back (their sigma is vision's, against a map with its own error).
    dr = [r for r in rows if r[7]] or rows
    err = [abs(r[2] - r[3]) for r in dr]
    ratio = [abs(r[2] - r[3]) / r[4] for r in dr if r[4] > 0]
    inside = sum(1 for r in dr if abs(r[2] - r[3]) <= 3.0 * r[4])
    print(f"stretch {a.start:.0f}-{a.start + a.duration:.0f} s: {len(rows)} frames, "
          f"{rows[-1][1]:.1f} m driven blind")
    for r in rows[:: max(1, len(rows) // 12)] + [rows[-1]]:
        print(f"  t {r[0]:6.1f} s  {r[1]:5.1f} m  true lateral {r[2]:+.3f} m  estimated {r[3]:+.3f} m"
              f"  |error| {abs(r[2] - r[3]):.3f} m  sigma_xy {r[4]:.3f} m  safe {int(r[5])}")
    print(f"dead-reckoned frames: |true - estimated lateral| max {max(err):.3f} m; max "
          f"|error|/sigma_xy {max(ratio):.2f}; inside 3 sigma_xy: {inside}/{len(dr)}")
    # At keyframes the live frame is at its vertex m (m is the nearest vertex), so y in m's frame
    # is the lateral offset from the path; between keyframes on a curve it also holds the arc's
    # sagitta over the up to 1 m from m (x^2 / 2R: 7 cm at R = 8 m), which is not an error.
    kf = [r for r in dr if r[6]]
    if kf:
        kin = sum(1 for r in kf if abs(r[2] - r[3]) <= 3.0 * r[4])
        print(f"dead-reckoned keyframes: max |true - estimated| {max(abs(r[2] - r[3]) for r in kf):.3f} m, "
              f"max |error|/sigma_xy {max(abs(r[2] - r[3]) / r[4] for r in kf):.2f}, "
              f"inside 3 sigma_xy: {kin}/{len(kf)}")
    print(f"sigma_xy: start {rows[0][4]:.3f} m, end {rows[-1][4]:.3f} m, max {max(r[4] for r in rows):.3f} m")
    if first_unsafe:
        print(f"first unsafe estimate at t {first_unsafe[0]:.1f} s, sigma_xy {first_unsafe[1]:.3f} m "
              f"(limit {a.max_sigma} m on the horizontal sigma)")
    else:
        print("no unsafe estimate after the stretch began")


if __name__ == "__main__":
    main()
