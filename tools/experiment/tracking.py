#!/usr/bin/python3
"""Path tracking along the route, per sensor set (issues #10 and #11): how well a repeat held the
taught path on each kind of correction, whether the GNSS-only stretches weave (a limit cycle),
and how far the estimate jumps when the sensor set changes.

Inputs, in a directory written by tools/experiment/run.sh:
  teach-truth.csv, repeat-N-truth.csv  relazy-sim --truth (t, x, y, yaw; world frame)
  repeat-N-estimates.csv               relazy replay --estimates (t_mono_ns, keyframe, vertex, x,
                                       y, z, yaw, sigma_xy, source, safe)
  sim-repeat-N.log                     relazy-sim's "t0_mono_ns" line: truth time 0 on relazy's
                                       CLOCK_MONOTONIC
  repeats.csv                          N,label,...
  teach-gnss.csv, repeat-N-gnss.csv    optional, relazy-sim --gnss-truth: per epoch the true and
                                       the reported antenna position (the GNSS noise reference)

usage: tools/experiment/tracking.py DIR [--min-stretch M] [--plot OUT.png] [--map OUT.png]

What it measures, per repeat:
- The true lateral error: the repeat's true position projected on the teach's true path (a
  polyline), signed, left of the teach direction positive; the distance s along the taught path.
- The sensor set of each moment: the source of relazy's estimate then (vision_gnss, vision, gnss,
  dead_reckoning). Per set: metres of the route, RMS and max |lateral| (per metre, not per frame,
  so standing still does not weigh).
- GNSS-only stretches (gnss source for at least --min-stretch metres, default 15): RMS and max,
  and the spatial spectrum of the lateral error. A limit cycle of the loop (the weave) is a
  periodic error the loop makes by itself: a narrow peak in the spectrum. Noise through any stable
  loop gives a smooth spectrum. Welch's periodogram (Hann windows of 25.6 m, half overlapping,
  linear trend removed) has, at each wavelength, an estimate distributed as the true density times
  chi^2(nu)/nu; a bin in the band of wavelengths 0.5-12.8 m more than the 99.998 % point of that
  above the median of its neighbours (a running median over 9 bins) is a peak (PEAK_FACTOR).
  Stretches shorter than one window get RMS and max only. With the GNSS noise reference (the
  --gnss-truth logs), the same spectrum of what the GNSS terms see — the lateral part of the repeat
  fix's error minus the teach fix's error at the same place — is printed beside it: a loop that
  only follows GNSS noise has a tracking spectrum at most that of its input at long wavelengths
  and below it at short ones; a peak the input does not have is the loop's own.
- The estimate's jump at each change of sensor set: the change of (estimated - true) lateral
  between the frames before and after the change (what the tracker sees as a step).
- With the --gnss-truth log, the GNSS-only metres split by what the receiver reported then (RTK
  fixed, RTK float): a float bias does not cancel between teach and repeat, so the two differ.
- Whether the estimate's sigma tells the truth: per sensor set, over the estimates, the RMS of
  (estimated - true) lateral over sigma_xy (1 for an honest sigma; sigma_xy is the larger axis,
  so a little below 1) and the share of estimates with |error| <= 3 sigma_xy (99.7 % if Gaussian).
"""
import argparse
import csv
import math
import os
import re
import sys

import numpy as np

SOURCES = {"0": "none", "1": "dead_reckoning", "2": "vision", "3": "gnss", "4": "vision_gnss"}
SETS = ["vision_gnss", "vision", "gnss", "dead_reckoning", "none"]
DS = 0.05          # m, resampling step of the spectra
SEGMENT = 512      # samples per Welch window: 25.6 m (bins 25.6 / k m)
# A bin this many times the local median is a peak: the point of chi^2(nu) / median(chi^2(nu)) at
# 1 - 0.001/50 (about 50 bins in the band: a spurious peak in 0.1 % of noise-only spectra), with
# nu = 36 K^2 / (19 K - 1) the degrees of freedom of K half-overlapping Hann windows (Welch 1967).
# Computed once with scipy.stats.chi2; more than 12 windows use 12's (stricter) factor.
PEAK_FACTOR = {1: 15.61, 2: 8.22, 3: 6.05, 4: 4.99, 5: 4.35, 6: 3.92, 7: 3.6, 8: 3.36, 9: 3.17,
               10: 3.02, 11: 2.89, 12: 2.78}


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def truth_array(path):
    """Columns t, x, y, yaw and the time on relazy's clock after t0_mono_ns (relazy-sim's mono_s:
    t plus the clock's slips when the simulator's host stalled; t in older files)."""
    rows = read_csv(path)
    return np.array([[float(r["t"]), float(r["x"]), float(r["y"]), float(r["yaw"]),
                      float(r.get("mono_s") or r["t"])] for r in rows])


