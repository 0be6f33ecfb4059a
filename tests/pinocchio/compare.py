#!/usr/bin/env python3
"""Compare `teleop robot` with Pinocchio on the URDFs in robots/.

For each robot (URDF, base link, tip link) this script

1. loads the URDF with `pinocchio.buildModelFromUrdf` and checks the reference itself: the
   expected joint count and joint names, that the base is the URDF root and the tip frame exists,
   that M(q) is symmetric positive definite, that `aba` agrees with M^-1 (tau - C qd - g), and, for
   the planar arm, that Pinocchio reproduces the closed forms of docs/MODEL.md section 1.5;
2. draws random states (fixed seed; q uniform within the URDF limits, qd uniform in [-2, 2],
   tau uniform in [-0.5, 0.5] x the URDF effort limit) and, for each, runs

       teleop robot FILE.urdf --base LINK --tip LINK --q=.. --qd=.. --tau=.. --json

   and compares every key with Pinocchio: `joints`, `mass_matrix` (crba, upper triangle
   symmetrised), `gravity` (computeGeneralizedGravity), `coriolis` (rnea(q, qd, 0) - g), `qdd`
   (aba: the URDF's damping and friction are not used), `tip_position` (oMf[tip].translation),
   `jacobian` (computeFrameJacobian at the tip, LOCAL_WORLD_ALIGNED: 3 linear rows, then 3
   angular). Gravity is 9.81 m/s^2 along -z of the base frame (Pinocchio's default).

An entry passes when |teleop - pinocchio| <= max(RTOL * s, ATOL), s the largest magnitude of that
key in Pinocchio's answer for that state (RTOL = 1e-10, ATOL = 1e-12). The script prints, per
robot and key, the worst error (absolute, and as a fraction of what was allowed) with the state it
occurred at, and exits 1 on any failure (2 on bad usage or a reference self-check failure).

Usage (from the workspace root):

    python3 tests/pinocchio/compare.py [--teleop PATH] [--states N] [--seed S] [--robot NAME]
    python3 tests/pinocchio/compare.py --pinocchio-only    # only the reference's self-checks

The binary is --teleop, else $TELEOP, else target/release/teleop. Needs `pip install pin numpy`.
"""

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

try:
    import pinocchio as pin
except ImportError:  # pragma: no cover - depends on the machine
    sys.exit("compare.py: cannot import pinocchio; install it with `pip install pin numpy`")

ROOT = Path(__file__).resolve().parents[2]
RTOL = 1e-10
ATOL = 1e-12
KEYS = ["joints", "mass_matrix", "gravity", "coriolis", "qdd", "tip_position", "jacobian"]
NUMERIC_KEYS = KEYS[1:]

# name, file, base link, tip link, expected joint names in chain order
ROBOTS = [
    (
        "panda",
        "robots/panda.urdf",
        "panda_link0",
        "panda_link8",
        [f"panda_joint{i}" for i in range(1, 8)],
    ),
    (
        "ur5e",
        "robots/ur5e.urdf",
        "base_link",
        "tool0",
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
    ),
    (
        "planar-2link",
        "robots/planar-2link.urdf",
        "base_link",
        "tip",
        ["planar_joint1", "planar_joint2"],
    ),
]


class SelfCheckError(Exception):
    pass


