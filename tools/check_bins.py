#!/usr/bin/env python3
"""Check the profile heights of a study's Rerun recording (rerun-sdk 0.36.3) against its plan and
results: every point's rho profile lies at the bin centres (k + 1/2) * bin_width_d of plan.json,
the first at bin_width_d / 2, and at the heights of the point's rho rows in results.csv.

    check_bins.py STUDY_DIR [--width W]

--width also requires the plan's bin width to be W (in <d>). Exits 0 with a one-line summary, or
1 naming what is wrong.
"""
import csv
import json
import re
import sys
from pathlib import Path

import pyarrow as pa
from rerun.experimental import RrdReader


def fail(msg):
    print(f"check_bins: {msg}", file=sys.stderr)
    sys.exit(1)


def unit_of(timeline):
    """<d> per step of a height timeline named `z [<d>]` or `z [0.01 <d>]`."""
    m = re.search(r"\[(?:([0-9.eE+-]+) )?<d>\]", timeline)
    if not m:
        fail(f"the profile timeline {timeline!r} is not a height in <d>")
    return float(m.group(1)) if m.group(1) else 1.0


def main():
    if len(sys.argv) < 2:
        fail("usage: check_bins.py STUDY_DIR [--width W]")
    study = Path(sys.argv[1])
    plan = json.loads((study / "plan.json").read_text())
    width = plan["bin_width_d"]
    if "--width" in sys.argv[2:]:
        want = float(sys.argv[sys.argv.index("--width") + 1])
        if abs(width - want) > 1e-12:
            fail(f"plan.json has bins of {width} <d>, expected {want}")
    rows = list(csv.DictReader(open(study / "results.csv")))
    csv_z = {}
    for r in rows:
        if r["observable"] == "rho":
            csv_z.setdefault(int(r["point"]), []).append(float(r["z_d"]))

    chunks = list(RrdReader(str(study / "study.rrd")).stream().to_chunks())
    checked = 0
    for p, want_z in sorted(csv_z.items()):
        entity = f"/profiles/rho/point_{p:03d}/mean"
        heights = set()
        for c in chunks:
            if c.entity_path != entity:
                continue
            rb = c.to_record_batch()
            tls = [t for t in c.timeline_names if t.startswith("z ")]
            if not tls or "Scalars:scalars" not in rb.schema.names:
                continue
            step = unit_of(tls[0])
            heights.update(v * step for v in rb.column(tls[0]).cast(pa.int64()).to_pylist())
        if not heights:
            fail(f"{entity}: no profile on a height timeline in the recording")
        z = sorted(heights)
        if abs(z[0] - width / 2) > 1e-9:
            fail(f"point {p}: the recording's profile starts at z = {z[0]} <d>, the first bin's "
                 f"centre is {width / 2} <d> (bins of {width} <d>)")
        for zk in z:
            k = zk / width - 0.5
            if abs(k - round(k)) > 1e-6:
                fail(f"point {p}: the recording has a profile value at z = {zk} <d>, "
                     f"not a centre of bins of {width} <d>")
        if len(z) != len(want_z) or any(abs(a - b) > 1e-9 for a, b in zip(z, sorted(want_z))):
            fail(f"point {p}: profile heights {z[:4]}... ({len(z)}) in the recording, "
                 f"{sorted(want_z)[:4]}... ({len(want_z)}) in results.csv")
        checked += 1
    if checked == 0:
        fail("results.csv has no rho rows")
    print(f"bins ok ({study.name}): {checked} points' profiles at the centres of bins of {width} <d>"
          f" (first z = {width / 2}), as in results.csv")


if __name__ == "__main__":
    main()
