#!/usr/bin/env bash
# Pinocchio's aba on robots/panda.urdf, compiled natively: median ns per call and per plant tick
# (4 RK4 sub-steps = 16 aba calls + state arithmetic). The reference point for the dynamics of
# `teleop robot`.
#
#   scripts/bench-dynamics.sh [URDF] [BATCHES] [CALLS_PER_BATCH]     (defaults robots/panda.urdf 21 100000)
#
# Installs what it needs with pip (PyPI: libpinocchio, cmeel-eigen, cmeel-boost, which `pip install
# pin` pulls too, and cmeel-urdfdom-headers, which the URDF parser's header needs), compiles crates/bench/pinocchio/aba_bench.cpp into a
# temporary directory (removed on exit) and runs it. Environment: PYTHON (default python3),
# CXX (default g++), KEEP=1 to keep the temporary directory.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
urdf="${1:-$root/robots/panda.urdf}"
batches="${2:-21}"
calls="${3:-100000}"
py="${PYTHON:-python3}"
cxx="${CXX:-g++}"
src="$root/crates/bench/pinocchio/aba_bench.cpp"

[ -f "$urdf" ] || { echo "bench-dynamics: no such URDF: $urdf" >&2; exit 2; }
command -v "$cxx" >/dev/null || { echo "bench-dynamics: no C++ compiler ($cxx); apt-get install g++" >&2; exit 2; }

prefix() {
  "$py" - <<'EOF' 2>/dev/null
import site, os, sys
for d in site.getsitepackages() + [site.getusersitepackages()]:
    p = os.path.join(d, "cmeel.prefix")
    if os.path.isfile(os.path.join(p, "include", "pinocchio", "algorithm", "aba.hpp")) \
       and os.path.isdir(os.path.join(p, "include", "eigen3")) \
       and os.path.isdir(os.path.join(p, "include", "boost")) \
       and os.path.isfile(os.path.join(p, "include", "urdfdom_headers", "urdf_model", "model.h")):
        print(p); sys.exit(0)
sys.exit(1)
EOF
}

if ! pfx="$(prefix)"; then
  echo "bench-dynamics: installing libpinocchio, cmeel-eigen, cmeel-boost, cmeel-urdfdom-headers with pip" >&2
  "$py" -m pip install --quiet libpinocchio cmeel-eigen cmeel-boost cmeel-urdfdom-headers >&2
  pfx="$(prefix)" || { echo "bench-dynamics: no cmeel prefix with Pinocchio, Eigen and Boost after pip install" >&2; exit 1; }
fi
inc="$pfx/include"
lib="$pfx/lib"
pin_version="$("$py" -m pip show libpinocchio 2>/dev/null | sed -n 's/^Version: //p')"

tmp="$(mktemp -d "${TMPDIR:-/tmp}/bench-dynamics.XXXXXX")"
if [ "${KEEP:-0}" = 1 ]; then echo "bench-dynamics: keeping $tmp" >&2; else trap 'rm -rf "$tmp"' EXIT; fi

# The definitions Pinocchio's CMake targets export (lib/cmake/pinocchio/pinocchioTargets.cmake).
common=(-std=c++17 -I"$inc" -I"$inc/eigen3" -I"$inc/urdfdom_headers" -I"$inc/urdfdom"
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -Wno-deprecated-declarations -Wno-stringop-overread -Wno-array-bounds)
rpath=(-L"$lib" -Wl,-rpath,"$lib")

# 1. The URDF parser: baseline ISA, against the prebuilt libraries.
"$cxx" "${common[@]}" -O2 -DABA_BENCH_PARSE -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DPINOCCHIO_WITH_URDFDOM \
  -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3 -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 \
  -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0 \
  "$src" -o "$tmp/parse" "${rpath[@]}" -lpinocchio_parsers -lpinocchio_default -lurdfdom_model \
  -lboost_filesystem -lboost_serialization
"$tmp/parse" "$urdf" "$tmp/model.txt" | tee "$tmp/parse.out"

# 2. The benchmark: -O3 -march=native, aba instantiated here (no PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION).
"$cxx" "${common[@]}" -O3 -march=native -DNDEBUG "$src" -o "$tmp/aba_bench" "${rpath[@]}" -lboost_serialization

echo "Pinocchio ${pin_version:-?} (PyPI libpinocchio), $("$cxx" --version | head -1), -O3 -march=native"
echo "CPU: $(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1), $(nproc) CPUs"
echo "URDF: ${urdf#"$root"/}"
echo "load average before the run: $(cut -d' ' -f1-3 /proc/loadavg) (the numbers are only as quiet as the machine)"
pin_cpu=()
command -v taskset >/dev/null && pin_cpu=(taskset -c "$(($(nproc) - 1))")
status=0
"${pin_cpu[@]}" "$tmp/aba_bench" "$tmp/model.txt" "$batches" "$calls" | tee "$tmp/bench.out" || status=$?

# The native build must compute what the prebuilt library computes (same model, same state).
"$py" - "$tmp/parse.out" "$tmp/bench.out" <<'EOF'
import sys
def check(path):
    for line in open(path):
        if line.startswith("check aba:"):
            return [float(x) for x in line.split(":")[1].split()]
    sys.exit(f"bench-dynamics: no 'check aba' line in {path}")
a, b = check(sys.argv[1]), check(sys.argv[2])
err = max(abs(x - y) for x, y in zip(a, b)) / max(1.0, max(abs(x) for x in a))
if len(a) != len(b) or err > 1e-12:
    sys.exit(f"bench-dynamics: the native aba differs from the library's: relative {err:.3g}")
print(f"native aba == prebuilt library's aba at the check state (relative difference {err:.1e})")
EOF
exit "$status"
