#!/usr/bin/env python3
"""How much of V_x's and rho(z)'s seed-to-seed variance the size draw explains, and what the
size-adjusted mean (results' mean_cv) saves: runs the paper's scene with `beltsim run-one` for
seeds 1..N at each frequency (two at a time), then prints a Markdown table per frequency: the
correlation of V_x with the packing's realized mean diameter, the plain and the adjusted mean,
the median R^2 over the rho bins, and the core-seconds to reach a standard error of V_x of
2e-4 m/s without and with the adjustment.

    tools/size_control.py [--seeds 32] [--out DIR] [--beltsim target/debug/beltsim] F [F ...]

Runs already in DIR are reused. A frequency given as F:N uses N seeds (e.g. 40:64), and prints
the difference of the adjusted and the plain mean in combined standard errors.
"""
import argparse
import csv
import json
import math
import statistics as st
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def t_one_sigma(dof):
    """Student-t quantile of 0.8413 in units of the normal sigma (as beltsim-stats)."""
    table = {1: 1.8373, 2: 1.3213, 3: 1.1969, 4: 1.1417, 5: 1.1105, 6: 1.0906, 8: 1.0665,
             10: 1.0526, 30: 1.0170}
    return table.get(dof, 1 + 0.5 / dof + 0.25 / dof / dof)


def run(beltsim, out, f, seed):
    d = out / f"f{f}-s{seed}"
    if (d / "result.json").exists():
        return d
    subprocess.run([beltsim, "run-one", str(ROOT / "configs/paper/scenes/default.toml"),
                    "--seed", str(seed), "--set", f"belt.frequency_hz={f}", "--out", str(d),
                    "--quiet"], check=True, stdout=subprocess.DEVNULL)
    return d


def load(d):
    r = json.load(open(d / "result.json"))
    ds = [float(x["diameter_m"]) for x in csv.DictReader(open(d / "snapshots.csv"))
          if x["snapshot"] == "0"]
    mean_d = r["scene"]["particles"]["mean_diameter_m"]
    rho = [float(x["rho_per_d2"]) for x in csv.DictReader(open(d / "profiles.csv"))]
    return dict(vx=r["vx"]["mean_m_s"], x=sum(ds) / len(ds) / mean_d, wall=r["wall_time_s"],
                rho=rho)


def fit(xs, ys, mu=1.0):
    n = len(xs)
    mx, my = st.mean(xs), st.mean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    syy = sum((y - my) ** 2 for y in ys)
    b = sxy / sxx
    s2 = (syy - b * sxy) / (n - 2)
    se = math.sqrt(s2 * (1 / n + (mx - mu) ** 2 / sxx)) * t_one_sigma(n - 2)
    return dict(mean=my - b * (mx - mu), sem=se, plain=my, plain_sem=math.sqrt(syy / (n - 1) / n),
                r=sxy / math.sqrt(sxx * syy), sd=math.sqrt(syy / (n - 1)), sd_res=math.sqrt(s2))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("freqs", nargs="+")
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--out", default="out/size-control")
    ap.add_argument("--beltsim", default=str(ROOT / "target/debug/beltsim"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print("| f [Hz] | seeds | r(V_x, mean d) | R^2 | V_x plain [m/s] | V_x adjusted [m/s] | "
          "median R^2, rho bins > 0.1 | core-s per run | core-s to 2e-4 m/s, plain | adjusted | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    notes = []
    for spec in a.freqs:
        f, _, n = spec.partition(":")
        seeds = int(n) if n else a.seeds
        with ThreadPoolExecutor(2) as pool:
            dirs = list(pool.map(lambda s: run(a.beltsim, out, f, s), range(1, seeds + 1)))
        runs = [load(d) for d in dirs]
        xs = [r["x"] for r in runs]
        v = fit(xs, [r["vx"] for r in runs])
        r2s = []
        for k in range(len(runs[0]["rho"])):
            yk = [r["rho"][k] for r in runs]
            if st.mean(yk) > 0.1 and st.pstdev(yk) > 0:
                r2s.append(fit(xs, yk)["r"] ** 2)
        wall = st.mean(r["wall"] for r in runs)
        target = 2e-4
        n_plain = (v["sd"] / target) ** 2
        n_cv = (v["sd_res"] / target) ** 2 + 2  # two degrees of freedom go to the fit
        print(f"| {f} | {seeds} | {v['r']:+.2f} | {v['r'] ** 2:.2f} | {v['plain']:.5f} ± "
              f"{v['plain_sem']:.5f} | {v['mean']:.5f} ± {v['sem']:.5f} | {st.median(r2s):.2f} | "
              f"{wall:.2f} | {n_plain * wall:.0f} | {n_cv * wall:.0f} | {n_plain / n_cv:.2f} |")
        comb = math.hypot(v["sem"], v["plain_sem"])
        notes.append(f"{f} Hz, {seeds} seeds: adjusted - plain = {v['mean'] - v['plain']:+.5f} m/s "
                     f"= {(v['mean'] - v['plain']) / comb:+.2f} combined standard errors")
    for n in notes:
        print(n)


if __name__ == "__main__":
    sys.exit(main())
