#!/usr/bin/python3
"""Draws relazy's latency profiles (relazy run --profile FILE) and cyclictest histograms.

usage: tools/latency/report.py FILE... [-o OUT.png] [--stages NAME,...] [--label NAME ...]

Each FILE is either a relazy profile (JSON, src/app/latency_profile.hpp) or a cyclictest
histogram (`cyclictest -h N` on stdout, or its --histfile). One panel per stage (histogram
name), the CDF of every FILE that has it overlaid; a cyclictest histogram is drawn in the
motor.wakeup_latency panel (cyclictest measures the same thing: a periodic SCHED_FIFO thread's
wake-up after its absolute deadline). Prints a table (count, p50, p90, p99, max in ms) to stdout.
"""
import argparse
import json
import math
import os
import sys

WAKEUP = "motor.wakeup_latency"


class Series:
    """One histogram of one file: bins as (lower_ns, upper_ns, count)."""

    def __init__(self, label, name, bins, max_ns, overflow=0, overflow_from_ns=None):
        self.label = label
        self.name = name
        self.bins = sorted(bins)
        self.max_ns = max_ns
        self.overflow = overflow  # samples beyond the last bin (cyclictest)
        self.overflow_from_ns = overflow_from_ns
        self.count = sum(c for _, _, c in self.bins) + overflow

    def quantile_ns(self, q):
        """Upper edge of the bin holding quantile q (max when it is past the bins)."""
        if self.count == 0:
            return 0.0
        target = max(1, math.ceil(q * self.count))
        acc = 0
        for _, upper, c in self.bins:
            acc += c
            if acc >= target:
                return min(upper, self.max_ns)
        return self.max_ns

    def cdf(self):
        xs, ys, acc = [], [], 0
        for lower, upper, c in self.bins:
            acc += c
            xs.append(upper)
            ys.append(acc / self.count)
        if self.overflow:
            xs.append(self.max_ns)
            ys.append(1.0)
        return xs, ys


def read_relazy(path, label):
    with open(path) as f:
        doc = json.load(f)
    if doc.get("format") != "relazy-profile":
        raise ValueError("not a relazy profile (no \"format\": \"relazy-profile\")")
    out = []
    for h in doc["histograms"]:
        bins = [(float(lo), float(up), int(c)) for lo, up, c in h["bins"]]
        out.append(Series(label, h["name"], bins, float(h["max"])))
    return out, doc.get("counters", {}), doc


def read_cyclictest(path, label):
    """cyclictest -h N output: "# Histogram", then "us count [count...]" rows (1 us bins),
    then "# Total:", "# Max Latencies:", "# Histogram Overflows:" (one column per thread)."""
    rows, maxes, overflows, seen = [], None, None, False
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith("# Histogram") and not line.startswith("# Histogram Overflow"):
                seen = True
            elif line.startswith("# Max Latencies:"):
                maxes = [int(v) for v in line.split(":", 1)[1].split()]
            elif line.startswith("# Histogram Overflows:"):
                overflows = [int(v) for v in line.split(":", 1)[1].split()]
            elif seen and line and line[0].isdigit():
                rows.append([int(v) for v in line.split()])
    if not seen or not rows:
        raise ValueError("no cyclictest histogram (# Histogram and its rows)")
    threads = len(rows[0]) - 1
    out = []
    for t in range(threads):
        # Row i holds latencies of i us: the bin (i, i+1] us as the CDF reads it.
        bins = [(r[0] * 1e3, (r[0] + 1) * 1e3, r[1 + t]) for r in rows if r[1 + t]]
        mx = (maxes[t] if maxes and t < len(maxes) else rows[-1][0] + 1) * 1e3
        ov = overflows[t] if overflows and t < len(overflows) else 0
        name = "cyclictest" + (f" thread {t}" if threads > 1 else "")
        out.append(Series(label, name, bins, float(mx), ov, (rows[-1][0] + 1) * 1e3))
    return out


def load(path, label):
    with open(path) as f:
        head = f.read(64).lstrip()
    if head.startswith("{"):
        series, counters, _ = read_relazy(path, label)
        return series, counters
    return read_cyclictest(path, label), None


def main(argv):
    p = argparse.ArgumentParser(
        prog="tools/latency/report.py",
        description="Draw relazy --profile files and cyclictest histograms, one panel per stage.")
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="relazy run --profile JSON, or cyclictest -h output / --histfile")
    p.add_argument("-o", "--output", metavar="OUT.png", help="write the figure here (PNG)")
    p.add_argument("--stages", metavar="NAME,...",
                   help="only these histograms (default: every one with samples)")
    p.add_argument("--label", action="append", default=[], metavar="NAME",
                   help="legend label of the FILE in the same position (default: its name)")
    a = p.parse_args(argv)
    for f in a.files:
        if not os.path.isfile(f):
            p.error(f"{f}: no such file")
    panels = {}  # name -> [Series]
    order = []
    table = []
    for i, f in enumerate(a.files):
        label = a.label[i] if i < len(a.label) else os.path.splitext(os.path.basename(f))[0]
        try:
            series, counters = load(f, label)
        except (ValueError, KeyError, TypeError, json.JSONDecodeError) as e:
            p.error(f"{f}: {e}")
        for s in series:
            panel = WAKEUP if s.name.startswith("cyclictest") else s.name
            if s.name.startswith("cyclictest"):
                s.label = f"{label} ({s.name})"
            if panel not in panels:
                panels[panel] = []
                order.append(panel)
            panels[panel].append(s)
            table.append((s.name, s.label, s))
        if counters:
            print(f"{label}: " + ", ".join(f"{k}={v}" for k, v in counters.items()))
    if a.stages:
        wanted = a.stages.split(",")
        missing = [w for w in wanted if w not in panels]
        if missing:
            p.error("no histogram named " + ", ".join(missing) + " in the files")
        order = wanted
    order = [n for n in order if any(s.count for s in panels[n])]

    print(f"{'histogram':34s} {'file':24s} {'count':>8s} {'p50 ms':>9s} {'p90 ms':>9s} "
          f"{'p99 ms':>9s} {'max ms':>9s}")
    for name, label, s in table:
        if s.count == 0:
            continue
        print(f"{name:34s} {label[:24]:24s} {s.count:8d} {s.quantile_ns(0.5) * 1e-6:9.3f} "
              f"{s.quantile_ns(0.9) * 1e-6:9.3f} {s.quantile_ns(0.99) * 1e-6:9.3f} "
              f"{s.max_ns * 1e-6:9.3f}")

    if not a.output:
        return 0
    if not order:
        p.error("no histogram has samples: nothing to draw")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 3 if len(order) > 4 else min(2, len(order))
    rows = math.ceil(len(order) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[len(order):]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, order):
        for s in panels[name]:
            if s.count == 0:
                continue
            xs, ys = s.cdf()
            xs = [max(x, 1.0) * 1e-6 for x in xs]
            ax.step(xs, ys, where="post",
                    label=f"{s.label}: p99 {s.quantile_ns(0.99) * 1e-6:.3g} ms, "
                          f"max {s.max_ns * 1e-6:.3g} ms")
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("ms")
        ax.set_ylabel("fraction ≤")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(a.output, dpi=90)
    print(f"wrote {a.output} ({len(order)} panels)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
