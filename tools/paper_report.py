#!/usr/bin/env python3
"""Numbers behind docs/REPRODUCTION.md, from the output folders of the paper's studies.

    tools/paper_report.py [OUT]      (default OUT = out/paper; one folder per study, as
                                      `beltsim run configs/paper/NAME.toml --out OUT/NAME`)

Prints markdown tables: each checkable claim of MODEL.md with the measured values (ensemble mean
+- standard error across seeds, n seeds). Studies whose folder is missing are skipped with a note.
"""

import json
import math
import sys
from pathlib import Path

OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "out/paper")


def load(name):
    d = OUT / name
    try:
        res = json.loads((d / "results.json").read_text())
        plan = json.loads((d / "plan.json").read_text())
    except OSError:
        print(f"\n(no results for {name} in {d})")
        return None
    return res, plan


def rows(res, point, obs):
    return [r for r in res["rows"] if r["point"] == point and r["observable"] == obs]


def vx(res, point):
    r = rows(res, point, "vx")
    if not r:
        return float("nan"), float("nan"), 0
    return r[0]["mean"], r[0]["sem"], r[0]["n"]


def prof(res, point, obs):
    rs = sorted(rows(res, point, obs), key=lambda r: r["z_d"])
    return [(r["z_d"], r["mean"], r["sem"]) for r in rs]


def fmt(m, s):
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "-"
    if s is None:  # one run: no error bar
        return f"{m:.4f} (one run)"
    return f"{m:.4f} +- {s:.4f}"


def label(plan, p):
    pt = plan["points"][p]
    labels = [l for l in pt.get("labels", []) if l]
    if labels:
        return " ".join(labels)
    return " ".join(f"{k.split('.')[-1]}={v}" for k, v in pt["coords"])


def point_of(plan, **want):
    """First point whose coordinates match want (key suffix -> value text)."""
    for p in plan["points"]:
        ok = True
        for k, v in want.items():
            hit = [c for c in p["coords"] if c[0].endswith(k)]
            if not hit or abs(float(hit[0][1]) - v) > 1e-9:
                ok = False
        if ok:
            return p["index"]
    return None


def vx_grid(res, plan, row_key, head, col_key, cols, col_names, cell=None, extra=None):
    """V_x table: one row per value of the first axis (`row_key`), one column per value in
    `cols` of `col_key`; `cell(m, s, n, row, col)` formats a cell, `extra(row)` adds a column."""
    cell = cell or (lambda m, s, n, row, col: fmt(m, s))
    rows = sorted({float(p["coords"][0][1]) for p in plan["points"]})
    lead = f"| {head} | " + ("" if extra is None else "Gamma | ")
    print(lead + " | ".join(col_names) + " |")
    print("|---|" + ("" if extra is None else "---|") + "---|" * len(cols))
    for r in rows:
        cells = []
        for c in cols:
            m, s, n = vx(res, point_of(plan, **{row_key: r, col_key: c}))
            cells.append(cell(m, s, n, r, c))
        mid = "" if extra is None else f"{extra(r)} | "
        print(f"| {r:g} | {mid}" + " | ".join(cells) + " |")


def fig1a():
    got = load("fig1a")
    if not got:
        return
    res, plan = got
    print("\n### Fig. 1a: V_x(f) [m/s] for three angles\n")
    freqs = sorted({float(p["coords"][0][1]) for p in plan["points"]})
    vx_grid(
        res,
        plan,
        "frequency_hz",
        "f [Hz]",
        "angle_rad",
        [1.0471975511965976, 0.7853981633974483, 0.5235987755982988],
        [f"alpha = {n}" for n in ["pi/3", "pi/4", "pi/6"]],
        cell=lambda m, s, n, f, a: fmt(m, s) + ("" if n == 8 else f" (n={n})"),
        extra=lambda f: f"{1e-3 * (2 * math.pi * f) ** 2 / 10.0:.2f}",
    )
    print(f"\nfailed runs: {res['failed_runs']}")


