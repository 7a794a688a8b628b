#!/usr/bin/python3
"""The paper's results (Congram and Barfoot, section VI) for a simulated experiment run by
tools/experiment/run.sh: per repeat, the true path-tracking error at "jig" locations (Table I),
which sensors localized the robot and the longest stretch without a correction (Fig. 5), and
whether the repeat completed or stopped safely.

Inputs, in the experiment directory:
  teach-truth.csv                 relazy-sim --truth of the teach run (t,x,y,yaw)
  repeat-N-truth.csv              the same for repeat N
  repeat-N-estimates.csv          optional: relazy replay --estimates of repeat N (one row per
                                  frame: t_mono_ns,keyframe,vertex,x,y,z,yaw,sigma_xy,source,safe)
  repeats.csv                     N,label,lighting,gnss,seed,start_utc,method (run.sh;
                                  method is config localization.method: lazy or a baseline)
  relazy-repeat-N.log             optional: relazy run's output (its motor line's stop=[...])

usage: tools/experiment/report.py DIR [--jig NAME:X,Y ...] [--plot OUT.png]

The jigs: --jig, else those of the scenario named in DIR/experiment.txt (JIGS below).

Each repeat's outcome: completed (the truth ends within 3 m of the taught route's end, having
driven 90 % of it) or stopped, where (metres along the taught route) and why (the safety
supervisor's stop reasons relazy printed, and the first unsafe estimate's sigma). The handoff
spikes: the jump of the estimated lateral offset (y of T_qm) between consecutive frames where the
sensor set changes, the largest over the repeat and the largest where a correction returns after
dead reckoning (GNSS after the building: a global frame's offset shows here).

The jig error is measured as the paper's ruled boards do: where the repeat crosses the line
through the jig point perpendicular to the taught path, its signed lateral offset (left of the
teach direction positive) and its heading minus the teach heading there. A jig farther than 2 m
from every taught pose (a teach cut short by EXP_TEACH_S) is not crossed ("--").
"""
import argparse
import csv
import math
import os
import sys

# The jigs of each scenario tools/experiment/run.sh knows, by the scenario's name (the ruled
# boards of the paper's Table I: at the doors, inside, and on open ground after the building).
JIGS = {
    # tools/sim/scenarios/indoor_outdoor_paper.yaml (run.sh's default): the hall's west door, up
    # its west aisle, the U-turn at its north end, down the east aisle, its east door, the east
    # side outside (GNSS re-fixed), the last leg.
    "indoor_outdoor_paper": [("entering", 38.0, 18.0), ("west aisle", 38.0, 44.0),
                             ("U-turn", 48.0, 74.0), ("east aisle", 58.0, 44.0),
                             ("exiting", 58.0, 18.0), ("east side", 76.0, 50.0),
                             ("last leg", 20.0, 75.0)],
    # tools/sim/scenarios/indoor_outdoor.yaml: the building's south door, its middle, its north
    # door, and the open ground of the last leg.
    "indoor_outdoor": [("entering", 38.0, 18.0), ("inside", 38.0, 33.0), ("exiting", 38.0, 48.0),
                       ("last leg", 0.0, 36.0)],
    # tools/sim/scenarios/underpass_south.yaml
    "underpass_south": [("start", 12.0, 0.0), ("underpass", 31.0, -14.0),
                        ("after U-turn", 16.0, -24.0), ("beside", 25.0, -12.0)],
}
# A jig farther than this from every taught pose is not on the taught route: no crossing.
JIG_OFF_ROUTE_M = 2.0
# A directory without experiment.txt is from before run.sh wrote one: indoor_outdoor's.
DEFAULT_SCENARIO = "indoor_outdoor"


def experiment_scenario(d):
    """The scenario's name from DIR/experiment.txt (run.sh: scenario=PATH), or the default."""
    path = os.path.join(d, "experiment.txt")
    if os.path.exists(path):
        with open(path) as f:
            for line in f:
                if line.startswith("scenario="):
                    return os.path.splitext(os.path.basename(line.strip()[len("scenario="):]))[0]
    return DEFAULT_SCENARIO


