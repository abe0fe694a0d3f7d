#!/usr/bin/env bash
# The test command: formatting, lints and docs (warnings denied), the kernel's dependency rule,
# every test of the workspace, the Rerun recordings, a smoke run of the benchmark against LAMMPS
# (tools/bench_lammps.sh --quick) and a study on a real Slurm (tools/slurm_test.sh, which needs
# root). Run from anywhere; exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== cargo doc -D warnings: every crate's documentation builds, its links resolve"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

echo "== the physics kernel depends on no I/O, CLI or telemetry crate"
forbidden='^(iceoryx2|rerun|clap|bincode|toml|serde_json|rayon|anyhow)( |$)'
tree=$(cargo tree -p beltsim-physics -e normal --prefix none --locked | sed 's/ (.*//' | sort -u)
if echo "$tree" | grep -Eq "$forbidden"; then
    echo "beltsim-physics depends on: $(echo "$tree" | grep -E "$forbidden" | tr '\n' ' ')" >&2
    exit 1
fi
echo "ok: $(echo "$tree" | wc -l) crates in its tree, none of them forbidden"

echo "== one job per module: no import circle, no source file over 700 lines"
python3 tools/module_graph.py

echo "== headless Chromium for the report's browser test (crates/beltsim/tests/report.rs)"
if ! command -v chromium >/dev/null; then
    (apt-get update && apt-get install -y chromium) >/tmp/beltsim-chromium-install.log 2>&1 ||
        { cat /tmp/beltsim-chromium-install.log >&2; exit 1; }
fi
chromium --version

echo "== cargo test --workspace"
cargo test --workspace --locked

echo "== the study's Rerun recordings and their blueprints, read back by the Rerun SDK (rerun-sdk 0.36.3); with an obstacle (Fig. 7)"
if ! .venv/bin/python -c 'import rerun, sys; sys.exit(rerun.__version__ != "0.36.3")' 2>/dev/null; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3
fi
out=$(mktemp -d)
cargo run --locked --quiet -- run configs/quickstart.toml --profile quick --out "$out/quick" --quiet
.venv/bin/python tools/check_rrd.py "$out/quick" --trajectories
cargo run --locked --quiet -- run configs/paper/fig7.toml --profile quick --out "$out/fig7" --quiet
.venv/bin/python tools/check_rrd.py "$out/fig7" --trajectories --obstacle

echo "== profile heights at output.bin_width_d = 0.5 in the recordings of a local and a merged study"
cat >"$out/bins.toml" <<EOF
[study]
name = "bins"
scene = "$PWD/configs/paper/scenes/default.toml"
seeds = 2
set = ["protocol.transient_cycles=2", "protocol.average_cycles=4", "protocol.settle_max_s=0.3",
       "output.bin_width_d=0.5", "output.bin_count=60"]

[[axis]]
key = "belt.frequency_hz"
values = [20.0, 40.0]
EOF
cargo run --locked --quiet -- run "$out/bins.toml" --out "$out/bins" --quiet >/dev/null
.venv/bin/python tools/check_bins.py "$out/bins" --width 0.5
cargo run --locked --quiet -- run "$out/bins.toml" --out "$out/bins-shares" --share 0/2 --quiet >/dev/null
cargo run --locked --quiet -- run --share 1/2 --resume "$out/bins-shares" --quiet >/dev/null
cargo run --locked --quiet -- aggregate --quiet "$out/bins-shares" >/dev/null
.venv/bin/python tools/check_bins.py "$out/bins-shares" --width 0.5
cargo run --locked --quiet -- convergence configs/quickstart.toml --quick --out "$out/conv" --quiet >/dev/null
.venv/bin/python tools/check_rrd.py --convergence "$out/conv"
if command -v chromium >/dev/null; then
    echo "== the recording in the Rerun web viewer (headless Chromium, software WebGL)"
    .venv/bin/python tools/rrd_screenshot.py "$out/quick/study.rrd" "$out/quick.png"
else
    echo "== no chromium: the web viewer screenshot (tools/rrd_screenshot.py) is not taken"
fi

echo "== live streaming (--connect) to a real Rerun server, which saves what it receives"
port=$(.venv/bin/python -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
.venv/bin/rerun --bind 127.0.0.1 --port "$port" --save "$out/streamed.rrd" >"$out/server.log" 2>&1 &
server=$!
trap 'pkill -KILL -f -- "--save $out/streamed.rrd" 2>/dev/null || true; rm -rf "$out"' EXIT
for _ in $(seq 100); do
    grep -q "Listening for gRPC" "$out/server.log" 2>/dev/null && break
    sleep 0.1
done
cargo run --locked --quiet -- run configs/quickstart.toml --profile quick --out "$out/live" --quiet \
    --connect "rerun+http://127.0.0.1:$port/proxy"
sleep 1
# `.venv/bin/rerun` is a Python wrapper around the real binary: stop both, by their command line.
pkill -INT -f -- "--save $out/streamed.rrd" || true
for _ in $(seq 50); do kill -0 "$server" 2>/dev/null || break; sleep 0.1; done
pkill -KILL -f -- "--save $out/streamed.rrd" || true
.venv/bin/python tools/check_rrd.py "$out/live" --trajectories
.venv/bin/python tools/check_rrd.py "$out/live" --rrd "$out/streamed.rrd" --trajectories

echo "== the benchmark against LAMMPS, a smoke run: both codes on the paper's scene, their V_x and mean height within 15% (installs Debian's lammps when missing; needs root then)"
tools/bench_lammps.sh --quick

echo "== a study on a real Slurm, against a local run (installs slurm-wlm and munge; needs root)"
tools/slurm_test.sh
