#!/usr/bin/env python3
"""Read a study's Rerun recording back with the Rerun SDK (rerun-sdk 0.36.3) and check it
against the study (plan.json, results.csv): the recording's entity paths, timelines and logged
values, and its blueprint store: the tabs in order, each view's class, origin and name.

    check_rrd.py STUDY_DIR [--rrd PATH] [--trajectories] [--obstacle]
    check_rrd.py --convergence OUT_DIR

--rrd checks another recording of the study (e.g. what a live viewer received) instead of
STUDY_DIR/study.rrd. --convergence checks OUT_DIR/convergence.rrd of `beltsim convergence`:
its series and a blueprint with one view per series group, opening on `sim_time`.
--obstacle: the scene has a fixed obstacle, which every point's snapshot and trajectories (with
--trajectories) must show, one disc at one place in both, among the discs and paths and with
none inside it; without it, no picture may have an obstacle.

Exits 0 with a one-line summary, or 1 naming what is wrong.
"""
import csv
import json
import math
import re
import sys
import uuid
from pathlib import Path

import pyarrow as pa
from rerun.experimental import RrdReader

TABS = ["Transport", "Profiles", "Runs", "Pictures", "Telemetry"]
TELEMETRY = ["accepted", "lost", "foreign", "malformed", "stale"]
POINTS_PER_PROFILE_VIEW = 4


def fail(msg):
    print(f"check_rrd: {msg}", file=sys.stderr)
    sys.exit(1)


def first(rb, column):
    """The first value of a component column of a one-row blueprint chunk, or None."""
    if column not in rb.schema.names:
        return None
    v = rb.column(column).to_pylist()[-1]
    return v[0] if isinstance(v, list) and v else v


def read_blueprint(reader):
    """Views and containers of the recording's blueprint, by blueprint entity path."""
    stores = reader.blueprints()
    if not stores:
        fail("the recording carries no blueprint")
    views, containers, panels = {}, {}, {}
    root = None
    for c in reader.stream(store=stores[-1]).to_chunks():
        rb = c.to_record_batch()
        path = c.entity_path
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            views.setdefault(path, {}).update({
                "class": first(rb, "ViewBlueprint:class_identifier"),
                "name": first(rb, "ViewBlueprint:display_name"),
                "origin": first(rb, "ViewBlueprint:space_origin"),
            })
        elif path.endswith("/ViewContents"):
            queries = rb.column("ViewContents:query").to_pylist()[-1]
            views.setdefault(path[: -len("/ViewContents")], {})["query"] = queries
        elif "ContainerBlueprint:container_kind" in rb.schema.names:
            containers[path] = {
                "kind": first(rb, "ContainerBlueprint:container_kind"),
                "name": first(rb, "ContainerBlueprint:display_name"),
                "contents": rb.column("ContainerBlueprint:contents").to_pylist()[-1],
            }
        elif "ViewportBlueprint:root_container" in rb.schema.names:
            root = "/container/" + str(uuid.UUID(bytes=bytes(first(rb, "ViewportBlueprint:root_container"))))
        elif "TimePanelBlueprint:timeline" in rb.schema.names:
            panels["timeline"] = first(rb, "TimePanelBlueprint:timeline")
    for v in views.values():
        v["contents"] = v.pop("query", ["$origin/**"])
    if root not in containers:
        fail(f"the blueprint's root container {root} is not in its store")
    return views, containers, root, panels


def views_under(path, views, containers):
    """Every view below container (or view) `path`, in layout order."""
    if path in views:
        return [views[path]]
    out = []
    for child in containers.get(path, {}).get("contents", []):
        out += views_under(child, views, containers)
    return out


