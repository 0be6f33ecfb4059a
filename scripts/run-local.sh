#!/usr/bin/env bash
# Run the three-process demo on localhost: delay-proxy, slave and master as real processes over
# UDP, the paper's delays in the proxy, then plots and one summary table.
#
#   scripts/run-local.sh <scenario.toml> <duration_s> <out_dir>
#
# Leaves <out_dir>/master, <out_dir>/slave, <out_dir>/proxy (samples.csv / packets.csv,
# summary.json, PNG plots) and <out_dir>/sim (the in-process simulation of the same scenario and
# duration, for comparison). The link is authenticated by default: a fresh 32-byte key is made
# for each run (<out_dir>/link.key, mode 600; never commit it) and given to both nodes and to
# the proxy, which forwards only what verifies under it. Environment: PORT_BASE (default 47100; four UDP ports from it),
# RT (enforce|try|off, default try), PROFILE (cargo profile, default release), PLAIN=1 (no key:
# an unauthenticated link, for third-party clients of PROTOCOL.md's plain mode), RATE_HZ (the
# nodes' and the simulation's --rate-hz; default: the scenario's rate_hz), MCAP=0 (no MCAP
# recordings; by default each process writes <out_dir>/<part>/recording.mcap and they are joined
# into <out_dir>/run.mcap), LIVE=1 (Foxglove live view: master on ws://127.0.0.1:LIVE_PORT, default
# 8765, slave on LIVE_PORT+1, proxy on LIVE_PORT+2), PLANT=mujoco (the slave's robot in MuJoCo:
# scripts/mujoco_plant.py serves PLANT_MODEL, default robots/phantom-1.5a.xml, on UDP port
# PORT_BASE+4 through the plant bridge, PLANT-BRIDGE.md; its log is <out_dir>/plant.log; PYTHON
# is the interpreter with the `mujoco` package, default target/venv/bin/python if there, else
# python3; PLANT_FLAGS, more flags for it, e.g. "--no-gravity --armature 0.1" for a URDF arm of a
# gravity-compensated scenario).
set -euo pipefail

if [ $# -ne 3 ]; then
    echo "usage: $0 <scenario.toml> <duration_s> <out_dir>" >&2
    exit 2
fi
scenario=$1
duration=$2
out=$3
[ -f "$scenario" ] || { echo "$0: no such scenario file: $scenario" >&2; exit 2; }

root=$(cd "$(dirname "$0")/.." && pwd)
profile=${PROFILE:-release}
rt=${RT:-try}
base=${PORT_BASE:-47100}
master_port=$base
slave_port=$((base + 1))
proxy_m_port=$((base + 2))
proxy_s_port=$((base + 3))

plant_args=()
plant_pid=
if [ "${PLANT:-builtin}" = mujoco ]; then
    py=${PYTHON:-}
    if [ -z "$py" ]; then
        if [ -x "$root/target/venv/bin/python" ]; then py="$root/target/venv/bin/python"; else py=python3; fi
    fi
    "$py" -c 'import mujoco' 2>/dev/null || {
        echo "$0: PLANT=mujoco needs the mujoco package for $py (pip install mujoco, or set PYTHON)" >&2
        exit 2
    }
    plant_model=${PLANT_MODEL:-$root/robots/phantom-1.5a.xml}
    plant_port=$((base + 4))
elif [ "${PLANT:-builtin}" != builtin ]; then
    echo "$0: PLANT=${PLANT}: want builtin or mujoco" >&2
    exit 2
fi

echo "== building ($profile)"
(cd "$root" && cargo build --quiet --profile "$profile" --bins)
bin="$root/target/$profile"
[ "$profile" = dev ] && bin="$root/target/debug"

mkdir -p "$out"
key_args=()
if [ "${PLAIN:-0}" = 1 ]; then
    echo "== link NOT authenticated (PLAIN=1): anyone who can reach the nodes' ports can steer them"
else
    key="$out/link.key"
    rm -f "$key"
    (umask 077 && head -c 32 /dev/urandom >"$key")
    key_args=(--key-file "$key")
    echo "== link authenticated: fresh key $key (mode 600) for both nodes and the proxy"
fi
rate_args=()
[ -n "${RATE_HZ:-}" ] && rate_args=(--rate-hz "$RATE_HZ")
record() { # record <part>: the recording flags of one process
    local part=$1 port
    if [ "${MCAP:-1}" = 1 ]; then printf '%s\n' --mcap "$out/$part/recording.mcap"; fi
    if [ "${LIVE:-0}" = 1 ]; then
        case $part in master) port=$live_port ;; slave) port=$((live_port + 1)) ;; *) port=$((live_port + 2)) ;; esac
        printf '%s\n' --live "127.0.0.1:$port"
        echo "== live view of the $part: ws://127.0.0.1:$port (Foxglove or Lichtblick: Open connection)" >&2
    fi
}
live_port=${LIVE_PORT:-8765}
mapfile -t rec_proxy < <(record proxy)
mapfile -t rec_slave < <(record slave)
mapfile -t rec_master < <(record master)
ncpu=$(nproc 2>/dev/null || echo 1)
cpu_master=0
cpu_slave=$(( ncpu > 1 ? 1 : 0 ))
# Shared t = 0 for the three processes, 1.5 s from now.
start_ms=$(( $(date +%s%3N) + 1500 ))