def fig1b():
    got = load("fig1b")
    if not got:
        return
    res, plan = got
    print("\n### Fig. 1b: V_x(f) [m/s] for three amplitudes (alpha = pi/4)\n")
    amps = [1.5, 1.0, 0.5]
    vx_grid(
        res,
        plan,
        "frequency_hz",
        "f [Hz]",
        "amplitude_z_d",
        amps,
        [f"A_z = {a} <d> (Gamma)" for a in amps],
        cell=lambda m, s, n, f, a: f"{fmt(m, s)} ({a * 1e-3 * (2 * math.pi * f) ** 2 / 10.0:.2f})",
    )
    got = load("fig1b-friction")
    if not got:
        return
    res, plan = got
    print("\n### Fig. 1b (points): V_x(f) [m/s] for three friction pairs (A_z = <d>)\n")
    freqs = sorted({float(p["coords"][0][1]) for p in plan["points"]})
    pairs = sorted({p["coords"][1][1] for p in plan["points"]}, key=lambda x: x)
    pts = {}
    for p in plan["points"]:
        pts[(float(p["coords"][0][1]), p["coords"][1][1])] = p["index"]
    print("| f [Hz] | " + " | ".join(f"(gamma, gamma_s) = {q}" for q in pairs) + " |")
    print("|---|" + "---|" * len(pairs))
    for f in freqs:
        print(f"| {f:g} | " + " | ".join(fmt(*vx(res, pts[(f, q)])[:2]) for q in pairs) + " |")


def fig1c():
    got = load("fig1c")
    if not got:
        return
    res, plan = got
    print("\n### Fig. 1c: V_x(gamma_s) [m/s] at 20 and 50 Hz\n")
    vx_grid(res, plan, "damping_shear_g", "gamma_s [g]", "frequency_hz", [20.0, 50.0], ["20 Hz", "50 Hz"])


def profile_table(name, title, obs, zs=(0.5, 1.5, 2.5, 4.5, 6.5, 8.5, 9.5, 10.5, 12.5, 15.5, 20.5)):
    got = load(name)
    if not got:
        return None
    res, plan = got
    print(f"\n### {title}\n")
    pts = [p["index"] for p in plan["points"]]
    print("| z [<d>] | " + " | ".join(label(plan, p) for p in pts) + " |")
    print("|---|" + "---|" * len(pts))
    profs = {p: {z: (m, s) for z, m, s in prof(res, p, obs)} for p in pts}
    for z in zs:
        cells = []
        for p in pts:
            m, s = profs[p].get(z, (float("nan"), float("nan")))
            cells.append("-" if m is None or math.isnan(m) else f"{m:.3f} +- {s:.3f}")
        print(f"| {z} | " + " | ".join(cells) + " |")
    # Summary: peak, height where rho falls below half its plateau.
    if obs == "rho":
        print()
        print("| point | peak rho | z where rho < peak/2 [<d>] | rho in [0,1] <d> | sum rho dz (= N/L) |")
        print("|---|---|---|---|---|")
        for p in pts:
            pr = prof(res, p, "rho")
            if not pr:
                print(f"| {label(plan, p)} | (no runs) | | | |")
                continue
            peak = max(m for _, m, _ in pr)
            half = next((z for z, m, _ in pr if z > 1 and m < 0.5 * peak), float("nan"))
            first = pr[0]
            total = sum(m for _, m, _ in pr)
            print(f"| {label(plan, p)} | {peak:.3f} | {half:g} | {first[1]:.3f} +- {first[2]:.3f} | {total:.2f} |")
    return res, plan