def check_blueprint(reader, plan, x_timeline, z_timeline, want_traj):
    views, containers, root, panels = read_blueprint(reader)
    tabs = containers[root]
    if tabs["kind"] != 1:  # ContainerKind::Tabs
        fail(f"the root container is of kind {tabs['kind']}, not tabs")
    names = [containers.get(c, views.get(c, {})).get("name") or "" for c in tabs["contents"]]
    if [n.split(" ")[0] for n in names] != TABS:
        fail(f"tabs {names}, want {TABS} in this order")
    tab = {t: views_under(c, views, containers) for t, c in zip(TABS, tabs["contents"])}
    if panels.get("timeline") != x_timeline:
        fail(f"the blueprint opens on timeline {panels.get('timeline')!r}, not {x_timeline!r}")

    def find(t, cls, origin):
        hits = [v for v in tab[t] if v["class"] == cls and v["origin"] == origin]
        if not hits:
            fail(f"tab {t} has no {cls} view of {origin} (has "
                 f"{[(v['class'], v['origin']) for v in tab[t]]})")
        return hits

    headline = find("Transport", "TimeSeries", "/transport/vx")[0]
    if not headline["name"].startswith(f"V_x [mm/s] against {x_timeline}"):
        fail(f"the V_x view is named {headline['name']!r}: no unit or no swept axis")
    find("Transport", "TimeSeries", "/transport/running")
    n = len(plan["points"])
    for what, quantity in (("rho", "density rho [1/<d>²]"), ("ux", "u_x [mm/s]")):
        found = find("Profiles", "TimeSeries", f"/profiles/{what}")
        drawn = []
        for v in found:
            if not v["name"].startswith(f"{quantity} ± sem against the height {z_timeline}"):
                fail(f"profile view named {v['name']!r}")
            drawn += [int(m.group(1)) for q in v["contents"]
                      for m in [re.search(r"point_(\d+)", q)] if m]
            if len(v["contents"]) > POINTS_PER_PROFILE_VIEW:
                fail(f"{v['name']!r} draws {len(v['contents'])} points")
        if sorted(drawn) != list(range(n)):
            fail(f"the {what} views draw points {sorted(drawn)}, the study has {n}")
        panels_of = {p.get("panel") for p in plan["points"]}
        want = sum(math.ceil(sum(1 for p in plan["points"] if p.get("panel") == panel)
                             / POINTS_PER_PROFILE_VIEW) for panel in panels_of)
        if len(found) != want:
            fail(f"{len(found)} {what} views, want {want} (one per panel and group of points)")
    progress = find("Runs", "BarChart", "/runs/progress")[0]
    if f"{len(plan['runs'])} runs" not in progress["name"]:
        fail(f"the progress view {progress['name']!r} does not count the study's runs")
    find("Runs", "BarChart", "/runs/retries")
    for what in ("kinetic", "max_overlap", "energy_residual"):
        find("Runs", "TimeSeries", f"/runs/{what}")
    for p in range(n):
        find("Pictures", "2D", f"/pictures/point_{p:03}/snapshot")
        if want_traj:
            find("Pictures", "2D", f"/pictures/point_{p:03}/trajectories")
    find("Telemetry", "TimeSeries", "/runs/count")
    for name in TELEMETRY:
        find("Telemetry", "TimeSeries", f"/telemetry/{name}")
    spatial = [v for v in views.values() if v.get("class") == "2D"]
    for v in spatial:
        if not v["origin"].startswith("/pictures/"):
            fail(f"2D view {v['name']!r} shows {v['origin']}, which is no picture")
    return len(views)