class Reference:
    """Pinocchio's model of one URDF, with the base and tip checked."""

    def __init__(self, name, urdf, base, tip, expected_joints):
        self.name = name
        self.urdf = urdf
        self.base = base
        self.tip = tip
        path = ROOT / urdf
        if not path.is_file():
            raise SelfCheckError(f"{urdf}: no such file")
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        m = self.model
        if not m.existFrame(tip):
            raise SelfCheckError(f"{urdf}: no frame named {tip!r} (the tip link)")
        if not m.existFrame(base):
            raise SelfCheckError(f"{urdf}: no frame named {base!r} (the base link)")
        self.tip_id = m.getFrameId(tip)
        self.base_id = m.getFrameId(base)
        n = len(expected_joints)
        if m.nq != n or m.nv != n:
            raise SelfCheckError(f"{urdf}: nq = {m.nq}, nv = {m.nv}, expected {n}")
        # Every joint must be a one-dof joint on the chain from the root to the tip, in order.
        chain = []
        j = m.frames[self.tip_id].parentJoint
        while j != 0:
            chain.append(j)
            j = m.parents[j]
        chain.reverse()
        if chain != list(range(1, m.njoints)):
            raise SelfCheckError(f"{urdf}: the joints are not one chain from {base} to {tip}")
        self.joints = [m.names[j] for j in chain]
        if self.joints != expected_joints:
            raise SelfCheckError(f"{urdf}: joints {self.joints}, expected {expected_joints}")
        # The base link must be fixed to the URDF root with the identity placement, so that
        # Pinocchio's world frame is the base frame.
        q0 = pin.neutral(m)
        pin.framesForwardKinematics(m, self.data, q0)
        base_frame = m.frames[self.base_id]
        if base_frame.parentJoint != 0 or not np.allclose(
            self.data.oMf[self.base_id].homogeneous, np.eye(4), rtol=0, atol=1e-15
        ):
            raise SelfCheckError(f"{urdf}: {base} is not the root link of the URDF")
        self.lower = np.array(m.lowerPositionLimit, dtype=float)
        self.upper = np.array(m.upperPositionLimit, dtype=float)
        self.effort = np.array(m.effortLimit, dtype=float)
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise SelfCheckError(f"{urdf}: a joint has no finite position limits")
        if not np.all(self.lower < self.upper):
            raise SelfCheckError(f"{urdf}: a joint has lower >= upper")
        if not np.all(self.effort > 0):
            raise SelfCheckError(f"{urdf}: a joint has no effort limit")
        g = np.array(m.gravity.linear)
        if not np.allclose(g, [0.0, 0.0, -9.81], rtol=0, atol=1e-15):
            raise SelfCheckError(f"Pinocchio's gravity is {g}, expected (0, 0, -9.81)")

    def compute(self, q, qd, tau):
        m, d = self.model, self.data
        M = pin.crba(m, d, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(m, d, q).copy()
        c = pin.rnea(m, d, q, qd, np.zeros(m.nv)).copy() - g
        qdd = pin.aba(m, d, q, qd, tau).copy()
        pin.framesForwardKinematics(m, d, q)
        tip = d.oMf[self.tip_id].translation.copy()
        J = pin.computeFrameJacobian(m, d, q, self.tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()
        return {
            "joints": list(self.joints),
            "mass_matrix": M,
            "gravity": g,
            "coriolis": c,
            "qdd": qdd,
            "tip_position": tip,
            "jacobian": J,
        }


def random_states(ref, count, seed):
    rng = np.random.default_rng(seed)
    n = ref.model.nq
    states = []
    for _ in range(count):
        q = rng.uniform(ref.lower, ref.upper)
        qd = rng.uniform(-2.0, 2.0, n)
        tau = rng.uniform(-0.5, 0.5, n) * ref.effort
        states.append((q, qd, tau))
    return states


def planar_closed_form(q):
    """docs/MODEL.md 1.5, in the URDF's frame (x to the side, z up)."""
    l1, l2, m1, m2, gr = 0.20, 0.15, 0.10, 0.06, 9.81
    lc1, lc2 = l1 / 2, l2 / 2
    i1, i2 = m1 * l1 * l1 / 12, m2 * l2 * l2 / 12
    c2 = math.cos(q[1])
    m11 = m1 * lc1**2 + i1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    m22 = m2 * lc2**2 + i2
    s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    g = [(m1 * lc1 + m2 * l1) * gr * s1 + m2 * gr * lc2 * s12, m2 * gr * lc2 * s12]
    tip = [l1 * s1 + l2 * s12, 0.0, -(l1 * c1 + l2 * c12)]
    return np.array([[m11, m12], [m12, m22]]), np.array(g), np.array(tip)


def self_check(ref, states):
    """The reference's own consistency, on the same states; raises SelfCheckError."""
    m, d = ref.model, ref.data
    worst_cond = 0.0
    for q, qd, tau in states:
        r = ref.compute(q, qd, tau)
        M = r["mass_matrix"]
        full = pin.crba(m, d, q)
        if not np.allclose(np.triu(full), np.triu(M), rtol=0, atol=0):
            raise SelfCheckError(f"{ref.urdf}: symmetrised M differs from crba's upper triangle")
        if not np.array_equal(M, M.T):
            raise SelfCheckError(f"{ref.urdf}: M is not symmetric")
        ev = np.linalg.eigvalsh(M)
        if ev[0] <= 0:
            raise SelfCheckError(f"{ref.urdf}: M is not positive definite at q = {q.tolist()}")
        np.linalg.cholesky(M)
        worst_cond = max(worst_cond, ev[-1] / ev[0])
        qdd = np.linalg.solve(M, tau - r["coriolis"] - r["gravity"])
        if np.max(np.abs(qdd - r["qdd"])) > 1e-8 * max(1.0, np.max(np.abs(qdd))):
            raise SelfCheckError(f"{ref.urdf}: aba disagrees with M^-1 (tau - C qd - g)")
        back = pin.rnea(m, d, q, qd, r["qdd"])
        if np.max(np.abs(back - tau)) > 1e-9 * max(1.0, np.max(np.abs(tau))):
            raise SelfCheckError(f"{ref.urdf}: rnea(q, qd, aba(q, qd, tau)) != tau")
        if ref.name == "planar-2link":
            Mc, gc, tipc = planar_closed_form(q)
            for what, a, b in (("M", M, Mc), ("g", r["gravity"], gc), ("tip", r["tip_position"], tipc)):
                if np.max(np.abs(a - b)) > 1e-13 * max(1.0, np.max(np.abs(b))) + 1e-16:
                    raise SelfCheckError(f"planar-2link: Pinocchio's {what} differs from docs/MODEL.md 1.5")
    return worst_cond


def fmt_vec(v):
    return ",".join(repr(float(x)) for x in v)


def run_teleop(binary, ref, q, qd, tau):
    cmd = [
        str(binary),
        "robot",
        str(ROOT / ref.urdf),
        "--base",
        ref.base,
        "--tip",
        ref.tip,
        f"--q={fmt_vec(q)}",
        f"--qd={fmt_vec(qd)}",
        f"--tau={fmt_vec(tau)}",
        "--json",
    ]
    shown = " ".join(cmd)
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
    except FileNotFoundError:
        raise RuntimeError(f"cannot run {binary}: no such file (build it: cargo build --release)")
    except PermissionError:
        raise RuntimeError(f"cannot run {binary}: not executable")
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"timed out after 60 s: {shown}")
    if p.returncode != 0:
        raise RuntimeError(
            f"exit code {p.returncode} from:\n  {shown}\n--- stderr ---\n{p.stderr.rstrip()}\n--- stdout ---\n{p.stdout.rstrip()}"
        )
    try:
        out = json.loads(p.stdout)
    except json.JSONDecodeError as e:
        raise RuntimeError(f"not one JSON object ({e}) from:\n  {shown}\n--- stdout ---\n{p.stdout.rstrip()}\n--- stderr ---\n{p.stderr.rstrip()}")
    if not isinstance(out, dict):
        raise RuntimeError(f"the JSON is not an object, from:\n  {shown}")
    if sorted(out) != sorted(KEYS):
        raise RuntimeError(f"keys {sorted(out)}, expected exactly {sorted(KEYS)}, from:\n  {shown}")
    return out


def as_array(value, shape, key):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise RuntimeError(f"{key}: not an array of numbers: {value!r}")
    if a.shape != shape:
        raise RuntimeError(f"{key}: shape {a.shape}, expected {shape}")
    return a


def compare_robot(ref, states, binary):
    """Returns True when every state and key passes."""
    n = ref.model.nq
    shapes = {
        "mass_matrix": (n, n),
        "gravity": (n,),
        "coriolis": (n,),
        "qdd": (n,),
        "tip_position": (3,),
        "jacobian": (6, n),
    }
    # key -> (ratio err/allowed, abs err, state index, entry index)
    worst = {k: (0.0, 0.0, None, None) for k in NUMERIC_KEYS}
    names_ok = True
    names_msg = ""
    failures = 0
    for i, (q, qd, tau) in enumerate(states):
        exp = ref.compute(q, qd, tau)
        try:
            got = run_teleop(binary, ref, q, qd, tau)
            if got["joints"] != exp["joints"]:
                if names_ok:
                    names_msg = f"state {i}: teleop {got['joints']!r}, pinocchio {exp['joints']!r}"
                names_ok = False
            for k in NUMERIC_KEYS:
                a = as_array(got[k], shapes[k], k)
                b = np.asarray(exp[k], dtype=float)
                if not np.all(np.isfinite(a)):
                    ratio, err, idx = math.inf, math.inf, int(np.argmax(~np.isfinite(a)))
                else:
                    scale = float(np.max(np.abs(b))) if b.size else 0.0
                    allowed = max(RTOL * scale, ATOL)
                    diff = np.abs(a - b)
                    idx = int(np.argmax(diff))
                    err = float(diff.flat[idx])
                    ratio = err / allowed
                if ratio > 1.0:
                    failures += 1
                if ratio > worst[k][0] or worst[k][2] is None:
                    worst[k] = (ratio, err, i, np.unravel_index(idx, shapes[k]))
        except RuntimeError as e:
            print(f"\n{ref.name}: state {i}: teleop failed:\n{e}", file=sys.stderr)
            print(f"  q   = {fmt_vec(q)}\n  qd  = {fmt_vec(qd)}\n  tau = {fmt_vec(tau)}", file=sys.stderr)
            return False
    print(f"\n{ref.name} ({ref.urdf}, base {ref.base}, tip {ref.tip}, n = {n}, {len(states)} states)")
    print(f"  {'joints':<13} {'ok' if names_ok else 'FAIL ' + names_msg}")
    ok = names_ok
    for k in NUMERIC_KEYS:
        ratio, err, si, idx = worst[k]
        status = "ok" if ratio <= 1.0 else "FAIL"
        ok = ok and ratio <= 1.0
        entry = "[" + ",".join(str(int(x)) for x in idx) + "]"
        print(f"  {k:<13} {status:<4} worst |err| = {err:.3e} at entry {entry} of state {si} ({ratio:.3g} x allowed)")
        if ratio > 1.0 or ratio > 0.1:
            q, qd, tau = states[si]
            print(f"                q = {fmt_vec(q)}\n               qd = {fmt_vec(qd)}\n              tau = {fmt_vec(tau)}")
    if failures:
        print(f"  {failures} (state, key) pairs out of tolerance")
    return ok


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teleop", help="the teleop binary (default $TELEOP, else target/release/teleop)")
    ap.add_argument("--states", type=int, default=100, help="random states per robot (default 100)")
    ap.add_argument("--seed", type=int, default=20240611, help="seed of the random states")
    ap.add_argument("--robot", action="append", choices=[r[0] for r in ROBOTS], help="only this robot (repeatable)")
    ap.add_argument("--pinocchio-only", action="store_true", help="only check the Pinocchio side, do not run teleop")
    args = ap.parse_args()
    sys.stdout.reconfigure(line_buffering=True)
    if args.states < 1:
        ap.error("--states must be at least 1")
    binary = Path(args.teleop or os.environ.get("TELEOP") or ROOT / "target/release/teleop")
    if not binary.is_absolute():
        binary = Path.cwd() / binary

    print(f"pinocchio {pin.__version__}, numpy {np.__version__}, seed {args.seed}, {args.states} states per robot")
    refs = []
    for i, (name, urdf, base, tip, joints) in enumerate(ROBOTS):
        if args.robot and name not in args.robot:
            continue
        try:
            ref = Reference(name, urdf, base, tip, joints)
            states = random_states(ref, args.states, args.seed + i)
            cond = self_check(ref, states)
        except SelfCheckError as e:
            print(f"compare.py: reference self-check failed: {e}", file=sys.stderr)
            return 2
        mass = sum(I.mass for I in ref.model.inertias)
        print(
            f"{name}: loaded {urdf}: nq = {ref.model.nq}, joints {', '.join(ref.joints)}, tip frame {tip} found, "
            f"total mass {mass:.6g} kg; M symmetric positive definite at every state "
            f"(worst condition number {cond:.3g}); aba == M^-1 (tau - C qd - g)"
        )
        refs.append((ref, states))
    if args.pinocchio_only:
        print("\nPinocchio side: all self-checks passed (teleop not run: --pinocchio-only)")
        return 0

    if not binary.is_file():
        print(f"\ncompare.py: teleop binary {binary} not found: build it (cargo build --release) "
              f"or pass --teleop PATH / set TELEOP", file=sys.stderr)
        return 1
    print(f"teleop: {binary}")
    all_ok = True
    for ref, states in refs:
        all_ok = compare_robot(ref, states, binary) and all_ok
    print("\nall keys within tolerance" if all_ok else "\nFAILED: see above")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
