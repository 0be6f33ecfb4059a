#!/usr/bin/env bash
# Real-time benchmarks of the networked system (BENCHMARKS.md, "Networked nodes"):
# runs cyclictest at the nodes' period and priority *during* a three-process run, then prints
# one table: node tick lateness next to cyclictest's, the proxy's release error, the latency the
# proxy adds beyond T(t), and each process's CPU share.
#
#   scripts/bench-realtime.sh [scenario.toml] [duration_s] [out_dir]
#
# Installs rt-tests (cyclictest) with apt-get when it is missing. Needs root for SCHED_FIFO.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
scenario=${1:-$root/configs/comparison.toml}
duration=${2:-30}
out=${3:-$root/runs/bench-realtime}
mkdir -p "$out"

if ! command -v cyclictest >/dev/null 2>&1; then
    echo "== installing rt-tests (cyclictest)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq rt-tests) >/dev/null
fi

period_us=2000
echo "== cyclictest -p 80 -i $period_us for ${duration}s, alongside the run"
cyclictest -m -q -p 80 -t 1 -i "$period_us" -D "$((duration + 2))" -h 20000 --histfile="$out/cyclictest.hist" \
    >"$out/cyclictest.log" 2>&1 &
cyclic_pid=$!
"$root/scripts/run-local.sh" "$scenario" "$duration" "$out/run" >"$out/run.log" 2>&1 || {
    echo "run-local.sh failed; see $out/run.log" >&2
    kill "$cyclic_pid" 2>/dev/null || true
    exit 1
}
wait "$cyclic_pid" || true

# Percentiles of cyclictest's histogram ("latency_us count" lines; overflows beyond the range
# are counted in "# Histogram Overflows").
read -r c50 c99 c999 cmax < <(awk '
    /^#/ { if ($0 ~ /Max Latencies/) { max = $NF + 0 } next }
    NF >= 2 { lat[n] = $1 + 0; cnt[n] = $2 + 0; total += $2; n++ }
    END {
        split("0.5 0.99 0.999", q, " ")
        for (k = 1; k <= 3; k++) {
            want = q[k] * total; s = 0; v = "-"
            for (i = 0; i < n; i++) { s += cnt[i]; if (s >= want) { v = lat[i]; break } }
            out[k] = v
        }
        print out[1], out[2], out[3], max
    }' "$out/cyclictest.hist")

j() { # json file, jq-like path with dots (numbers only)
    python3 - "$1" "$2" <<'PY' 2>/dev/null || echo "-"
import json, sys
v = json.load(open(sys.argv[1]))
for k in sys.argv[2].split('.'):
    v = v[k]
print(round(v, 2) if isinstance(v, float) else v)
PY
}
m="$out/run/master/summary.json"; s="$out/run/slave/summary.json"; p="$out/run/proxy/summary.json"
{
    echo "| measure | master | slave | proxy m->s | proxy s->m | cyclictest |"
    echo "|---|---|---|---|---|---|"
    echo "| tick lateness p50 (us) | $(j "$m" tick_lateness_us.p50) | $(j "$s" tick_lateness_us.p50) | | | $c50 |"
    echo "| tick lateness p99 (us) | $(j "$m" tick_lateness_us.p99) | $(j "$s" tick_lateness_us.p99) | | | $c99 |"
    echo "| tick lateness p99.9 (us) | $(j "$m" tick_lateness_us.p999) | $(j "$s" tick_lateness_us.p999) | | | $c999 |"
    echo "| tick lateness max (us) | $(j "$m" tick_lateness_us.max) | $(j "$s" tick_lateness_us.max) | | | $cmax |"
    echo "| overruns (deadlines skipped) | $(j "$m" overruns) | $(j "$s" overruns) | | | |"
    echo "| release error p50 (us) | | | $(j "$p" master_to_slave.release_error_us.p50) | $(j "$p" slave_to_master.release_error_us.p50) | |"
    echo "| release error p99 (us) | | | $(j "$p" master_to_slave.release_error_us.p99) | $(j "$p" slave_to_master.release_error_us.p99) | |"
    echo "| release error max (us) | | | $(j "$p" master_to_slave.release_error_us.max) | $(j "$p" slave_to_master.release_error_us.max) | |"
    echo "| added beyond T(t), mean (us) | | | $(j "$p" master_to_slave.applied_minus_profile_signed_mean_us) | $(j "$p" slave_to_master.applied_minus_profile_signed_mean_us) | |"
    echo "| abs(applied - T(t)) p50 (us) | | | $(j "$p" master_to_slave.applied_minus_profile_us.p50) | $(j "$p" slave_to_master.applied_minus_profile_us.p50) | |"
    echo "| abs(applied - T(t)) p99 (us) | | | $(j "$p" master_to_slave.applied_minus_profile_us.p99) | $(j "$p" slave_to_master.applied_minus_profile_us.p99) | |"
    echo "| CPU share of one core | $(j "$m" cpu_share_of_one_core) | $(j "$s" cpu_share_of_one_core) | $(j "$p" cpu_share_of_one_core) | | |"
} | tee "$out/bench.md"
echo "(scenario $(basename "$scenario"), ${duration} s; files in $out)"