def read_truth(path):
    with open(path) as f:
        return [(float(r["t"]), float(r["x"]), float(r["y"]), float(r["yaw"]))
                for r in csv.DictReader(f)]


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def jig_error(teach, repeat, jx, jy):
    """(lateral m, yaw deg) where the repeat crosses the jig line, or None if it never did."""
    # The taught pose nearest the jig point defines the jig line (ruled board across the path).
    k = min(range(len(teach)), key=lambda i: (teach[i][1] - jx) ** 2 + (teach[i][2] - jy) ** 2)
    _, tx, ty, tyaw = teach[k]
    if math.hypot(tx - jx, ty - jy) > JIG_OFF_ROUTE_M:
        return None  # not on the taught route (a teach cut short: EXP_TEACH_S)
    ux, uy = math.cos(tyaw), math.sin(tyaw)   # along the taught path
    nx, ny = -uy, ux                          # left of it
    prev = None
    for s in repeat:
        along = (s[1] - tx) * ux + (s[2] - ty) * uy
        lat = (s[1] - tx) * nx + (s[2] - ty) * ny
        if prev is not None and prev[0] < 0.0 <= along and abs(lat) < 2.0:
            a = -prev[0] / (along - prev[0])
            lateral = prev[1] + a * (lat - prev[1])
            yaw = wrap(prev[2] + a * wrap(s[3] - prev[2]) - tyaw)
            return lateral, math.degrees(yaw)
        prev = (along, lat, s[3])
    return None


def path_length(truth):
    return sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(truth, truth[1:]))


def cumulative(truth):
    out, s = [0.0], 0.0
    for a, b in zip(truth, truth[1:]):
        s += math.hypot(b[1] - a[1], b[2] - a[2])
        out.append(s)
    return out


def read_estimates(path):
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return list(csv.DictReader(f))


# msg::LocalizationSource
SOURCES = {"0": "none", "1": "dead_reckoning", "2": "vision", "3": "gnss", "4": "vision_gnss"}


def sensor_stats(est, teach_s_of_vertex):
    """Shares of live keyframes by what corrected them, the longest teach-path stretch (m) with
    no vision or GNSS correction (dead reckoning), and the estimated 1-sigma position error."""
    counts, metres = {}, {}
    longest, start = 0.0, None
    last_s = None
    sigmas = []
    for r in est:
        sigmas.append(float(r["sigma_xy"]))
        if r.get("keyframe") != "1":
            continue
        src = SOURCES.get(r["source"], r["source"])
        counts[src] = counts.get(src, 0) + 1
        v = int(r["vertex"])
        s = teach_s_of_vertex(v)
        # Per metre: the route between the previous keyframe and this one counts for this
        # keyframe's sensor set (standing still adds keyframes but no metres).
        if last_s is not None and s > last_s:
            metres[src] = metres.get(src, 0.0) + (s - last_s)
        last_s = s
        corrected = src in ("vision", "gnss", "vision_gnss")
        if corrected:
            if start is not None:
                longest = max(longest, s - start)
            start = None
        elif start is None and src == "dead_reckoning":
            start = s
    if start is not None and last_s is not None:
        longest = max(longest, last_s - start)
    n = max(1, sum(counts.values()))
    m = sum(metres.values())
    sigma = (sum(sigmas) / len(sigmas), max(sigmas)) if sigmas else (float("nan"),) * 2
    return ({k: 100.0 * c / n for k, c in counts.items()},
            {k: 100.0 * d / m for k, d in metres.items()} if m > 0 else {}, m, longest, sigma)


def route_position(teach, teach_cum, x, y):
    """Metres along the taught route of the taught pose nearest (x, y)."""
    k = min(range(len(teach)), key=lambda i: (teach[i][1] - x) ** 2 + (teach[i][2] - y) ** 2)
    return teach_cum[k]


def stop_reasons(log_path):
    """The stop=[...] of relazy run's motor line, or None without a log."""
    if not os.path.exists(log_path):
        return None
    reasons = None
    with open(log_path, errors="replace") as f:
        for line in f:
            i = line.find("stop=[")
            if i >= 0:
                reasons = line[i + 6:line.index("]", i)] if "]" in line[i:] else line[i + 6:]
    return reasons


