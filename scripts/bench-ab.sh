#!/usr/bin/env bash
# Lateness A/B of two builds of the networked executables (BENCHMARKS.md, "Lateness with and
# without"): the same loopback run (delay-proxy, slave, master; the nodes with a fresh key, the
# proxy without one) with the binaries of A, then of B, alternating A B A B ..., then one line
# per run and the median per build of each node's tick lateness percentiles and overruns.
#
#   scripts/bench-ab.sh <bin_dir_A> <bin_dir_B> [rounds] [duration_s] [out_dir] [scenario_A] [scenario_B]
#
# A bin dir holds `master`, `slave` and `delay-proxy` (e.g. target/release of a worktree of an
# older commit); each build reads its own scenario file (default: configs/comparison.toml of
# this checkout for both). Environment: PORT_BASE (default 47300; four UDP ports from it), RATE_HZ
# (the nodes' --rate-hz; default the scenario's), PROXY_BIN (a bin dir whose `delay-proxy` both
# builds use, so that only the nodes differ; default: each build's own), PLANT_B=mujoco (B's
# slave drives its robot in MuJoCo through the plant bridge: scripts/mujoco_plant.py serving
# PLANT_MODEL, default robots/phantom-1.5a.xml, on port PORT_BASE+4, with PYTHON, default
# target/venv/bin/python; A and B may then be the same build: lateness with and without an
# external plant, and B's bridge round trip). Needs root for SCHED_FIFO.
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 <bin_dir_A> <bin_dir_B> [rounds] [duration_s] [out_dir] [scenario_A] [scenario_B]" >&2
    exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
bin_a=$1
bin_b=$2
rounds=${3:-3}
duration=${4:-30}
out=${5:-$root/runs/bench-ab}
scen_a=${6:-$root/configs/comparison.toml}
scen_b=${7:-$scen_a}
base=${PORT_BASE:-47300}
for b in "$bin_a" "$bin_b"; do
    for exe in master slave delay-proxy; do
        [ -x "$b/$exe" ] || { echo "$0: no executable $b/$exe" >&2; exit 2; }
    done
done
rate_args=()
[ -n "${RATE_HZ:-}" ] && rate_args=(--rate-hz "$RATE_HZ")
mkdir -p "$out"
key="$out/link.key"
rm -f "$key"
(umask 077 && head -c 32 /dev/urandom >"$key")
ncpu=$(nproc 2>/dev/null || echo 1)
cpu_slave=$(( ncpu > 1 ? 1 : 0 ))

py=${PYTHON:-$root/target/venv/bin/python}
plant_model=${PLANT_MODEL:-$root/robots/phantom-1.5a.xml}

# One run of the build in $1 with scenario $2 into directory $3; with $4 = mujoco, the slave's
# robot in MuJoCo.
run_one() {
    local bin=$1 scenario=$2 dir=$3 plant=${4:-}
    local proxy_bin=${PROXY_BIN:-$bin}
    mkdir -p "$dir"
    local plant_args=() plant_pid=
    if [ "$plant" = mujoco ]; then
        local q0 rate
        q0=$("$py" -c 'import sys, tomllib; print(",".join(str(x) for x in tomllib.load(open(sys.argv[1], "rb"))["slave"]["initial_q_rad"]))' "$scenario")
        rate=${RATE_HZ:-$("$py" -c 'import sys, tomllib; print(tomllib.load(open(sys.argv[1], "rb"))["rate_hz"])' "$scenario")}
        "$py" "$root/scripts/mujoco_plant.py" "$plant_model" --listen "127.0.0.1:$((base + 4))" --rate-hz "$rate" \
            --q0 "$q0" --once --quiet >"$dir/plant.log" 2>&1 &
        plant_pid=$!
        plant_args=(--plant "external:127.0.0.1:$((base + 4))")
    fi
    local start_ms=$(( $(date +%s%3N) + 1500 ))
    "$proxy_bin/delay-proxy" "$scenario" \
        --listen-master "127.0.0.1:$((base + 2))" --listen-slave "127.0.0.1:$((base + 3))" \
        --master "127.0.0.1:$base" --slave "127.0.0.1:$((base + 1))" \
        --out "$dir/proxy" --rt try --start-at-unix-ms "$start_ms" >"$dir/proxy.log" 2>&1 &
    local proxy_pid=$!
    "$bin/slave" "$scenario" --bind "127.0.0.1:$((base + 1))" --peer "127.0.0.1:$((base + 3))" \
        --out "$dir/slave" --duration "$duration" --rt try --cpu "$cpu_slave" \
        --start-at-unix-ms "$start_ms" --key-file "$key" "${rate_args[@]}" "${plant_args[@]}" >"$dir/slave.log" 2>&1 &
    local slave_pid=$!
    "$bin/master" "$scenario" --bind "127.0.0.1:$base" --peer "127.0.0.1:$((base + 2))" \
        --out "$dir/master" --duration "$duration" --rt try --cpu 0 \
        --start-at-unix-ms "$start_ms" --key-file "$key" "${rate_args[@]}" >"$dir/master.log" 2>&1 &
    local master_pid=$!
    local status=0
    wait "$master_pid" || { echo "master exited with $? (see $dir/master.log)" >&2; status=1; }
    wait "$slave_pid" || { echo "slave exited with $? (see $dir/slave.log)" >&2; status=1; }
    sleep 0.7
    kill -TERM "$proxy_pid" 2>/dev/null || true
    wait "$proxy_pid" || true
    if [ -n "$plant_pid" ]; then
        kill -TERM "$plant_pid" 2>/dev/null || true
        wait "$plant_pid" 2>/dev/null || true
    fi
    return $status
}