class TaughtPath:
    """The teach's true path as a polyline, with s along it; projects points onto it."""

    def __init__(self, teach):
        keep = [0]
        for i in range(1, len(teach)):  # drop the samples of standing still
            if math.hypot(teach[i, 1] - teach[keep[-1], 1], teach[i, 2] - teach[keep[-1], 2]) > 0.01:
                keep.append(i)
        self.p = teach[keep][:, 1:3]
        seg = np.diff(self.p, axis=0)
        self.seg = seg
        self.len2 = np.maximum((seg ** 2).sum(axis=1), 1e-12)
        self.s = np.concatenate([[0.0], np.cumsum(np.sqrt(self.len2))])

    def project(self, xy, hint, back=150, ahead=400):
        """(s, signed lateral, segment) of point xy, searched near segment `hint`."""
        lo, hi = max(0, hint - back), min(len(self.seg), hint + ahead)
        d = xy - self.p[lo:hi]
        a = np.clip((d * self.seg[lo:hi]).sum(axis=1) / self.len2[lo:hi], 0.0, 1.0)
        foot = self.p[lo:hi] + a[:, None] * self.seg[lo:hi]
        dist2 = ((xy - foot) ** 2).sum(axis=1)
        k = int(np.argmin(dist2))
        i = lo + k
        L = math.sqrt(self.len2[i])
        lat = (self.seg[i, 0] * (xy[1] - self.p[i, 1]) - self.seg[i, 1] * (xy[0] - self.p[i, 0])) / L
        return self.s[i] + a[k] * L, lat, i

    def project_all(self, xy, start_hint=0):
        out = np.zeros((len(xy), 2))
        hint = start_hint
        for j, q in enumerate(xy):
            s, lat, hint = self.project(q, hint)
            out[j] = (s, lat)
        return out


def t0_mono_ns(log):
    with open(log) as f:
        for line in f:
            m = re.search(r"t0_mono_ns (-?\d+)", line)
            if m:
                return int(m.group(1))
    return None


def welch(x):
    """Welch periodogram of a series sampled every DS metres: (wavelengths m, density m^2/(1/m),
    windows). Windows of SEGMENT samples, half overlapping, Hann, linear trend removed."""
    n = len(x)
    if n < SEGMENT:
        return None
    step = SEGMENT // 2
    w = np.hanning(SEGMENT)
    acc, k = None, 0
    for a in range(0, n - SEGMENT + 1, step):
        seg = x[a:a + SEGMENT]
        t = np.arange(SEGMENT)
        seg = seg - np.polyval(np.polyfit(t, seg, 1), t)
        p = np.abs(np.fft.rfft(seg * w)) ** 2 * (2.0 * DS / (w ** 2).sum())
        acc = p if acc is None else acc + p
        k += 1
    f = np.fft.rfftfreq(SEGMENT, DS)
    return f, acc / k, k


def running_median(p, half=4):
    return np.array([np.median(p[max(0, i - half):i + half + 1]) for i in range(len(p))])


def stretches(s, src, name, min_len):
    """[(i0, i1)] index ranges where src == name over at least min_len metres of s."""
    out, i0 = [], None
    for i, v in enumerate(list(src) + [None]):
        if v == name and i0 is None:
            i0 = i
        elif v != name and i0 is not None:
            if s[i - 1] - s[i0] >= min_len:
                out.append((i0, i))
            i0 = None
    return out


