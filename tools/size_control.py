#!/usr/bin/env python3
"""How much of V_x's and rho(z)'s seed-to-seed variance the size draw explains, and what the
size-adjusted mean (results' mean_cv) saves: runs the paper's scene with `beltsim run-one` for
seeds 1..N at each frequency (two at a time), then prints a Markdown table per frequency: the
correlation of V_x with the packing's realized mean diameter, the plain and the adjusted mean,
the median R^2 over the rho bins, and the core-seconds to reach a standard error of V_x of
2e-4 m/s without and with the adjustment.

    tools/size_control.py [--seeds 32] [--out DIR] [--beltsim target/debug/beltsim]
                          [--set KEY=VALUE ...] [--code beltsim|lammps] F [F ...]

Runs already in DIR are reused. A frequency given as F:N uses N seeds (e.g. 40:64), and prints
the difference of the adjusted and the plain mean in combined standard errors. `--set` passes
scene keys to every run-one (and names the runs' folders after them).

`--code lammps` runs the same ensemble in LAMMPS instead (tools/lammps: the paper's scene in
the belt frame, the belt an infinitely heavy wall, so compare with
`--set belt.wall_mass=infinite`): per seed, tools/lammps/packing.awk draws the diameters and
the lattice, settle.in settles it and shake.in shakes it for the scene's 45 + 45 cycles and
averages V_x. LAMMPS gives no density profile, so the rho column stays empty.

A second table gives V_x's correlation with each realized size moment (mean of d, d^2, d^3) and
the R^2 of all three together. `--stratified` also runs every seed with
`particles.size_draw = "stratified"` and compares that ensemble's plain mean and spread with the
independent draws' adjusted mean: the bias of stratification, and the core time it saves.
"""
import argparse
import csv
import json
import math
import os
import shutil
import statistics as st
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def t_one_sigma(dof):
    """Student-t quantile of 0.8413 in units of the normal sigma (as beltsim-stats)."""
    table = {1: 1.8373, 2: 1.3213, 3: 1.1969, 4: 1.1417, 5: 1.1105, 6: 1.0906, 8: 1.0665,
             10: 1.0526, 30: 1.0170}
    return table.get(dof, 1 + 0.5 / dof + 0.25 / dof / dof)


def run(beltsim, out, f, seed, sets):
    tag = "".join(f"-{kv}" for kv in sets)
    d = out / f"f{f}{tag}-s{seed}"
    if (d / "result.json").exists():
        return d
    extra = [a for kv in sets for a in ("--set", kv)]
    subprocess.run([beltsim, "run-one", str(ROOT / "configs/paper/scenes/default.toml"),
                    "--seed", str(seed), "--set", f"belt.frequency_hz={f}", *extra,
                    "--out", str(d), "--quiet"], check=True, stdout=subprocess.DEVNULL)
    return d


LAMMPS_DIR = ROOT / "tools/lammps"


