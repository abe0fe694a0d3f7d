#!/usr/bin/env python3
"""Module import graph of each crate in crates/: prints every `use crate::` / `use super::`
edge between the crate's own modules, any import circle, and every source file over a line
limit. Exit status 1 when a circle or an oversized file is found.

    tools/module_graph.py [--max-lines 700] [--edges]
"""
import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent / "crates"


def module_of(src: pathlib.Path, f: pathlib.Path) -> str:
    rel = f.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] in ("lib", "main", "mod"):
        parts = parts[:-1]
    return "::".join(parts) or "crate"


def edges_of(src: pathlib.Path):
    mods = {module_of(src, f): f for f in src.rglob("*.rs")}
    edges = set()
    for m, f in mods.items():
        text = f.read_text()
        # Only the file's own code: drop `#[cfg(test)] mod tests { ... }` at the end.
        cut = text.find("#[cfg(test)]")
        if cut >= 0:
            text = text[:cut]
        for path in re.findall(r"\buse\s+((?:crate|super)(?:::\w+)+)", text):
            parts = path.split("::")
            if parts[0] == "super":
                base = m.split("::")[:-1]
                parts = base + parts[1:]
            else:
                parts = parts[1:]
            # The longest prefix that names a module of the crate.
            target = None
            for k in range(len(parts), 0, -1):
                cand = "::".join(parts[:k])
                if cand in mods:
                    target = cand
                    break
            if target and target != m and not m.startswith(target + "::"):
                edges.add((m, target))
    return mods, edges


def cycles(nodes, edges):
    graph = {n: [] for n in nodes}
    for a, b in edges:
        graph.setdefault(a, []).append(b)
    found, state, stack = [], {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for t in graph.get(n, []):
            if state.get(t) == 1:
                found.append(stack[stack.index(t):] + [t])
            elif not state.get(t):
                visit(t)
        stack.pop()
        state[n] = 2

    for n in nodes:
        if not state.get(n):
            visit(n)
    return found


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-lines", type=int, default=700)
    ap.add_argument("--edges", action="store_true", help="print every edge")
    a = ap.parse_args()
    bad = False
    for crate in sorted(p for p in ROOT.iterdir() if (p / "src").is_dir()):
        src = crate / "src"
        mods, edges = edges_of(src)
        circ = cycles(sorted(mods), sorted(edges))
        big = [(f, n) for f in sorted(src.rglob("*.rs")) if (n := len(f.read_text().splitlines())) > a.max_lines]
        print(f"{crate.name}: {len(mods)} modules, {len(edges)} edges, {len(circ)} circles, "
              f"largest file {max(len(f.read_text().splitlines()) for f in mods.values())} lines")
        if a.edges:
            for e in sorted(edges):
                print(f"    {e[0]} -> {e[1]}")
        for c in circ:
            print("    circle: " + " -> ".join(c))
            bad = True
        for f, n in big:
            print(f"    {f.relative_to(ROOT.parent)}: {n} lines (limit {a.max_lines})")
            bad = True
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