def collapse(name, title):
    """chi^2 per bin between each pair of profiles (a collapse within errors gives ~1)."""
    got = load(name)
    if not got:
        return
    res, plan = got
    pts = [p["index"] for p in plan["points"]]
    print(f"\n{title}: chi^2 per bin of rho(z) between points (z < 15 <d>):\n")
    print("| | " + " | ".join(label(plan, p) for p in pts) + " |")
    print("|---|" + "---|" * len(pts))
    for a in pts:
        pa = {z: (m, s) for z, m, s in prof(res, a, "rho")}
        cells = []
        for b in pts:
            pb = {z: (m, s) for z, m, s in prof(res, b, "rho")}
            c = [
                (pa[z][0] - pb[z][0]) ** 2 / (pa[z][1] ** 2 + pb[z][1] ** 2)
                for z in pa
                if z < 15 and z in pb and (pa[z][1] ** 2 + pb[z][1] ** 2) > 0
            ]
            cells.append(f"{sum(c) / max(len(c), 1):.1f}")
        print(f"| {label(plan, a)} | " + " | ".join(cells) + " |")


def vx_table(name, title):
    got = load(name)
    if not got:
        return
    res, plan = got
    print(f"\n### {title}\n")
    print("| point | V_x [m/s] | n |")
    print("|---|---|---|")
    for p in plan["points"]:
        m, s, n = vx(res, p["index"])
        print(f"| {label(plan, p['index'])} | {fmt(m, s)} | {n} |")
    if res["failed_runs"]:
        print(f"\nfailed runs: {res['failed_runs']}")


def fig6():
    got = load("fig6")
    if not got:
        return
    res, plan = got
    print("\n### Fig. 6: V_x(d_o) [m/s] with an obstacle at (L/2, A_z)\n")
    vx_grid(res, plan, "diameter_d", "d_o [<d>]", "frequency_hz", [80.0, 20.0], ["80 Hz", "20 Hz"])
    got = load("fig1a")
    if got:
        r1, p1 = got
        for f in (80.0, 20.0):
            p = point_of(p1, frequency_hz=f, angle_rad=0.7853981633974483)
            print(f"| none (fig1a, {f:g} Hz) | {fmt(*vx(r1, p)[:2])} | |")


def main():
    fig1a()
    fig1b()
    fig1c()
    profile_table("fig2a", "Fig. 2a: rho(z) [1/<d>^2] at 10, 20, 60, 80 Hz", "rho")
    profile_table("fig2b", "Fig. 2b: rho(z) at 60 Hz for four angles", "rho")
    collapse("fig2b", "Fig. 2b")
    profile_table("fig2c", "Fig. 2c: rho(z) at 80 Hz for three friction pairs", "rho")
    profile_table("fig3", "Fig. 3: u_x(z) [m/s]", "ux")
    vx_table("fig3", "Fig. 3: V_x of the profile points")
    profile_table("fig5", "Fig. 5: rho(z) of the snapshot scenes", "rho")
    vx_table("fig4", "Fig. 4: V_x of the trajectory scenes")
    fig6()
    vx_table("fig7", "Fig. 7: V_x with an obstacle of 1.5 <d>")
    got = load("choices")
    if got:
        res, plan = got
        print("\n### Uncertain readings flipped: V_x [m/s]\n")
        freqs = sorted({float(p["coords"][0][1]) for p in plan["points"]})
        choices = []
        for p in plan["points"]:
            l = [x for x in p.get("labels", []) if x]
            if l and l[-1] not in choices:
                choices.append(l[-1])
        print("| f [Hz] | " + " | ".join(choices) + " |")
        print("|---|" + "---|" * len(choices))
        for f in freqs:
            cells = []
            for c in choices:
                p = next(
                    q["index"]
                    for q in plan["points"]
                    if abs(float(q["coords"][0][1]) - f) < 1e-9 and c in q.get("labels", [])
                )
                cells.append(fmt(*vx(res, p)[:2]))
            print(f"| {f:g} | " + " | ".join(cells) + " |")
        print(f"\nfailed runs: {res['failed_runs']}")


if __name__ == "__main__":
    main()