for i in $(seq 1 "$rounds"); do
    for label in A B; do
        if [ "$label" = A ]; then bin=$bin_a; scen=$scen_a; else bin=$bin_b; scen=$scen_b; fi
        dir="$out/$i-$label"
        echo "== round $i, $label ($bin), load average $(cut -d' ' -f1-3 /proc/loadavg)"
        cut -d' ' -f1-3 /proc/loadavg >"$dir.loadavg" 2>/dev/null || true
        plant=
        [ "$label" = B ] && plant=${PLANT_B:-}
        run_one "$bin" "$scen" "$dir" "$plant"
    done
done

python3 - "$out" "$rounds" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
keys = ["p50", "p99", "p999", "max"]
rows = {"A": [], "B": []}
print("| run | side | lateness p50 (us) | p99 | p99.9 | max | overruns | ticks |")
print("|---|---|---|---|---|---|---|---|")
for i in range(1, rounds + 1):
    for label in "AB":
        for side in ["master", "slave"]:
            s = json.load(open(f"{out}/{i}-{label}/{side}/summary.json"))
            lat = s["tick_lateness_us"]
            rows[label].append((side, [lat[k] for k in keys], s["overruns"]))
            cells = " | ".join(f"{lat[k]:.1f}" for k in keys)
            print(f"| {i}-{label} | {side} | {cells} | {s['overruns']} | {s['ticks']} |")
print()
print("| build | side | median p50 (us) | median p99 | median p99.9 | median max | overruns (sum) |")
print("|---|---|---|---|---|---|---|")
for label in "AB":
    for side in ["master", "slave"]:
        runs = [r for r in rows[label] if r[0] == side]
        med = [statistics.median(r[1][k] for r in runs) for k in range(4)]
        cells = " | ".join(f"{m:.1f}" for m in med)
        print(f"| {label} | {side} | {cells} | {sum(r[2] for r in runs)} |")
trips = []
for i in range(1, rounds + 1):
    for label in "AB":
        p = json.load(open(f"{out}/{i}-{label}/slave/summary.json")).get("plant")
        if p:
            trips.append((f"{i}-{label}", p))
if trips:
    print()
    print("| run | bridge round trip p50 (us) | p99 | p99.9 | max | commands | replies | missing | late | losses |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run, p in trips:
        r = p["round_trip_us"]
        print(f"| {run} | {r['p50']:.1f} | {r['p99']:.1f} | {r['p999']:.1f} | {r['max']:.1f} | {p['commands_sent']} | "
              f"{p['replies']} | {p['missing']} | {p['late']} | {p['losses']} |")
PY
echo "(A = $bin_a, B = $bin_b, proxy ${PROXY_BIN:-of each build}, $rounds rounds of ${duration} s; files in $out)"