def resample(s, y):
    """y(s) on a uniform grid of DS (s increasing where the robot moved forward)."""
    order = np.argsort(s, kind="stable")
    s, y = s[order], y[order]
    grid = np.arange(s[0], s[-1], DS)
    return grid, np.interp(grid, s, y)


def gnss_lateral_noise(path, teach_gnss, rep_gnss, t_window):
    """Per repeat epoch with a fix in the time window: (s, lateral part of the repeat fix's error
    minus the teach fix's error at the nearest teach epoch by place)."""
    def fixes(rows):
        a = np.array([[float(r["t"]), float(r["antenna_x"]), float(r["antenna_y"]),
                       float(r["reported_x"]), float(r["reported_y"])]
                      for r in rows if r["quality"] != "0"])
        return a
    T, R = fixes(teach_gnss), fixes(rep_gnss)
    if len(T) == 0 or len(R) == 0:
        return None
    R = R[(R[:, 0] >= t_window[0]) & (R[:, 0] <= t_window[1])]
    if len(R) == 0:
        return None
    out = []
    hint_t, hint_r = 0, 0
    t_proj = path.project_all(T[:, 1:3])
    for row in R:
        s, lat, hint_r = path.project(row[1:3], hint_r)
        k = int(np.argmin(np.abs(t_proj[:, 0] - s) + 10.0 * (np.abs(t_proj[:, 1]) > 1.0)))
        i = min(int(np.searchsorted(path.s, s)), len(path.seg) - 1)
        u = path.seg[i] / math.sqrt(path.len2[i])
        n = np.array([-u[1], u[0]])
        e_rep = row[3:5] - row[1:3]
        e_teach = T[k, 3:5] - T[k, 1:3]
        out.append((s, float(n @ (e_rep - e_teach))))
    return np.array(out)