def outcome(teach, teach_cum, truth, est, log_path):
    """'completed' or 'stopped at S m (why)'."""
    end = truth[-1]
    s_end = route_position(teach, teach_cum, end[1], end[2])
    route = teach_cum[-1]
    done = (math.hypot(end[1] - teach[-1][1], end[2] - teach[-1][2]) < 3.0 and
            path_length(truth) >= 0.9 * route)
    why = []
    reasons = stop_reasons(log_path)
    if reasons:
        why.append(f"stop=[{reasons}]")
    if est:
        first = next((e for e in est if e["safe"] != "1"), None)
        if first is not None:
            why.append(f"first unsafe estimate sigma {float(first['sigma_xy']):.2f} m")
    text = "completed" if done else f"stopped at {s_end:.1f} of {route:.1f} m"
    return text + (": " + ", ".join(why) if why else "")


def handoff_jumps(est):
    """(largest |dy| at a change of sensor set, the largest where a correction follows dead
    reckoning), metres; the estimated lateral offset is y of T_qm."""
    worst, after_dr = 0.0, 0.0
    prev = None
    for r in est:
        src = SOURCES.get(r["source"], r["source"])
        y = float(r["y"])
        if prev is not None and src != prev[0] and math.isfinite(y) and math.isfinite(prev[1]):
            jump = abs(y - prev[1])
            worst = max(worst, jump)
            if prev[0] == "dead_reckoning" and src in ("vision", "gnss", "vision_gnss"):
                after_dr = max(after_dr, jump)
        prev = (src, y)
    return worst, after_dr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--jig", action="append", default=[],
                    help="NAME:X,Y in the simulator's world frame (repeatable)")
    ap.add_argument("--plot", help="write a figure of the lateral error along the route")
    args = ap.parse_args()
    scenario = experiment_scenario(args.dir)
    jigs = JIGS.get(scenario)
    if not args.jig and jigs is None:
        ap.error(f"{args.dir}: no jigs known for scenario {scenario} (give --jig NAME:X,Y ...)")
    if args.jig:
        jigs = []
        for j in args.jig:
            try:
                name, xy = j.split(":")
                x, y = (float(v) for v in xy.split(","))
            except ValueError:
                ap.error(f"--jig {j}: expected NAME:X,Y")
            jigs.append((name, x, y))
    for need in ("teach-truth.csv", "repeats.csv"):
        if not os.path.isfile(os.path.join(args.dir, need)):
            ap.error(f"{args.dir}: no {need} (a directory written by tools/experiment/run.sh)")

    teach = read_truth(os.path.join(args.dir, "teach-truth.csv"))
    teach_len = path_length(teach)
    with open(os.path.join(args.dir, "repeats.csv")) as f:
        repeats = list(csv.DictReader(f))

    # Vertex index -> distance along the teach path, from the map export if run.sh wrote one.
    vertex_s = []
    export = os.path.join(args.dir, "map.csv")
    if os.path.exists(export):
        with open(export) as f:
            rows = list(csv.DictReader(f))
        s, prev = 0.0, None
        for r in rows:
            p = (float(r["x_m"]), float(r["y_m"]), float(r["z_m"]))
            if prev is not None:
                s += math.dist(p, prev)
            vertex_s.append(s)
            prev = p

    def s_of_vertex(v):
        return vertex_s[min(v, len(vertex_s) - 1)] if vertex_s else float(v)

    print(f"taught route: {teach_len:.1f} m ({scenario})")
    teach_cum = cumulative(teach)
    header = f"{'repeat':<24}{'method':>14}{'driven':>8}  " + "".join(f"{n:>18}" for n, _, _ in jigs)
    print("\nTrue path-tracking error at the jigs: lateral (m) / heading (deg)")
    print(header)
    abs_lat, abs_yaw = [], []
    by_method = {}
    summary = []
    outcomes = []
    for r in repeats:
        n = r["N"]
        method = r.get("method") or "lazy"
        truth = read_truth(os.path.join(args.dir, f"repeat-{n}-truth.csv"))
        driven = path_length(truth)
        cells = []
        for _, jx, jy in jigs:
            e = jig_error(teach, truth, jx, jy)
            if e is None:
                cells.append(f"{'--':>18}")
            else:
                cells.append(f"{e[0]:>+10.3f} / {e[1]:>+5.1f}")
                group = by_method.setdefault(method, ([], []))
                group[0].append(abs(e[0]))
                group[1].append(abs(e[1]))
                if method == "lazy":
                    abs_lat.append(abs(e[0]))
                    abs_yaw.append(abs(e[1]))
        label = f"{n} {r['label']}"
        print(f"{label:<24}{method:>14}{driven:>7.1f}m  " + "".join(cells))
        est = read_estimates(os.path.join(args.dir, f"repeat-{n}-estimates.csv"))
        jumps = handoff_jumps(est) if est else None
        outcomes.append((label, method, outcome(teach, teach_cum, truth, est,
                                                os.path.join(args.dir, f"relazy-repeat-{n}.log")),
                         jumps))
        if est:
            shares, per_metre, metres, longest, sigma = sensor_stats(est, s_of_vertex)
            stopped = sum(1 for e in est if e["safe"] != "1")
            summary.append((label, shares, longest, sigma, stopped, len(est), per_metre, metres))
    if abs_lat:
        print(f"\nmean absolute error over {len(abs_lat)} jig crossings of relazy (lazy): "
              f"{sum(abs_lat) / len(abs_lat):.3f} m lateral, "
              f"{sum(abs_yaw) / len(abs_yaw):.2f} deg heading")
    if len(by_method) > 1 or (by_method and "lazy" not in by_method):
        print("\nBy localization method, over their jig crossings: mean / max absolute lateral (m), "
              "mean absolute heading (deg)")
        for method, (lat, yaw) in by_method.items():
            print(f"  {method:<14}{len(lat):>4} crossings  {sum(lat) / len(lat):.3f} / "
                  f"{max(lat):.3f} m  {sum(yaw) / len(yaw):.2f} deg")
    print("\nOutcome, and the estimate's largest jump in lateral offset at a change of sensor set "
          "(all / where a correction returns after dead reckoning)")
    for label, method, text, jumps in outcomes:
        j = f"{jumps[0]:.3f} / {jumps[1]:.3f} m" if jumps else "no estimates"
        print(f"{label:<24}{method:>14}  {j:>18}  {text}")
    if summary:
        print("\nWhat corrected each live keyframe (% of keyframes), the longest stretch of the "
              "route without a vision or GNSS correction, the estimated 1-sigma position error "
              "(mean / max) and the frames whose estimate was unsafe (the tracker stops)")
        srcs = ["vision_gnss", "vision", "gnss", "dead_reckoning", "none"]
        print(f"{'repeat':<24}" + "".join(f"{s:>15}" for s in srcs) +
              f"{'longest DR':>12}{'sigma':>16}{'unsafe':>14}")
        for label, shares, longest, sigma, unsafe, n, _, _ in summary:
            print(f"{label:<24}" + "".join(f"{shares.get(s, 0.0):>14.1f}%" for s in srcs) +
                  f"{longest:>11.1f}m{sigma[0]:>8.3f}/{sigma[1]:.3f}m{unsafe:>7}/{n}")
        print("\nThe same per metre of the taught route driven (% of the metres between "
              "consecutive keyframes, by the later keyframe's sensor set)")
        print(f"{'repeat':<24}" + "".join(f"{s:>15}" for s in srcs) + f"{'metres':>10}")
        for label, _, _, _, _, _, per_metre, metres in summary:
            print(f"{label:<24}" + "".join(f"{per_metre.get(s, 0.0):>14.1f}%" for s in srcs) +
                  f"{metres:>9.1f}m")

    if args.plot:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("no matplotlib (apt install python3-matplotlib): no plot", file=sys.stderr)
            return 0
        fig, ax = plt.subplots(figsize=(9, 4))
        path = teach[::20]
        cum = cumulative(path)
        for r in repeats:
            truth = read_truth(os.path.join(args.dir, f"repeat-{r['N']}-truth.csv"))[::20]
            xs, ys = [], []
            for s in truth:
                k = min(range(len(path)), key=lambda i: (path[i][1] - s[1]) ** 2 + (path[i][2] - s[2]) ** 2)
                ux, uy = math.cos(path[k][3]), math.sin(path[k][3])
                xs.append(cum[k])
                ys.append((s[1] - path[k][1]) * -uy + (s[2] - path[k][2]) * ux)
            ax.plot(xs, ys, lw=0.8, label=f"{r['N']} {r['label']}")
        ax.set_xlabel("distance along the taught route (m)")
        ax.set_ylabel("true lateral error (m)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
