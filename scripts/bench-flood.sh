#!/usr/bin/env bash
# Flood benchmark (BENCHMARKS.md, "A flood at the node"): a master and an authenticated slave
# on loopback (direct link, no proxy, a fresh key), 8 s; from 3 s to 6 s a local process sends the
# slave well-formed datagrams with a wrong tag (`flood`, crates/bench), at 20 000 a second or
# unpaced. For each run: the slave's tick lateness p50/p99/max during the flood and outside it
# (1-3 s and 6-8 s) in the same run, what was sent and counted, the master's datagrams the slave
# lost, the kernel's drops at the slave's socket, and the slave's link-state entries.
#
#   scripts/bench-flood.sh <bin_dir_A> <version_A> [<bin_dir_B> <version_B>] [rounds]
#
# A bin dir holds `master` and `slave` (e.g. target/release of a worktree of an older commit);
# the version (2 or 3) is the protocol of the flood's datagrams, the one that build speaks.
# With two builds the runs alternate A B A B ... for each flood. Environment: PORT_BASE (default
# 47400), OUT (default runs/bench-flood), RT (the nodes' --rt, default try), FLOOD (the flood binary, default
# target/release/flood of this checkout). Needs root for SCHED_FIFO (falls back without).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
if [ $# -lt 2 ]; then
    echo "usage: $0 <bin_dir_A> <version_A> [<bin_dir_B> <version_B>] [rounds]" >&2
    exit 2
fi
builds=("$1:$2")
shift 2
if [ $# -ge 2 ]; then
    builds+=("$1:$2")
    shift 2
fi
rounds=${1:-1}
base=${PORT_BASE:-47400}
out=${OUT:-$root/runs/bench-flood}
flood=${FLOOD:-$root/target/release/flood}
scenario=$root/configs/comparison.toml
rt=${RT:-try}
[ -x "$flood" ] || { echo "$0: no $flood (cargo build --release -p teleop-bench --bin flood)" >&2; exit 2; }
mkdir -p "$out"
key="$out/link.key"
rm -f "$key"
(umask 077 && head -c 32 /dev/urandom >"$key")

run_one() {
    local bin=$1 version=$2 rate=$3 dir=$4
    mkdir -p "$dir"
    local start_ms=$(( $(date +%s%3N) + 1500 ))
    "$bin/slave" "$scenario" --bind "127.0.0.1:$((base + 1))" --peer "127.0.0.1:$base" \
        --out "$dir/slave" --duration 8 --rt "$rt" --cpu 1 \
        --start-at-unix-ms "$start_ms" --key-file "$key" >"$dir/slave.log" 2>&1 &
    local slave_pid=$!
    "$bin/master" "$scenario" --bind "127.0.0.1:$base" --peer "127.0.0.1:$((base + 1))" \
        --out "$dir/master" --duration 8 --rt "$rt" --cpu 0 \
        --start-at-unix-ms "$start_ms" --key-file "$key" >"$dir/master.log" 2>&1 &
    local master_pid=$!
    "$flood" --to "127.0.0.1:$((base + 1))" --rate "$rate" --duration 3 \
        --start-at-unix-ms "$start_ms" --at 3 --version "$version" >"$dir/flood.log"
    wait "$slave_pid" "$master_pid"
    python3 - "$dir" "$bin" "$rate" <<'PY'
import csv, json, sys, re
d, bin_dir, rate = sys.argv[1], sys.argv[2], sys.argv[3]
rows = list(csv.DictReader(open(f"{d}/slave/samples.csv")))
def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100 * len(xs)))] if xs else float("nan")
during = [float(r["lateness_us"]) for r in rows if 3.0 <= float(r["t"]) < 6.0]
outside = [float(r["lateness_us"]) for r in rows if 1.0 <= float(r["t"]) < 3.0 or 6.0 <= float(r["t"])]
s = json.load(open(f"{d}/slave/summary.json"))
m = json.load(open(f"{d}/master/summary.json"))
p = s["tick"]["packets"] if "tick" in s else s["packets"]
mp = m["tick"]["packets"] if "tick" in m else m["packets"]
link = (s["tick"] if "tick" in s else s)["link"]["states"]
sent = re.search(r"sent (\d+)", open(f"{d}/flood.log").read()).group(1)
print(f"{bin_dir:>34} flood {'unpaced' if rate == '0' else rate + '/s':>8}: lateness during p50 {pct(during,50):7.1f} p99 {pct(during,99):8.1f} "
      f"max {max(during):8.1f} us | outside p50 {pct(outside,50):6.1f} p99 {pct(outside,99):7.1f} max {max(outside):8.1f} us | "
      f"flood sent {sent} bad_tag {p['rejected_by_reason']['bad_tag']} | master sent {mp['sent']} slave received {p['received']} "
      f"lost {p['lost']} | kernel drops {p.get('kernel_drops')} | hold {link['hold']['entries']} safe {link['safe']['entries']}")
PY
}

for rate in 20000 0; do
    for r in $(seq 1 "$rounds"); do
        for i in "${!builds[@]}"; do
            IFS=: read -r bin version <<<"${builds[$i]}"
            run_one "$bin" "$version" "$rate" "$out/rate$rate-r$r-b$i"
        done
    done
done