def analyse(d, n, label, path, min_stretch, teach_gnss):
    truth = truth_array(os.path.join(d, f"repeat-{n}-truth.csv"))[::4]  # 50 Hz
    proj = path.project_all(truth[:, 1:3])
    s, lat = proj[:, 0], proj[:, 1]
    res = {"label": label, "s": s, "lat": lat, "xy": truth[:, 1:3]}
    est_path = os.path.join(d, f"repeat-{n}-estimates.csv")
    t0 = t0_mono_ns(os.path.join(d, f"sim-repeat-{n}.log")) if os.path.exists(
        os.path.join(d, f"sim-repeat-{n}.log")) else None
    if not os.path.exists(est_path) or t0 is None:
        res["src"] = None
        return res
    est = read_csv(est_path)
    te = np.array([(int(e["t_mono_ns"]) - t0) * 1e-9 for e in est])
    srcs = [SOURCES.get(e["source"], e["source"]) for e in est]
    # Estimated lateral of the live frame in vertex m's frame: y of T_qm^-1 (the sagitta of a
    # curve between keyframes included, as for dead_reckoning.py; small against a jump).
    est_lat = []
    for e in est:
        ex, ey, yaw = float(e["x"]), float(e["y"]), float(e["yaw"])
        c, sn = math.cos(yaw), math.sin(yaw)
        est_lat.append(sn * ex - c * ey)
    est_lat = np.array(est_lat)
    t_mono = truth[:, 4]  # the truth on relazy's clock
    idx = np.clip(np.searchsorted(te, t_mono, side="right") - 1, 0, len(est) - 1)
    before = t_mono < te[0]
    src = np.array(["none" if b else srcs[i] for i, b in zip(idx, before)], dtype=object)
    res["src"] = src
    # Per metre: each sample's forward progress counts for its sensor set.
    ds = np.concatenate([[0.0], np.clip(np.diff(s), 0.0, 0.5)])
    per = {}
    for name in SETS:
        m = src == name
        metres = ds[m].sum()
        if metres < 0.5:
            continue
        w = ds[m]
        per[name] = (metres, math.sqrt((w * lat[m] ** 2).sum() / w.sum()),
                     float(np.abs(lat[m][w > 0]).max()))
    res["per"] = per
    # The estimate's error against its sigma, per estimate (the truth at the estimate's time).
    k_est = np.clip(np.searchsorted(t_mono, te), 0, len(t_mono) - 1)
    err = est_lat - lat[k_est]
    sig = np.array([float(e["sigma_xy"]) for e in est])
    moving = np.concatenate([[False], np.diff(s[k_est]) > 1e-3])  # standing still weighs nothing
    consistency = {}
    for name in SETS:
        m = (np.array(srcs, dtype=object) == name) & moving & np.isfinite(sig) & (sig > 0)
        if m.sum() < 20:
            continue
        z = err[m] / sig[m]
        consistency[name] = (int(m.sum()), float(np.sqrt(np.mean(z ** 2))),
                             float(np.mean(np.abs(z) <= 3.0)), float(np.abs(err[m]).max()))
    res["consistency"] = consistency
    # GNSS-only metres by the receiver's fix then (relazy-sim --gnss-truth: quality 4 fixed, 5
    # float, 0 none).
    gpath = os.path.join(d, f"repeat-{n}-gnss.csv")
    if os.path.exists(gpath):
        g = read_csv(gpath)
        gt = np.array([float(r["t"]) for r in g])
        gq = np.array([int(r["quality"]) for r in g])
        if len(gt):
            q = gq[np.clip(np.searchsorted(gt, truth[:, 0], side="right") - 1, 0, len(gt) - 1)]
            by_fix = {}
            for qname, qv in (("rtk_fixed", 4), ("rtk_float", 5)):
                m = (src == "gnss") & (q == qv)
                w = ds[m]
                if w.sum() < 0.5:
                    continue
                by_fix[qname] = (w.sum(), math.sqrt((w * lat[m] ** 2).sum() / w.sum()),
                                 float(np.abs(lat[m][w > 0]).max()))
            res["gnss_by_fix"] = by_fix
    # GNSS-only stretches.
    st = stretches(s, src, "gnss", min_stretch)
    res["stretches"] = []
    for i0, i1 in st:
        ss, ll = s[i0:i1], lat[i0:i1]
        w = ds[i0:i1]
        item = {"s0": ss[0], "s1": ss[-1],
                "rms": math.sqrt((w * ll ** 2).sum() / max(w.sum(), 1e-9)),
                "max": float(np.abs(ll).max()), "spec": None, "noise": None}
        grid, y = resample(ss, ll)
        sp = welch(y)
        if sp is not None:
            item["spec"] = sp
        if teach_gnss is not None and os.path.exists(os.path.join(d, f"repeat-{n}-gnss.csv")):
            noise = gnss_lateral_noise(path, teach_gnss,
                                       read_csv(os.path.join(d, f"repeat-{n}-gnss.csv")),
                                       (truth[i0, 0], truth[i1 - 1, 0]))
            if noise is not None:  # places the teach had no fix near give no reference
                noise = noise[np.isfinite(noise[:, 1])]
            ny = np.zeros(0)
            if noise is not None and len(noise) > 10:
                g, ny = resample(noise[:, 0], noise[:, 1])
            if noise is not None and len(noise) > 10 and len(ny) > 10:
                item["noise_rms"] = float(np.sqrt(np.mean(ny ** 2)))
                item["noise"] = welch(ny)
        res["stretches"].append(item)
    # Jumps at changes of the sensor set, between consecutive frames.
    t_truth = t_mono
    jumps = []
    for i in range(1, len(est)):
        if srcs[i] == srcs[i - 1]:
            continue
        k0 = int(np.clip(np.searchsorted(t_truth, te[i - 1]), 0, len(t_truth) - 1))
        k1 = int(np.clip(np.searchsorted(t_truth, te[i]), 0, len(t_truth) - 1))
        e0 = est_lat[i - 1] - lat[k0]
        e1 = est_lat[i] - lat[k1]
        jumps.append((f"{srcs[i - 1]}->{srcs[i]}", s[k1], e1 - e0))
    res["jumps"] = jumps
    return res


