#!/usr/bin/env bash
# The tests: the workspace's Rust tests, then the Python package built from this checkout and its
# pytest suite. What the README's test command runs and .ci/run calls after fmt and clippy.
#
# Python runs in a virtual environment of its own, target/venv (made on first use, kept with the
# build), so nothing is installed into the system's Python: the independent readers the Rust
# tests call (`mcap`, Pinocchio's `pin`, numpy), then `pytest` and `pandas`, then this checkout's
# package (`pip install ./python`, compiled with the tests' `ci` profile so that it reuses their
# build), and `mujoco` for the plant bridge's MuJoCo plant (scripts/mujoco_plant.py). Needs the
# Rust toolchain and Python 3 with pip and venv.
#
# `scripts/test.sh --install-only` makes the environment and installs the packages, then stops
# (.ci/run starts it first, so that the downloads overlap the lints).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/venv
if [ ! -x "$venv/bin/python" ]; then
    mkdir -p target
    python3 -m venv "$venv"
fi
export VIRTUAL_ENV="$PWD/$venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
pip() { python -m pip --disable-pip-version-check "$@"; }
imports='import mcap.reader, pinocchio, numpy, pytest, pandas, mujoco, maturin'
packages=(mcap pin numpy pytest pandas mujoco 'maturin>=1.9,<2')
if [ "${1:-}" = --install-only ]; then
    python -c "$imports" 2>/dev/null || pip install --quiet "${packages[@]}"
    exit 0
fi
# The downloads run while the tests compile (the packages are needed only to run them).
installing=
if ! python -c "$imports" 2>/dev/null; then
    pip install --quiet "${packages[@]}" &
    installing=$!
fi
cargo test --workspace --profile ci --no-run
if [ -n "$installing" ]; then
    wait "$installing" || { echo "test.sh: installing the tests' Python packages failed" >&2; exit 1; }
fi
python -c "$imports"

cargo test --workspace --profile ci

# The package, as a user installs it (README, "Python"), but built with the ci profile (and the
# venv's maturin, so that no build environment is downloaded again).
MATURIN_PEP517_ARGS="--profile ci" pip install --quiet --force-reinstall --no-deps --no-build-isolation ./python
TELEOP_BIN_DIR="$PWD/target/ci" python -m pytest -q -p no:cacheprovider python/tests