def check_convergence(out):
    rrd = out / "convergence.rrd"
    reader = RrdReader(str(rrd))
    timelines = {}
    for c in reader.stream().to_chunks():
        timelines.setdefault(c.entity_path, set()).update(c.timeline_names)
    views, containers, root, panels = read_blueprint(reader)
    tabs = containers[root]
    names = [containers[c]["name"] for c in tabs["contents"]]
    if names != ["Statistical error", "Work-precision"]:
        fail(f"convergence tabs {names}")
    if panels.get("timeline") != "sim_time":
        fail(f"convergence.rrd opens on {panels.get('timeline')!r}, not sim_time")
    shown = {}
    for v in views.values():
        if v["class"] != "TimeSeries":
            fail(f"convergence view {v['name']!r} is a {v['class']} view")
        for q in v["contents"]:
            shown.setdefault(q.replace("+ ", "").replace("$origin", v["origin"]).rstrip("/**"),
                             []).append(v["name"])
    series = [p for p in timelines if p.startswith(("/statistical/", "/work_precision/"))]
    if not series:
        fail("convergence.rrd holds no series")
    for path in series:
        homes = [name for prefix, names in shown.items() for name in names
                 if path == prefix or path.startswith(prefix + "/")]
        if len(homes) != 1:
            fail(f"{path} is shown in {homes or 'no view'}; want exactly one")
        tl = re.search(r"timeline (\w+)", homes[0]).group(1)
        if tl not in timelines[path]:
            fail(f"{path} is not on timeline {tl}, which its view {homes[0]!r} names")
    print(f"rrd ok ({rrd.name}): {len(series)} series, each in one of {len(views)} views")


def check_obstacles(chunks, want, want_traj):
    """The fixed obstacle in the pictures: with `want`, one grey disc in every point's snapshot
    and (with `want_traj`) trajectories, at one place and size in both, in the discs' frame: no
    disc's centre and no point of a path inside it (contacts are soft, but no disc passes
    through), and some disc, or some path of a disc, within 0.25 <d> of touching it (the
    scenes stand it in the bed); without `want`, none. Returns the number of obstacle
    pictures."""
    def points(entity, column):
        batches = [c.to_record_batch() for c in chunks if c.entity_path == entity]
        batches = [b for b in batches if column in b.schema.names]
        return batches[-1].column(column).to_pylist()[-1] if batches else None

    snapshots = sorted({c.entity_path.rsplit("/", 1)[0] for c in chunks
                        if re.fullmatch(r"/pictures/point_\d{3}/snapshot/discs", c.entity_path)})
    found = sorted(c.entity_path for c in chunks if c.entity_path.endswith("/obstacle"))
    if not want:
        if found:
            fail(f"obstacle pictures {found} in a study without --obstacle")
        return 0
    if not snapshots:
        fail("--obstacle: the recording has no snapshot")
    count = 0
    for snap in snapshots:
        kinds = [(snap, "Points2D:positions")]
        traj = snap.rsplit("/", 1)[0] + "/trajectories"
        if want_traj:
            kinds.append((traj, "LineStrips2D:strips"))
        where = None
        for base, shape in kinds:
            pos = points(f"{base}/obstacle", "Points2D:positions")
            radii = points(f"{base}/obstacle", "Points2D:radii")
            if not pos or not radii or len(pos) != 1 or len(radii) != 1:
                fail(f"{base}/obstacle: want one disc, has positions {pos} and radii {radii}")
            (x, y), r = pos[0], radii[0]
            if not r > 0 or (where and max(abs(x - where[0]), abs(y - where[1]),
                                           abs(r - where[2])) > 1e-6):
                fail(f"{base}/obstacle at ({x}, {y}) radius {r}, the snapshot's at {where}")
            where = (x, y, r)
            if shape == "Points2D:positions":
                discs = points(f"{base}/discs", "Points2D:positions") or []
                rd = points(f"{base}/discs", "Points2D:radii") or []
                gaps = [(math.hypot(p - x, q - y) - r - a, math.hypot(p - x, q - y), (p, q))
                        for (p, q), a in zip(discs, rd)]
            else:
                gaps = [(math.hypot(p - x, q - y) - r - 0.5, math.hypot(p - x, q - y), (p, q))
                        for strip in points(f"{base}/paths", shape) or [] for p, q in strip]
            inside = [g for g in gaps if g[1] < r]
            if inside:
                fail(f"{base}: {len(inside)} disc centres inside the obstacle at ({x}, {y}) "
                     f"radius {r}, e.g. {inside[0][2]}")
            if not any(g[0] < 0.25 for g in gaps):
                fail(f"{base}: no disc within 0.25 <d> of the obstacle at ({x}, {y}) radius {r}, "
                     "which stands in the bed")
            count += 1
    return count