def lammps(lmp, script, **var):
    """Runs tools/lammps/SCRIPT serially with the given -var's; returns its output."""
    args = [lmp, "-nocite", "-log", "none", "-var", "lammps_dir", str(LAMMPS_DIR)]
    for k, v in var.items():
        args += ["-var", k, str(v)]
    return subprocess.run(args + ["-in", str(LAMMPS_DIR / script)], check=True, text=True,
                          stdin=subprocess.DEVNULL, capture_output=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"}).stdout


def run_lammps(lmp, out, f, seed):
    """One LAMMPS seed (200 discs, L = 20 <d>, 45 + 45 cycles); writes d/lammps.json."""
    d = out / f"lammps-f{f}-s{seed}"
    if (d / "lammps.json").exists():
        return d
    d.mkdir(parents=True, exist_ok=True)
    lattice = d / "lattice.data"
    with open(lattice, "w") as fh:
        subprocess.run(["awk", "-v", "n=200", "-v", "width=20", "-v", f"seed={seed}", "-f",
                        str(LAMMPS_DIR / "packing.awk")], check=True, stdout=fh)
    t0 = time.perf_counter()
    lammps(lmp, "settle.in", data=lattice, out=d / "packed.data", settle_max=5, f=f)
    shaken = lammps(lmp, "shake.in", data=d / "packed.data", warm=45, cycles=45, measure=1, f=f)
    wall = time.perf_counter() - t0
    vx = next(float(line.split()[2]) for line in shaken.splitlines()
              if line.startswith("MEASURED"))
    json.dump(dict(vx=vx, wall=wall), open(d / "lammps.json", "w"))
    return d


def load(d):
    if (d / "lammps.json").exists():
        lines = (d / "lattice.data").read_text().split("Atoms # sphere")[1].split("\n")
        ds = [float(line.split()[2]) / 1.0e-3 for line in lines if line.strip()]
        r = json.load(open(d / "lammps.json"))
        return dict(vx=r["vx"], wall=r["wall"], rho=None, **moments(ds))
    r = json.load(open(d / "result.json"))
    ds = [float(x["diameter_m"]) for x in csv.DictReader(open(d / "snapshots.csv"))
          if x["snapshot"] == "0"]
    mean_d = r["scene"]["particles"]["mean_diameter_m"]
    rho = [float(x["rho_per_d2"]) for x in csv.DictReader(open(d / "profiles.csv"))]
    return dict(vx=r["vx"]["mean_m_s"], wall=r["wall_time_s"], rho=rho,
                **moments([x / mean_d for x in ds]))


def moments(ds):
    """The realized size moments of a packing (diameters in <d>): mean of d, d^2 and d^3."""
    n = len(ds)
    return dict(x=sum(ds) / n, x2=sum(d * d for d in ds) / n, x3=sum(d ** 3 for d in ds) / n)


def r_squared(cols, ys):
    """R^2 of the least-squares fit of ys on the columns (with an intercept)."""
    n, p = len(ys), len(cols)
    cs = [[c - st.mean(col) for c in col] for col in cols]
    yc = [y - st.mean(ys) for y in ys]
    a = [[sum(u * v for u, v in zip(ci, cj)) for cj in cs] + [sum(u * v for u, v in zip(ci, yc))]
         for ci in cs]
    for i in range(p):  # Gauss-Jordan on the normal equations
        k = max(range(i, p), key=lambda r: abs(a[r][i]))
        a[i], a[k] = a[k], a[i]
        for r in range(p):
            if r != i:
                m = a[r][i] / a[i][i]
                a[r] = [x - m * y for x, y in zip(a[r], a[i])]
    b = [a[i][p] / a[i][i] for i in range(p)]
    res = [y - sum(bj * c[k] for bj, c in zip(b, cs)) for k, y in enumerate(yc)]
    r2 = 1 - sum(e * e for e in res) / sum(y * y for y in yc)
    return r2, 1 - (1 - r2) * (n - 1) / (n - p - 1)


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


def ensemble(a, out, f, seeds, sets):
    """The loaded runs of seeds 1..seeds at f Hz (run where missing, two at a time)."""
    with ThreadPoolExecutor(2) as pool:
        if a.code == "lammps":
            one = lambda s: run_lammps(a.lmp, out, f, s)  # noqa: E731
        else:
            one = lambda s: run(a.beltsim, out, f, s, sets)  # noqa: E731
        dirs = list(pool.map(one, range(1, seeds + 1)))
    return [load(d) for d in dirs]


TARGET = 2e-4  # the standard error of V_x (m/s) whose core time the tables compare


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("freqs", nargs="+")
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--out", default="out/size-control")
    ap.add_argument("--beltsim", default=str(ROOT / "target/debug/beltsim"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--code", choices=["beltsim", "lammps"], default="beltsim")
    ap.add_argument("--lmp", default=shutil.which("lmp") or "lmp")
    ap.add_argument("--stratified", action="store_true",
                    help="also run every seed with particles.size_draw=stratified and compare")
    a = ap.parse_args()
    if a.code == "lammps" and (a.set or a.stratified):
        ap.error("--set and --stratified are beltsim's scene keys; LAMMPS runs tools/lammps as it is")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    main_rows, moment_rows, strat_rows, notes = [], [], [], []
    for spec in a.freqs:
        f, _, n = spec.partition(":")
        seeds = int(n) if n else a.seeds
        runs = ensemble(a, out, f, seeds, a.set)
        xs = [r["x"] for r in runs]
        vx = [r["vx"] for r in runs]
        v = fit(xs, vx)
        dense = []  # the rho bins with rho > 0.1, each across the seeds
        for k in range(len(runs[0]["rho"] or [])):
            yk = [r["rho"][k] for r in runs]
            if st.mean(yk) > 0.1 and st.pstdev(yk) > 0:
                dense.append(yk)
        r2s = [fit(xs, yk)["r"] ** 2 for yk in dense]
        wall = st.mean(r["wall"] for r in runs)
        n_plain = (v["sd"] / TARGET) ** 2
        n_cv = (v["sd_res"] / TARGET) ** 2 + 2  # two degrees of freedom go to the fit
        rho_r2 = f"{st.median(r2s):.2f}" if r2s else "-"
        main_rows.append(
            f"| {f} | {seeds} | {v['r']:+.2f} | {v['r'] ** 2:.2f} | {v['plain']:.5f} ± "
            f"{v['plain_sem']:.5f} | {v['mean']:.5f} ± {v['sem']:.5f} | {rho_r2} | "
            f"{wall:.2f} | {n_plain * wall:.0f} | {n_cv * wall:.0f} | {n_plain / n_cv:.2f} |")
        comb = math.hypot(v["sem"], v["plain_sem"])
        notes.append(f"{f} Hz, {seeds} seeds: adjusted - plain = {v['mean'] - v['plain']:+.5f} m/s "
                     f"= {(v['mean'] - v['plain']) / comb:+.2f} combined standard errors")
        cols = [xs, [r["x2"] for r in runs], [r["x3"] for r in runs]]
        rs = [fit(c, vx)["r"] for c in cols]
        r2, r2_adj = r_squared(cols, vx)
        rho_r2s = [r_squared(cols, yk) for yk in dense]  # against the three moments together
        rho_moments = (f"{st.median(a for a, _ in rho_r2s):.2f} | "
                       f"{st.median(b for _, b in rho_r2s):+.2f}") if rho_r2s else "- | -"
        moment_rows.append(f"| {f} | {seeds} | {rs[0]:+.2f} | {rs[1]:+.2f} | {rs[2]:+.2f} | "
                           f"{r2:.2f} | {r2_adj:+.2f} | {rho_moments} |")
        if a.stratified:
            strat = ensemble(a, out, f, seeds, a.set + ["particles.size_draw=stratified"])
            sv = [r["vx"] for r in strat]
            s_mean, s_sd = st.mean(sv), st.stdev(sv)
            s_sem = s_sd / math.sqrt(len(sv))
            # The draw does not change what a run costs: one pooled core time per run for
            # the three estimators, so that the machine's drift does not enter their ratios.
            pooled = st.mean(r["wall"] for r in runs + strat)
            diff = s_mean - v["mean"]
            n_strat = (s_sd / TARGET) ** 2
            strat_rows.append(
                f"| {f} | {seeds} + {seeds} | {v['plain']:.5f} ± {v['plain_sem']:.5f} | "
                f"{v['mean']:.5f} ± {v['sem']:.5f} | {s_mean:.5f} ± {s_sem:.5f} | "
                f"{diff:+.5f} ({diff / math.hypot(s_sem, v['sem']):+.2f}) | "
                f"{v['sd']:.5f} / {s_sd:.5f} | {n_plain * pooled:.0f} | {n_cv * pooled:.0f} | "
                f"{n_strat * pooled:.0f} | {n_plain / n_strat:.2f} |")
    print("| f [Hz] | seeds | r(V_x, mean d) | R^2 | V_x plain [m/s] | V_x adjusted [m/s] | "
          "median R^2, rho bins > 0.1 | core-s per run | core-s to 2e-4 m/s, plain | adjusted | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(main_rows))
    for n in notes:
        print(n)
    print()
    print("V_x against each size moment (with m ~ d^2, the mean mass is the mean of d^2), and the "
          "share of its variance that all three explain together:")
    print()
    print("| f [Hz] | seeds | r(V_x, mean d) | r(V_x, mean d^2) | r(V_x, mean d^3) | "
          "R^2 on (d, d^2, d^3) | adjusted R^2 | median R^2 of the rho bins > 0.1 on (d, d^2, d^3) "
          "| adjusted |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(moment_rows))
    if strat_rows:
        print()
        print("| f [Hz] | seeds (independent + stratified) | V_x independent, plain [m/s] | "
              "independent, adjusted | stratified, plain | stratified - adjusted (comb. s.e.) | "
              "sd per seed, independent / stratified | core-s to 2e-4 m/s: plain | adjusted | "
              "stratified | plain / stratified |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        print("\n".join(strat_rows))


if __name__ == "__main__":
    sys.exit(main())