if [ -n "${plant_port:-}" ]; then
    # The slave's initial posture, as the scenario gives it, is the plant's too.
    q0=$("$py" -c 'import sys, tomllib; print(",".join(str(x) for x in tomllib.load(open(sys.argv[1], "rb"))["slave"]["initial_q_rad"]))' "$scenario")
    plant_rate=${RATE_HZ:-$("$py" -c 'import sys, tomllib; print(tomllib.load(open(sys.argv[1], "rb"))["rate_hz"])' "$scenario")}
    echo "== the slave's robot in MuJoCo: $plant_model on 127.0.0.1:$plant_port (log $out/plant.log)"
    "$py" "$root/scripts/mujoco_plant.py" "$plant_model" --listen "127.0.0.1:$plant_port" --rate-hz "$plant_rate" \
        --q0 "$q0" --once ${PLANT_FLAGS:-} >"$out/plant.log" 2>&1 &
    plant_pid=$!
    plant_args=(--plant "external:127.0.0.1:$plant_port")
fi

echo "== starting delay-proxy, slave, master (t = 0 at unix ms $start_ms, ${duration} s)"
"$bin/delay-proxy" "$scenario" \
    --listen-master "127.0.0.1:$proxy_m_port" --listen-slave "127.0.0.1:$proxy_s_port" \
    --master "127.0.0.1:$master_port" --slave "127.0.0.1:$slave_port" \
    --out "$out/proxy" --rt "$rt" --start-at-unix-ms "$start_ms" "${key_args[@]}" "${rec_proxy[@]}" \
    >"$out/proxy.log" 2>&1 &
proxy_pid=$!
"$bin/slave" "$scenario" --bind "127.0.0.1:$slave_port" --peer "127.0.0.1:$proxy_s_port" \
    --out "$out/slave" --duration "$duration" --rt "$rt" --cpu "$cpu_slave" \
    --start-at-unix-ms "$start_ms" "${key_args[@]}" "${rate_args[@]}" "${rec_slave[@]}" "${plant_args[@]}" \
    >"$out/slave.log" 2>&1 &
slave_pid=$!
"$bin/master" "$scenario" --bind "127.0.0.1:$master_port" --peer "127.0.0.1:$proxy_m_port" \
    --out "$out/master" --duration "$duration" --rt "$rt" --cpu "$cpu_master" \
    --start-at-unix-ms "$start_ms" "${key_args[@]}" "${rate_args[@]}" "${rec_master[@]}" >"$out/master.log" 2>&1 &
master_pid=$!

cleanup() { kill "$master_pid" "$slave_pid" "$proxy_pid" $plant_pid 2>/dev/null || true; }
trap cleanup INT TERM

status=0
wait "$master_pid" || { echo "master exited with $? (see $out/master.log)" >&2; status=1; }
wait "$slave_pid" || { echo "slave exited with $? (see $out/slave.log)" >&2; status=1; }
# The nodes are done: let the proxy release what it still holds, then stop it.
if kill -0 "$proxy_pid" 2>/dev/null; then
    sleep 0.7
    kill -TERM "$proxy_pid" 2>/dev/null || true
    wait "$proxy_pid" || echo "delay-proxy exited with $? (see $out/proxy.log)" >&2
else
    wait "$proxy_pid" && echo "delay-proxy had already stopped" >&2 || echo "delay-proxy died during the run (exit $?; see $out/proxy.log)" >&2
fi

if [ -n "$plant_pid" ]; then
    # The slave's bye ends the plant (--once); a plant still up after a second is stopped.
    for _ in 1 2 3 4 5 6 7 8 9 10; do kill -0 "$plant_pid" 2>/dev/null || break; sleep 0.1; done
    kill -TERM "$plant_pid" 2>/dev/null || true
    wait "$plant_pid" 2>/dev/null || true
fi

echo "== simulating the same scenario in-process for comparison (the built-in plant)"
sim_rec=()
[ "${MCAP:-1}" = 1 ] && sim_rec=(--mcap "$out/sim/recording.mcap")
"$bin/teleop" sim "$scenario" --duration "$duration" "${rate_args[@]}" --out "$out/sim" --allow-unproven-gains "${sim_rec[@]}" >/dev/null
if [ "${MCAP:-1}" = 1 ]; then
    echo "== joining the recordings into $out/run.mcap"
    "$bin/teleop" merge-mcap "$out" | tail -1 || status=1
fi
for d in master slave; do
    [ -f "$out/$d/samples.csv" ] && "$bin/teleop" plot "$out/$d" >/dev/null
done
"$bin/teleop" report "$out"
exit $status