def peaks(spec):
    f, p, k = spec
    ref = running_median(p)
    factor = PEAK_FACTOR[min(k, 12)]
    band = (f > 1.0 / 12.8) & (f <= 2.0)  # wavelengths 0.5-12.8 m
    found = [(1.0 / f[i], p[i] / ref[i]) for i in np.nonzero(band)[0]
             if ref[i] > 0 and p[i] > factor * ref[i] and p[i] >= p[max(0, i - 1)]
             and p[i] >= p[min(len(p) - 1, i + 1)]]
    return found, factor


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--min-stretch", type=float, default=15.0,
                    help="metres of GNSS-only localization that make a stretch (default 15)")
    ap.add_argument("--plot", help="lateral error along the route with the sensor set shaded (PNG)")
    ap.add_argument("--map", help="the route coloured by the true lateral error (PNG)")
    a = ap.parse_args()
    d = a.dir
    for need in ("teach-truth.csv", "repeats.csv"):
        if not os.path.isfile(os.path.join(d, need)):
            ap.error(f"{d}: no {need} (a directory written by tools/experiment/run.sh)")
    path = TaughtPath(truth_array(os.path.join(d, "teach-truth.csv")))
    tg = os.path.join(d, "teach-gnss.csv")
    teach_gnss = read_csv(tg) if os.path.exists(tg) else None
    results = []
    for r in read_csv(os.path.join(d, "repeats.csv")):
        n = r["N"]
        if not os.path.exists(os.path.join(d, f"repeat-{n}-truth.csv")):
            continue
        res = analyse(d, n, f"{n} {r['label']} ({r.get('lighting', '?')})", path, a.min_stretch,
                      teach_gnss)
        results.append(res)

    if not results:
        print(f"{d}: no repeat with its truth (repeat-N-truth.csv) to analyse")
        return 0
    print(f"taught route {path.s[-1]:.1f} m; true lateral error per sensor set "
          "(metres of route: RMS / max, m)")
    print(f"{'repeat':<28}" + "".join(f"{n:>26}" for n in SETS[:4]))
    for res in results:
        if res.get("src") is None:
            print(f"{res['label']:<28} (no estimates or t0_mono_ns: no sensor sets)")
            continue
        cells = []
        for name in SETS[:4]:
            if name in res["per"]:
                m, rms, mx = res["per"][name]
                cells.append(f"{m:>7.1f} m: {rms:.3f} / {mx:.3f}")
            else:
                cells.append("--")
        print(f"{res['label']:<28}" + "".join(f"{c:>26}" for c in cells))

    if any(res.get("gnss_by_fix") for res in results):
        print("\nGNSS-only metres by the receiver's fix then: metres, true lateral RMS / max (m)")
        for res in results:
            bf = res.get("gnss_by_fix")
            if not bf:
                continue
            print(f"{res['label']:<28}" + "".join(
                f"{k:>12}: {m:6.1f} m {rms:.3f} / {mx:.3f}" for k, (m, rms, mx) in bf.items()))

    print("\nThe estimate's sigma against its error, per sensor set (moving): estimates, RMS of "
          "(estimated - true lateral) / sigma_xy, share within 3 sigma_xy, max |error| m")
    for res in results:
        c = res.get("consistency")
        if not c:
            continue
        print(f"{res['label']:<28}" + "; ".join(
            f"{k} {n_} est: {z:.2f}, {100 * w3:.1f} %, {mx:.3f}" for k, (n_, z, w3, mx) in c.items()))

    print(f"\nGNSS-only stretches (>= {a.min_stretch:g} m): true lateral RMS / max; spectral peaks "
          "(wavelength m, x local median) above the 99.998 % point of Welch's chi^2 (a spurious one in 0.1 % of noise spectra); with the "
          "--gnss-truth logs, the GNSS noise the terms see (lateral, repeat minus teach) over the "
          "same stretch and the tracking / noise density at each peak")
    any_stretch = False
    for res in results:
        for it in res.get("stretches", []):
            any_stretch = True
            line = (f"{res['label']:<28} s {it['s0']:6.1f}-{it['s1']:6.1f} m: "
                    f"RMS {it['rms']:.3f} m, max {it['max']:.3f} m")
            if it.get("noise_rms") is not None:
                line += f"; GNSS noise RMS {it['noise_rms']:.3f} m"
            if it["spec"] is None:
                line += "; too short for a spectrum"
            else:
                pk, factor = peaks(it["spec"])
                f, p, k = it["spec"]
                line += f"; {k} windows, threshold x{factor:.2f}: "
                if not pk:
                    line += "no peak"
                else:
                    parts = []
                    for lam, ratio in pk:
                        part = f"{lam:.1f} m x{ratio:.1f}"
                        if it["noise"] is not None:
                            fn, pn, _ = it["noise"]
                            j = int(np.argmin(np.abs(fn - 1.0 / lam)))
                            part += f" (vs noise x{p[int(np.argmin(np.abs(f - 1.0 / lam)))] / pn[j]:.2f})"
                        parts.append(part)
                    line += ", ".join(parts)
            print(line)
    if not any_stretch:
        print("  none")

    print("\nEstimate jumps at changes of the sensor set: (estimated - true) lateral after minus "
          "before, m")
    for res in results:
        kinds = {}
        for kind, s, j in res.get("jumps", []):
            kinds.setdefault(kind, []).append((abs(j), s))
        if not kinds:
            continue
        parts = [f"{k}: {len(v)}x, mean {np.mean([x[0] for x in v]):.3f}, max "
                 f"{max(v)[0]:.3f} at s {max(v)[1]:.0f} m" for k, v in sorted(kinds.items())]
        print(f"{res['label']:<28} " + "; ".join(parts))

    if a.plot or a.map:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("no matplotlib (apt install python3-matplotlib): no plots", file=sys.stderr)
            return 0
        colours = {"vision_gnss": "#9ecae1", "vision": "#c7e9c0", "gnss": "#fdd0a2",
                   "dead_reckoning": "#d9d9d9", "none": "#ffffff"}
        if a.plot:
            fig, axes = plt.subplots(len(results), 1, figsize=(10, 1.8 * len(results) + 0.6),
                                     sharex=True, squeeze=False)
            for ax, res in zip(axes[:, 0], results):
                if res.get("src") is not None:
                    src = res["src"]
                    i0 = 0
                    for i in range(1, len(src) + 1):
                        if i == len(src) or src[i] != src[i0]:
                            ax.axvspan(res["s"][i0], res["s"][i - 1], color=colours[src[i0]],
                                       lw=0)
                            i0 = i
                ax.plot(res["s"], res["lat"], lw=0.7, color="k")
                ax.set_ylabel("lateral (m)", fontsize=7)
                ax.set_title(res["label"], fontsize=8, loc="left")
                ax.grid(True, lw=0.3)
            axes[-1, 0].set_xlabel("distance along the taught route (m)")
            handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
            fig.legend(handles, list(colours), loc="upper right", fontsize=7, ncol=5)
            fig.tight_layout(rect=(0, 0, 1, 0.97))
            fig.savefig(a.plot, dpi=110)
            print(f"plot: {a.plot}")
        if a.map:
            cols = min(3, len(results))
            rows = (len(results) + cols - 1) // cols
            fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4 * rows), squeeze=False)
            for ax in axes.flat:
                ax.set_visible(False)
            for ax, res in zip(axes.flat, results):
                ax.set_visible(True)
                ax.plot(path.p[:, 0], path.p[:, 1], color="0.7", lw=2)
                sc = ax.scatter(res["xy"][::5, 0], res["xy"][::5, 1], c=np.abs(res["lat"][::5]),
                                s=2, cmap="viridis", vmin=0.0, vmax=0.1)
                ax.set_aspect("equal")
                ax.set_title(res["label"], fontsize=8)
                ax.tick_params(labelsize=6)
            fig.colorbar(sc, ax=list(axes.flat), label="|true lateral error| (m), clipped at 0.1")
            fig.savefig(a.map, dpi=110)
            print(f"map: {a.map}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