def main():
    if "--convergence" in sys.argv[1:2]:
        return check_convergence(Path(sys.argv[2]))
    if len(sys.argv) < 2:
        fail("usage: check_rrd.py STUDY_DIR [--rrd PATH] [--trajectories] [--obstacle]")
    study = Path(sys.argv[1])
    want_traj = "--trajectories" in sys.argv[2:]
    want_obstacle = "--obstacle" in sys.argv[2:]
    rrd = study / "study.rrd"
    if "--rrd" in sys.argv[2:]:
        rrd = Path(sys.argv[sys.argv.index("--rrd") + 1])
    plan = json.load(open(study / "plan.json"))
    rows = list(csv.DictReader(open(study / "results.csv")))
    vx = {int(r["point"]): r for r in rows if r["observable"] == "vx"}
    if not vx:
        fail("results.csv has no vx rows")
    axis = [k for k in rows[0].keys() if k not in
            ("point", "observable", "z_d", "mean", "sem", "mean_cv", "sem_cv",
                 "sem_within", "n", "samples")]

    reader = RrdReader(str(rrd))
    chunks = list(reader.stream().to_chunks())
    timelines, components = {}, {}
    for c in chunks:
        timelines.setdefault(c.entity_path, set()).update(c.timeline_names)
        components.setdefault(c.entity_path, set()).update(
            n for n in c.to_record_batch().schema.names if ":" in n)
    transport = timelines.get("/transport/vx/series_00/mean", set()) - {"point"}
    if len(transport) != 1:
        fail(f"/transport/vx/series_00/mean should be on `point` and one axis timeline, "
             f"has {timelines.get('/transport/vx/series_00/mean')}")
    x_tl = transport.pop()
    z_tl = next(iter(timelines.get("/profiles/rho/point_000/mean", {"?"})))

    required = {
        "/transport/vx/series_00/mean": {"point", x_tl},
        "/transport/vx/series_00/plus_sem": {"point", x_tl},
        "/transport/vx/series_00/minus_sem": {"point", x_tl},
        "/transport/running/point_000": {"wall_time", x_tl},
        "/profiles/rho/point_000/mean": {z_tl},
        "/profiles/ux/point_000/plus_sem": {z_tl},
        "/runs/progress": set(),
        "/runs/failed": set(),
        "/runs/retries": set(),
        "/runs/kinetic/run_00000": {"wall_time", "sim_time"},
        "/runs/max_overlap/run_00000": {"wall_time", "sim_time"},
        "/runs/energy_residual/run_00000": {"sim_time"},
        "/pictures/point_000/snapshot/discs": set(),
        "/pictures/point_000/snapshot/belt": set(),
        "/runs/count/done": {"wall_time"},
    }
    required.update({f"/telemetry/{n}": {"wall_time"} for n in TELEMETRY})
    if want_traj:
        required["/pictures/point_000/trajectories/paths"] = set()
    for path, tls in required.items():
        if path not in timelines:
            fail(f"entity {path} missing (have {len(timelines)} entities)")
        if not tls <= timelines[path]:
            fail(f"entity {path} lacks timelines {tls - timelines[path]} (has {timelines[path]})")
    if "log_time" in set().union(*timelines.values()):
        fail("the automatic log_time timeline should be off")
    # No plot in a 2D space: spatial archetypes only under pictures/, scalars never there.
    for path, comps in components.items():
        spatial = any(c.startswith(("Points2D:", "LineStrips2D:")) for c in comps)
        if spatial != path.startswith("/pictures/") and (spatial or any(
                c.startswith("Scalars:") for c in comps)):
            fail(f"entity {path} ({sorted(comps)}) mixes a plot with a picture")
        if path.startswith("/pictures/") and timelines[path]:
            fail(f"picture {path} is on timelines {timelines[path]}; it should be static")

    def by_point(side):
        """Every value logged for each point on the V_x curve, over all series."""
        out = {}
        for c in chunks:
            if not (c.entity_path.startswith("/transport/vx/") and c.entity_path.endswith(side)):
                continue
            rb = c.to_record_batch()
            if "point" not in rb.schema.names or "Scalars:scalars" not in rb.schema.names:
                continue  # the static series styling
            for p, x, v in zip(rb.column("point").to_pylist(),
                               rb.column(x_tl).cast(pa.int64()).to_pylist(),
                               rb.column("Scalars:scalars").to_pylist()):
                out.setdefault(p, []).append((x, v[0] * 1e-3))
        return out

    means, uppers = by_point("/mean"), by_point("/plus_sem")
    scale = None
    for p, r in vx.items():
        if len(means.get(p, [])) != 1:
            fail(f"point {p}: {len(means.get(p, []))} V_x values on the curve, want one (logged "
                 "once, when the point's last run ends)")
        x, m_rrd = means[p][0]
        m = float(r["mean"])
        if abs(m_rrd - m) > 1e-9 * max(abs(m), 1e-9):
            fail(f"point {p}: V_x {m_rrd} m/s in the recording, {m} in results.csv")
        if r["sem"]:
            s = float(r["sem"])
            if abs(uppers[p][0][1] - (m + s)) > 1e-9 * max(abs(m) + s, 1e-9):
                fail(f"point {p}: V_x + sem {uppers[p][0][1]} vs mean + sem {m + s}")
        if axis:
            a = float(r[axis[0]])
            if scale is None:
                scale = next((10 ** k for k in range(5) if abs(a * 10 ** k - round(a * 10 ** k)) < 1e-6), 1)
            if x != round(a * scale):
                fail(f"point {p}: at {x} on timeline {x_tl!r}, {axis[0]} = {a} (x {scale})")

    def last_static(entity):
        vals = [c.to_record_batch() for c in chunks if c.entity_path == entity]
        return vals[-1].column("BarChart:values").to_pylist()[-1] if vals else None

    done = [c for c in chunks if c.entity_path == "/runs/count/done"
            and "wall_time" in c.to_record_batch().schema.names]
    last = max(
        (w, v[0]) for c in done for w, v in zip(
            c.to_record_batch().column("wall_time").cast(pa.int64()).to_pylist(),
            c.to_record_batch().column("Scalars:scalars").to_pylist()))
    runs = sum(int(r["n"]) for r in vx.values())
    if int(last[1]) != runs:
        fail(f"runs/count/done ends at {last[1]}, results.csv counts {runs} runs")
    progress = last_static("/runs/progress")
    if not progress or "buffer" not in progress[0]:
        fail("runs/progress holds no bar chart")
    bars = progress[0]["buffer"]
    if len(bars) != len(plan["runs"]) or sum(1 for b in bars if b == 1.0) != runs:
        fail(f"runs/progress ends with {bars}: want {len(plan['runs'])} bars, {runs} of them at 1")
    n_obstacles = check_obstacles(chunks, want_obstacle, want_traj)
    n_views = check_blueprint(reader, plan, x_tl, z_tl, want_traj)
    print(f"rrd ok ({rrd.name}): {len(chunks)} chunks, {len(timelines)} entities, {len(vx)} points "
          f"and {runs} runs checked against results.csv; blueprint: {n_views} views in tabs "
          f"{', '.join(TABS)}, opening on {x_tl!r}; {n_obstacles} obstacle pictures")


if __name__ == "__main__":
    main()
