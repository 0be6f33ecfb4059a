#!/usr/bin/env python3
"""A MuJoCo plant for the plant bridge (PLANT-BRIDGE.md, version 1).

This is an independent implementation of the plant's side of the bridge, written from
PLANT-BRIDGE.md alone (not from crates/bridge). The wire code below (encode/decode) follows the
document's "Layout" and "Checks" sections; the server follows "Handshake" and "Timing".

Usage:
    python3 scripts/mujoco_plant.py MODEL --listen 127.0.0.1:PORT [--rate-hz 500] [--substeps 4]
        [--serve a,b,c] [--joint-names a,b,c] [--q0 x,y,z] [--late-every K] [--once] [--no-gravity]
        [--fix-inertia] ...
    python3 scripts/mujoco_plant.py --self-test [--doc PLANT-BRIDGE.md]

Example (the project's robots):
    python3 scripts/mujoco_plant.py robots/planar-2link.urdf --listen 127.0.0.1:9870 \
        --fix-inertia --q0 0.5,0.3
MuJoCo 4.2 refuses robots/planar-2link.urdf (rod inertia 0 about its own axis) and
robots/panda.urdf (panda_link4's tensor violates A + B >= C); --fix-inertia repairs them in memory
and prints the change. robots/ur5e.urdf loads as is. The built-in PHANToM Premium 1.5A as a
closed chain (serves j1, j2, j3, the built-in robot's joints; see robots/README.md):
    python3 scripts/mujoco_plant.py robots/phantom-1.5a.xml --listen 127.0.0.1:9870 \
        --q0 0.1,0.1,-0.1

MODEL is an MJCF (.xml) or URDF (.urdf) file MuJoCo loads. The served joints are, in this order
of precedence:
  - the joints --serve names, in its order (hinge or slide joints of the model);
  - the joints of the model's motors, in actuator order: an actuator with a joint transmission,
    a fixed gain, no bias and no activation dynamics (what MJCF's <motor> compiles to) on a
    hinge or slide joint. Other actuators are listed in the summary and not used (their ctrl
    stays 0);
  - with no such actuator (a URDF has none), every hinge and slide joint in MuJoCo's order
    (depth first: base to tip for a serial chain).
Either way the bridge's effort goes to qfrc_applied of the served dofs (the motors' gear and
ranges play no part) and a reply carries their qpos and qvel. The other joints, e.g. the passive
joints of a closed chain, are simulated and not served; when the model has equality
constraints, each reset (and --q0) sets the joints not served so that the constraints hold at
the served positions (the summary prints the residual). --armature and --no-joint-friction
change the served dofs only (--no-joint-friction also zeroes the friction and damping of fixed
tendons of a single served joint, which a model may use for more friction rows), and --armature
replaces the file's armature. The self-test needs neither MuJoCo nor numpy.

The plant's own rules (PLANT-BRIDGE.md, "Checks" and "Handshake"), as counted here: a session
is alive while a datagram of it arrived within --session-timeout seconds (1 s, the document's
default); a refuse carries the hello's session and joint count; a servo_jf whose joint count is
not the model's is dropped (`wrong_joint_count`); a servo_jf whose seq is not newer than the last
applied one is dropped (`stale`).
"""

import argparse
import json
import math
import os
import re
import signal
import socket
import struct
import sys
import time
import traceback

# --------------------------------------------------------------------------------------------
# Wire format (PLANT-BRIDGE.md, "Layout")
# --------------------------------------------------------------------------------------------

MAGIC = b"TLPB"  # 54 4c 50 42
VERSION = 1
HEADER_LEN = 28
HELLO, WELCOME, REFUSE, SERVO_JF, MEASURED_JS, BYE = 1, 2, 3, 4, 5, 6
KIND_NAMES = {HELLO: "hello", WELCOME: "welcome", REFUSE: "refuse", SERVO_JF: "servo_jf",
              MEASURED_JS: "measured_js", BYE: "bye"}
MIN_JOINTS, MAX_JOINTS = 1, 16
MIN_NAME, MAX_NAME = 1, 63
MAX_TEXT = 255  # L is a u8

REASON_JOINT_COUNT, REASON_JOINT_NAMES, REASON_RATE, REASON_BUSY, REASON_OTHER = 1, 2, 3, 4, 5
REASON_NAMES = {1: "joint_count", 2: "joint_names", 3: "rate", 4: "busy", 5: "other"}

# magic[4] version u8, kind u8, joints u8, reserved u8, session u32, seq u64, time_ns u64 = 28
_HEADER = struct.Struct("<4sBBBBIQQ")
assert _HEADER.size == HEADER_LEN
_U64 = struct.Struct("<Q")

# The document's checks 1 to 10, in its order; the counter key for each.
CHECKS = {
    1: "c1_short",      # length at least 28
    2: "c2_magic",      # "TLPB"
    3: "c3_version",    # 1
    4: "c4_kind",       # 1..6
    5: "c5_joints",     # 1..16
    6: "c6_reserved",   # 0
    7: "c7_session",    # not 0
    8: "c8_names",      # hello/welcome names: length 1..63, within the datagram, UTF-8
    9: "c9_length",     # exactly the kind's length
    10: "c10_values",   # reals finite; a refuse's text UTF-8
}


class Malformed(Exception):
    """A datagram failing one of the document's checks 1 to 10."""

    def __init__(self, check, detail):
        super().__init__("check %d (%s): %s" % (check, CHECKS[check], detail))
        self.check = check
        self.key = CHECKS[check]
        self.detail = detail


class Message:
    """One decoded message. Fields not used by the kind keep their defaults."""

    FIELDS = ("kind", "joints", "session", "seq", "time_ns", "period_ns", "names", "position",
              "velocity", "effort", "reason", "reason_code", "text")

    def __init__(self, kind, joints, session, seq=0, time_ns=0, period_ns=0, names=(),
                 position=(), velocity=(), effort=(), reason=0, reason_code=None, text=""):
        self.kind = kind
        self.joints = joints
        self.session = session
        self.seq = seq
        self.time_ns = time_ns
        self.period_ns = period_ns
        self.names = list(names)
        self.position = [float(x) for x in position]
        self.velocity = [float(x) for x in velocity]
        self.effort = [float(x) for x in effort]
        # reason: as a receiver must treat it (unknown codes are 5); reason_code: the byte.
        self.reason = reason
        self.reason_code = reason if reason_code is None else reason_code
        self.text = text

    def as_dict(self):
        return {f: getattr(self, f) for f in self.FIELDS}

    def __eq__(self, other):
        return isinstance(other, Message) and self.as_dict() == other.as_dict()

    def __repr__(self):
        return "Message(%s)" % ", ".join("%s=%r" % kv for kv in self.as_dict().items())


def _pack_reals(values, n, what):
    values = [float(v) for v in values]
    if len(values) != n:
        raise ValueError("%s has %d values, the message has %d joints" % (what, len(values), n))
    for v in values:
        if not math.isfinite(v):
            raise ValueError("%s has a non-finite value %r" % (what, v))
    return struct.pack("<%dd" % n, *values)


def encode(m):
    """Encode a Message into one datagram. Raises ValueError for what would be malformed."""
    if m.kind not in KIND_NAMES:
        raise ValueError("kind %r is not 1 to 6" % (m.kind,))
    n = m.joints
    if not MIN_JOINTS <= n <= MAX_JOINTS:
        raise ValueError("joint count %r is not 1 to 16" % (n,))
    if not 0 < m.session <= 0xFFFFFFFF:
        raise ValueError("session %r is not 1 to 2^32-1" % (m.session,))
    out = bytearray(_HEADER.pack(MAGIC, VERSION, m.kind, n, 0, m.session, m.seq, m.time_ns))
    if m.kind in (HELLO, WELCOME):
        out += _U64.pack(m.period_ns)
        if len(m.names) != n:
            raise ValueError("%d names for %d joints" % (len(m.names), n))
        for name in m.names:
            b = name.encode("utf-8")
            if not MIN_NAME <= len(b) <= MAX_NAME:
                raise ValueError("name %r is %d bytes, not 1 to 63" % (name, len(b)))
            out.append(len(b))
            out += b
        if m.kind == WELCOME:
            out += _pack_reals(m.position, n, "position")
            out += _pack_reals(m.velocity, n, "velocity")
            out += _pack_reals(m.effort, n, "effort")
    elif m.kind == REFUSE:
        b = m.text.encode("utf-8")
        if len(b) > MAX_TEXT:
            raise ValueError("refuse text is %d bytes, more than 255" % len(b))
        if not 0 <= m.reason_code <= 255:
            raise ValueError("reason %r is not a u8" % (m.reason_code,))
        out.append(m.reason_code)
        out.append(len(b))
        out += b
    elif m.kind == SERVO_JF:
        out += _pack_reals(m.effort, n, "effort")
    elif m.kind == MEASURED_JS:
        out += _pack_reals(m.position, n, "position")
        out += _pack_reals(m.velocity, n, "velocity")
        out += _pack_reals(m.effort, n, "effort")
    # BYE: no body
    return bytes(out)


def _unpack_reals(buf, off, count):
    vals = list(struct.unpack_from("<%dd" % count, buf, off))
    for i, v in enumerate(vals):
        if not math.isfinite(v):
            raise Malformed(10, "real %d at offset %d is %r" % (i, off + 8 * i, v))
    return vals


def decode(buf):
    """Decode one datagram, applying checks 1 to 10 in the document's order.

    Returns a Message or raises Malformed with the first failing check.
    """
    buf = bytes(buf)
    size = len(buf)
    # 1. The length is at least 28.
    if size < HEADER_LEN:
        raise Malformed(1, "length %d < 28" % size)
    magic, version, kind, n, reserved, session, seq, time_ns = _HEADER.unpack_from(buf, 0)
    # 2. The magic is "TLPB".
    if magic != MAGIC:
        raise Malformed(2, "magic %s" % magic.hex())
    # 3. The version is 1.
    if version != VERSION:
        raise Malformed(3, "version %d" % version)
    # 4. The kind is 1 to 6.
    if kind not in KIND_NAMES:
        raise Malformed(4, "kind %d" % kind)
    # 5. The joint count is 1 to 16.
    if not MIN_JOINTS <= n <= MAX_JOINTS:
        raise Malformed(5, "joint count %d" % n)
    # 6. The reserved byte is 0.
    if reserved != 0:
        raise Malformed(6, "reserved byte %d" % reserved)
    # 7. The session is not 0.
    if session == 0:
        raise Malformed(7, "session 0")
    # 8. The names (hello and welcome). Under 36 bytes a hello/welcome fails check 9 instead.
    names = []
    names_end = HEADER_LEN + 8
    if kind in (HELLO, WELCOME) and size >= HEADER_LEN + 8:
        off = HEADER_LEN + 8
        for i in range(n):
            # Reading: a name whose length byte lies past the end does not "lie within the
            # datagram" either (PLANT-BRIDGE.md does not say so explicitly).
            if off >= size:
                raise Malformed(8, "name %d: the datagram ends before its length byte" % i)
            ln = buf[off]
            if not MIN_NAME <= ln <= MAX_NAME:
                raise Malformed(8, "name %d: length %d is not 1 to 63" % (i, ln))
            if off + 1 + ln > size:
                raise Malformed(8, "name %d: %d bytes at offset %d pass the end (%d)"
                                % (i, ln, off + 1, size))
            try:
                names.append(buf[off + 1:off + 1 + ln].decode("utf-8"))
            except UnicodeDecodeError as e:
                raise Malformed(8, "name %d is not UTF-8 (%s)" % (i, e.reason))
            off += 1 + ln
        names_end = off
    # 9. The length is exactly the kind's length.
    if kind in (HELLO, WELCOME):
        if size < HEADER_LEN + 8:
            raise Malformed(9, "%s of %d bytes cannot hold period_ns" % (KIND_NAMES[kind], size))
        expect = names_end + (24 * n if kind == WELCOME else 0)
    elif kind == REFUSE:
        if size < HEADER_LEN + 2:
            raise Malformed(9, "refuse of %d bytes cannot hold reason and text length" % size)
        expect = HEADER_LEN + 2 + buf[HEADER_LEN + 1]
    elif kind == SERVO_JF:
        expect = HEADER_LEN + 8 * n
    elif kind == MEASURED_JS:
        expect = HEADER_LEN + 24 * n
    else:  # BYE
        expect = HEADER_LEN
    if size != expect:
        raise Malformed(9, "%s with %d joints: length %d, expected %d"
                        % (KIND_NAMES[kind], n, size, expect))
    # 10. The reals are finite. For a refuse, the text is UTF-8.
    m = Message(kind, n, session, seq, time_ns)
    if kind in (HELLO, WELCOME):
        m.period_ns = _U64.unpack_from(buf, HEADER_LEN)[0]
        m.names = names
        if kind == WELCOME:
            m.position = _unpack_reals(buf, names_end, n)
            m.velocity = _unpack_reals(buf, names_end + 8 * n, n)
            m.effort = _unpack_reals(buf, names_end + 16 * n, n)
    elif kind == REFUSE:
        code = buf[HEADER_LEN]
        try:
            m.text = buf[HEADER_LEN + 2:].decode("utf-8")
        except UnicodeDecodeError as e:
            raise Malformed(10, "refuse text is not UTF-8 (%s)" % e.reason)
        m.reason_code = code
        # "A receiver MUST treat an unknown code as 5."
        m.reason = code if code in REASON_NAMES else REASON_OTHER
    elif kind == SERVO_JF:
        m.effort = _unpack_reals(buf, HEADER_LEN, n)
    elif kind == MEASURED_JS:
        m.position = _unpack_reals(buf, HEADER_LEN, n)
        m.velocity = _unpack_reals(buf, HEADER_LEN + 8 * n, n)
        m.effort = _unpack_reals(buf, HEADER_LEN + 16 * n, n)
    return m


def clip_utf8(text, limit=MAX_TEXT):
    """Cut text to at most `limit` bytes of UTF-8 without splitting a character."""
    b = text.encode("utf-8")
    if len(b) <= limit:
        return text
    return b[:limit].decode("utf-8", errors="ignore")


# --------------------------------------------------------------------------------------------
# The plant's side (PLANT-BRIDGE.md, "Handshake" and "Timing")
# --------------------------------------------------------------------------------------------

def new_counters():
    return {
        "datagrams": 0,
        "hellos": 0,
        "welcomes": 0,            # welcomes sent, repeats included
        "welcome_repeats": 0,     # the same welcome sent again to the welcomed session
        "sessions": 0,            # sessions welcomed
        "refusals": {v: 0 for v in REASON_NAMES.values()},
        "commands": 0,            # servo_jf of the welcomed session, before the seq rule
        "applied": 0,             # servo_jf applied (one period stepped each)
        "stale": 0,               # servo_jf whose seq was not newer than the last applied
        "replies": 0,             # measured_js sent
        "late_replies": 0,        # replies delayed by --late-every
        "byes": 0,
        "wrong_session": 0,       # servo_jf / bye of a session that is not the welcomed one
        "wrong_joint_count": 0,   # servo_jf of the session with a joint count not the model's
        "unexpected_kind": 0,     # welcome, refuse or measured_js sent to the plant
        "nonfinite_state": 0,     # the simulator produced a NaN/inf (no reply sent)
        "sim_warnings": 0,
        "send_errors": 0,
        "internal_errors": 0,
        "malformed": 0,
        "malformed_by_check": {v: 0 for v in CHECKS.values()},
    }


class Server:
    """The protocol logic, without sockets: handle() maps one datagram to the replies.

    plant must offer: joints (int), names (list of str), time_ns (int), state() -> (position,
    velocity, effort), step(effort) -> (position, velocity, effort) advancing exactly one
    period, and end_session() (called when a session ends).
    """

    def __init__(self, plant, period_ns, session_timeout_s=1.0, late_every=0, once=False,
                 log=None):
        self.plant = plant
        self.period_ns = period_ns
        self.session_timeout_s = session_timeout_s
        self.late_every = late_every
        self.once = once
        self.log = log or (lambda msg: None)
        self.counters = new_counters()
        self.session = None       # the welcomed session id
        self.welcome = None       # its welcome, as sent (re-sent as is)
        self.last_seq = None      # the seq of the last applied servo_jf
        self.last_seen = 0.0      # monotonic time of the session's last valid datagram
        self.applied_at_start = 0
        self.done = False

    def _alive(self, now):
        return self.session is not None and now - self.last_seen <= self.session_timeout_s

    def _refuse(self, hello, reason, text):
        self.counters["refusals"][REASON_NAMES[reason]] += 1
        self.log("refuse session 0x%08x: reason %d (%s): %s"
                 % (hello.session, reason, REASON_NAMES[reason], text))
        # The refuse answers the hello: its session and (as in the golden vector) its joint count.
        return encode(Message(REFUSE, hello.joints, hello.session, 0, self.plant.time_ns,
                              reason=reason, text=clip_utf8(text)))

    def _end_session(self, why):
        self.log("session 0x%08x ended (%s) after %d commands"
                 % (self.session, why, self.counters["applied"] - self.applied_at_start))
        self.session = None
        self.welcome = None
        self.last_seq = None
        self.plant.end_session()

    def handle(self, data, now):
        """Handle one datagram. Returns (replies, delay_s): send replies after delay_s."""
        c = self.counters
        c["datagrams"] += 1
        try:
            m = decode(data)
        except Malformed as e:
            c["malformed"] += 1
            c["malformed_by_check"][e.key] += 1
            return [], 0.0
        if m.kind == HELLO:
            c["hellos"] += 1
            return self._hello(m, now), 0.0
        if m.kind == SERVO_JF:
            return self._servo(m, now)
        if m.kind == BYE:
            if m.session != self.session:
                c["wrong_session"] += 1
                return [], 0.0
            c["byes"] += 1
            self._end_session("bye")
            if self.once:
                self.done = True
            return [], 0.0
        c["unexpected_kind"] += 1  # welcome, refuse, measured_js: kinds a plant never takes
        return [], 0.0

    def _hello(self, m, now):
        p = self.plant
        if m.joints != p.joints:
            return [self._refuse(m, REASON_JOINT_COUNT,
                                 "plant has %d joints (%s), hello has %d"
                                 % (p.joints, ",".join(p.names), m.joints))]
        if m.names != p.names:
            i = next(i for i in range(p.joints) if m.names[i] != p.names[i])
            return [self._refuse(m, REASON_JOINT_NAMES,
                                 "joint %d is %r here, %r in the hello (plant: %s)"
                                 % (i + 1, p.names[i], m.names[i], ",".join(p.names)))]
        if m.period_ns != self.period_ns:
            return [self._refuse(m, REASON_RATE,
                                 "plant runs at period %d ns (%.6g Hz), hello asks %d ns"
                                 % (self.period_ns, 1e9 / self.period_ns, m.period_ns))]
        if self.session is not None and m.session != self.session:
            if self._alive(now):
                return [self._refuse(m, REASON_BUSY,
                                     "busy: serving session 0x%08x" % self.session)]
            self._end_session("silent for more than %g s" % self.session_timeout_s)
        if self.session == m.session:
            self.counters["welcome_repeats"] += 1
        else:
            position, velocity, effort = p.state()
            self.welcome = encode(Message(WELCOME, p.joints, m.session, 0, p.time_ns,
                                          self.period_ns, p.names, position, velocity, effort))
            self.session = m.session
            self.last_seq = None
            self.applied_at_start = self.counters["applied"]
            self.counters["sessions"] += 1
            self.log("welcome session 0x%08x at plant time %d ns" % (m.session, p.time_ns))
        self.last_seen = now
        self.counters["welcomes"] += 1
        return [self.welcome]

    def _servo(self, m, now):
        c = self.counters
        if self.session is None or m.session != self.session:
            c["wrong_session"] += 1
            return [], 0.0
        self.last_seen = now
        c["commands"] += 1
        if m.joints != self.plant.joints:
            c["wrong_joint_count"] += 1
            return [], 0.0
        if self.last_seq is not None and m.seq <= self.last_seq:
            c["stale"] += 1
            return [], 0.0
        self.last_seq = m.seq
        position, velocity, effort = self.plant.step(m.effort)
        c["applied"] += 1
        if not all(math.isfinite(v) for v in list(position) + list(velocity) + list(effort)):
            c["nonfinite_state"] += 1
            self.log("state after command %d is not finite; no reply" % m.seq)
            return [], 0.0
        reply = encode(Message(MEASURED_JS, self.plant.joints, m.session, m.seq,
                               self.plant.time_ns, position=position, velocity=velocity,
                               effort=effort))
        c["replies"] += 1
        delay = 0.0
        if self.late_every and c["applied"] % self.late_every == 0:
            delay = 1.5 * self.period_ns * 1e-9
            c["late_replies"] += 1
        return [reply], delay


# --------------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------------

def _repair_inertia(spec, log):
    """Make each explicit inertia MuJoCo refuses acceptable, changing it as little as possible.

    Principal moments <= 0 become 1e-12 kg m^2; a violated triangle inequality A + B >= C is
    restored by the smallest change of the principal moments (A, B += d/3, C -= d/3, d = C-A-B),
    keeping the principal axes. Returns a list of text lines describing every change.
    """
    import numpy as np
    changes = []
    for b in spec.bodies:
        if not getattr(b, "explicitinertial", False) or b.mass <= 0:
            continue
        fi = np.array(b.fullinertia, dtype=float)
        if np.isnan(fi[0]):
            continue  # given as diaginertia + iquat: not produced by the URDF parser
        xx, yy, zz, xy, xz, yz = fi
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        e, v = np.linalg.eigh(tensor)  # ascending
        new = e.copy()
        floor = 1e-12
        new = np.maximum(new, floor)
        d = new[2] - new[0] - new[1]
        if d > 0:
            d *= 1 + 1e-9
            new = new + np.array([d / 3, d / 3, -d / 3])
        if np.array_equal(new, e):
            continue
        fixed = v @ np.diag(new) @ v.T
        b.fullinertia = [fixed[0, 0], fixed[1, 1], fixed[2, 2], fixed[0, 1], fixed[0, 2],
                         fixed[1, 2]]
        changes.append("%s: principal moments %s -> %s kg m^2 (largest element change %.3g)"
                       % (b.name, np.array2string(e, precision=6),
                          np.array2string(new, precision=6), np.max(np.abs(fixed - tensor))))
    return changes


def _is_hinge_or_slide(model, j):
    import mujoco
    return int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                      int(mujoco.mjtJoint.mjJNT_SLIDE))


def _served_joints(model, path, serve=None):
    """The joints served, as (joint ids, how they were chosen, actuators not used for it).

    `serve` (a list of joint names): those, in that order. Otherwise the joints of the model's
    motors (an actuator on a joint with a fixed gain and neither bias nor activation dynamics,
    which is what MJCF's <motor> compiles to) in actuator order; otherwise, with no such
    actuator, every hinge and slide joint in MuJoCo's order.
    """
    import mujoco
    if serve is not None:
        served = []
        for name in serve:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise SystemExit("mujoco_plant: --serve names %r, %s has no such joint"
                                 % (name, path))
            if not _is_hinge_or_slide(model, j):
                raise SystemExit("mujoco_plant: --serve names %r, which is not a hinge or slide "
                                 "joint" % name)
            if j in served:
                raise SystemExit("mujoco_plant: --serve names %r twice" % name)
            served.append(j)
        return served, "--serve", []
    served, unused = [], []
    for a in range(model.nu):
        name = model.actuator(a).name or "#%d" % a
        motor = (int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                 and int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
                 and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE)
                 and int(model.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_NONE))
        j = int(model.actuator_trnid[a, 0])
        if not motor or not _is_hinge_or_slide(model, j):
            unused.append(name)
            continue
        if j in served:
            raise SystemExit("mujoco_plant: motors %s both act on joint %r (use --serve)"
                             % (name, model.joint(j).name))
        served.append(j)
    if served:
        return served, "the model's motors, in actuator order", unused
    served = [j for j in range(model.njnt) if _is_hinge_or_slide(model, j)]
    if not served:
        raise SystemExit("mujoco_plant: %s has no hinge or slide joint" % path)
    return served, "every hinge and slide joint (no motors), in MuJoCo's order", unused


def _satisfy_equalities(mj, np, model, data, served_dofs, iterations=50, tol=1e-12):
    """Move the joints that are not served so that the model's active equality constraints
    hold at the served joints' positions (Gauss-Newton on the constraint residual). A closed
    chain's passive joints thus follow --q0. Returns the largest residual left (0 without
    equality constraints)."""
    eq_type = int(mj.mjtConstraint.mjCNSTR_EQUALITY)
    free = np.ones(model.nv, dtype=bool)
    free[served_dofs] = False
    worst = 0.0
    for _ in range(iterations):
        mj.mj_forward(model, data)
        rows = np.flatnonzero(data.efc_type[:data.nefc] == eq_type)
        if rows.size == 0:
            return 0.0
        pos = np.array(data.efc_pos[rows])
        worst = float(np.max(np.abs(pos)))
        if worst <= tol or not free.any():
            break
        if mj.mj_isSparse(model):
            jac = np.zeros((data.nefc, model.nv))
            mj.mju_sparse2dense(jac, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr,
                                data.efc_J_colind)
        else:
            jac = np.array(data.efc_J[:data.nefc * model.nv]).reshape(data.nefc, model.nv)
        step = np.zeros(model.nv)
        step[free] = -np.linalg.lstsq(jac[rows][:, free], pos, rcond=None)[0]
        mj.mj_integratePos(model, data.qpos, step, 1.0)
    return worst


class MujocoPlant:
    def __init__(self, path, period_ns, substeps, joint_names=None, q0=None, fix_inertia=False,
                 armature=None, no_joint_friction=False, log=print, serve=None):
        import mujoco
        import numpy as np
        self.mj = mujoco
        self.np = np
        self.period_ns = period_ns
        self.substeps = substeps
        try:
            spec = mujoco.MjSpec.from_file(path)
        except Exception as e:
            raise SystemExit("mujoco_plant: MuJoCo cannot load %s: %s" % (path, e))
        spec_bodies = [b.name for b in spec.bodies]
        repairs = _repair_inertia(spec, log) if fix_inertia else []
        try:
            model = spec.compile()
        except Exception as e:
            hint = ""
            if "inertia" in str(e) and not fix_inertia:
                hint = ("\n(MuJoCo refuses this inertia. --fix-inertia repairs it in memory with "
                        "the smallest change and prints what changed.)")
            raise SystemExit("mujoco_plant: MuJoCo cannot compile %s: %s%s" % (path, e, hint))
        self.file_timestep = model.opt.timestep
        model.opt.timestep = period_ns * 1e-9 / substeps
        served, self.served_from, self.unused_actuators = _served_joints(model, path, serve)
        names = [model.joint(j).name for j in served]
        if joint_names is not None:
            if len(joint_names) != len(served):
                raise SystemExit("mujoco_plant: --joint-names gives %d names, the model serves "
                                 "%d joints (%s)" % (len(joint_names), len(served),
                                                     ",".join(names)))
            names = list(joint_names)
        if not MIN_JOINTS <= len(served) <= MAX_JOINTS:
            raise SystemExit("mujoco_plant: %d served joints; the bridge carries 1 to 16"
                             % len(served))
        for j, name in zip(served, names):
            if not MIN_NAME <= len(name.encode("utf-8")) <= MAX_NAME:
                raise SystemExit("mujoco_plant: joint %d name %r is not 1 to 63 bytes of UTF-8 "
                                 "(use --joint-names)" % (j, name))
        self.model = model
        self.data = mujoco.MjData(model)
        self.served = served
        self.names = names
        self.joints = len(served)
        self.qadr = np.array([model.jnt_qposadr[j] for j in served])
        self.dadr = np.array([model.jnt_dofadr[j] for j in served])
        if armature is not None:
            model.dof_armature[self.dadr] = armature
        # Fixed tendons of one served joint each: friction or damping of that joint given as a
        # tendon's (a joint has one frictionloss; more rows build other friction laws).
        self.joint_tendons = []
        for t in range(model.ntendon):
            adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
            if (num == 1 and int(model.wrap_type[adr]) == int(mujoco.mjtWrap.mjWRAP_JOINT)
                    and int(model.wrap_objid[adr]) in served):
                self.joint_tendons.append((t, served.index(int(model.wrap_objid[adr]))))
        if no_joint_friction:
            model.dof_damping[self.dadr] = 0.0
            model.dof_frictionloss[self.dadr] = 0.0
            for t, _ in self.joint_tendons:
                model.tendon_damping[t] = 0.0
                model.tendon_frictionloss[t] = 0.0
        self.q0 = None
        if q0 is not None:
            if len(q0) != self.joints:
                raise SystemExit("mujoco_plant: --q0 gives %d values for %d joints"
                                 % (len(q0), self.joints))
            self.q0 = np.array(q0, dtype=float)
        self.reset()
        self._summary(path, spec_bodies, repairs, log)

    def reset(self):
        mj = self.mj
        mj.mj_resetData(self.model, self.data)
        if self.q0 is not None:
            self.data.qpos[self.qadr] = self.q0
        # A closed chain (equality constraints): its other joints follow the served ones.
        self.eq_residual = _satisfy_equalities(mj, self.np, self.model, self.data, self.dadr)
        mj.mj_forward(self.model, self.data)
        self.time_ns = 0
        self.applied = self.np.zeros(self.joints)
        self._warned = self.data.warning.number.tolist()

    def end_session(self):
        # Nothing is applied between sessions; the state itself stays where it is.
        self.applied = self.np.zeros(self.joints)

    def state(self):
        d = self.data
        return (d.qpos[self.qadr].tolist(), d.qvel[self.dadr].tolist(), self.applied.tolist())

    def step(self, effort):
        mj, m, d = self.mj, self.model, self.data
        tau = self.np.asarray(effort, dtype=float)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.dadr] = tau
        for _ in range(self.substeps):
            mj.mj_step(m, d)
        self.time_ns += self.period_ns
        self.applied = tau.copy()
        self.sim_warnings = 0
        now = d.warning.number.tolist()
        if now != self._warned:
            for i, (a, b) in enumerate(zip(self._warned, now)):
                if b != a:
                    self.sim_warnings += b - a
                    sys.stderr.write("mujoco_plant: MuJoCo warning %s (x%d) at plant time %d ns\n"
                                     % (mj.mjtWarning(i).name, b - a, self.time_ns))
            self._warned = now
        return self.state()

    def _summary(self, path, spec_bodies, repairs, log):
        mj, m = self.mj, self.model
        bodies = [m.body(i).name for i in range(m.nbody)]
        fused = [b for b in spec_bodies if b not in bodies]
        log("mujoco_plant: MuJoCo %s, model %s" % (mj.__version__, path))
        log("  %d joints, nq %d, nv %d, nu %d, %d bodies: %s"
            % (m.njnt, m.nq, m.nv, m.nu, m.nbody, ", ".join(bodies)))
        if fused:
            log("  fused into their parents (static bodies): %s" % ", ".join(fused))
        for r in repairs:
            log("  --fix-inertia changed %s" % r)
        log("  gravity %s m/s^2, integrator %s" % ([float(g) for g in m.opt.gravity],
                                                   mj.mjtIntegrator(m.opt.integrator).name))
        log("  timestep: file %g s, used %g s = period %d ns / %d substeps"
            % (self.file_timestep, m.opt.timestep, self.period_ns, self.substeps))
        log("  served joints: %d, %s" % (self.joints, self.served_from))
        for k, j in enumerate(self.served):
            dof = self.dadr[k]
            rng = ("[%g, %g]" % tuple(m.jnt_range[j])) if m.jnt_limited[j] else "unlimited"
            log("    %d %-22s %-5s range %s damping %g frictionloss %g armature %g q0 %g"
                % (k + 1, self.names[k], mj.mjtJoint(m.jnt_type[j]).name[6:].lower(), rng,
                   m.dof_damping[dof], m.dof_frictionloss[dof], m.dof_armature[dof],
                   self.data.qpos[self.qadr[k]]))
        for t, k in self.joint_tendons:
            if m.tendon_frictionloss[t] or m.tendon_damping[t]:
                log("      on %s, tendon %s: damping %g frictionloss %g"
                    % (self.names[k], m.tendon(t).name or "#%d" % t, m.tendon_damping[t],
                       m.tendon_frictionloss[t]))
        others = ["%s (%s)" % (m.joint(j).name or "#%d" % j,
                               mj.mjtJoint(m.jnt_type[j]).name[6:].lower())
                  for j in range(m.njnt) if j not in self.served]
        if others:
            log("  not served: %s" % ", ".join(others))
        if m.neq:
            log("  %d equality constraints; the joints not served are set to satisfy them "
                "(residual %.3g%s)" % (m.neq, self.eq_residual,
                                       "" if self.eq_residual < 1e-9 else ": NOT satisfied"))
        if self.unused_actuators:
            log("  actuators not used to choose the served joints (their ctrl stays 0): %s"
                % ", ".join(self.unused_actuators))


# --------------------------------------------------------------------------------------------
# Self-test (no MuJoCo): golden vectors and checks of PLANT-BRIDGE.md
# --------------------------------------------------------------------------------------------

_S = 0x01020304
_NAMES3 = ["j1", "j2", "j3"]
_PERIOD = 2_000_000

# The values PLANT-BRIDGE.md states for each golden vector ("All vectors use session
# 0x01020304, three joints named j1, j2, j3 and a period of 2 000 000 ns").
GOLDEN_MESSAGES = {
    # "A hello at node time 0"
    "hello": Message(HELLO, 3, _S, 0, 0, _PERIOD, _NAMES3),
    # "A welcome at plant time 5 ns, position (0.1, -0.2, 0.3), velocity and effort zero"
    "welcome": Message(WELCOME, 3, _S, 0, 5, _PERIOD, _NAMES3, [0.1, -0.2, 0.3],
                       [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    # "A refusal for the joint count (reason 1), text `model has 2 joints`"
    # (the document states no time for it; the vector has 0)
    "refuse": Message(REFUSE, 3, _S, 0, 0, reason=1, text="model has 2 joints"),
    # "`servo_jf` of tick 7 at 14 ms, effort (0.05, -0.1, 0.2)"
    "servo_jf": Message(SERVO_JF, 3, _S, 7, 14_000_000, effort=[0.05, -0.1, 0.2]),
    # "`measured_js` answering tick 7, plant time 16 ms, position (0.1, 0.2, 0.3), velocity
    # (-1.0, 0.5, 0.0), effort (0.05, -0.1, 0.2)"
    "measured_js": Message(MEASURED_JS, 3, _S, 7, 16_000_000, position=[0.1, 0.2, 0.3],
                           velocity=[-1.0, 0.5, 0.0], effort=[0.05, -0.1, 0.2]),
    # "A bye at node time 20 s"
    "bye": Message(BYE, 3, _S, 0, 20_000_000_000),
}


def parse_golden(text):
    """The ```golden NAME blocks of the document: name -> bytes."""
    out = {}
    for name, body in re.findall(r"^```golden[ \t]+(\S+)[ \t]*\n(.*?)^```", text, re.M | re.S):
        hexstr = re.sub(r"\s+", "", body)
        if name in out:
            raise ValueError("golden vector %r appears twice" % name)
        out[name] = bytes.fromhex(hexstr)
    return out


def _hexdiff(got, want):
    lines = []
    for off in range(0, max(len(got), len(want)), 32):
        g, w = got[off:off + 32].hex(), want[off:off + 32].hex()
        mark = "  " if g == w else "!!"
        lines.append("   %s %4d got  %s\n   %s      want %s" % (mark, off, g, mark, w))
    first = next((i for i in range(min(len(got), len(want))) if got[i] != want[i]),
                 min(len(got), len(want)))
    return "first difference at byte %d (lengths %d, %d)\n%s" % (
        first, len(got), len(want), "\n".join(lines))


def _set(buf, off, *values):
    b = bytearray(buf)
    for i, v in enumerate(values):
        b[off + i] = v
    return bytes(b)


def _put_real(buf, off, value):
    b = bytearray(buf)
    struct.pack_into("<d", b, off, value)
    return bytes(b)


def _mutations(g):
    """(description, datagram, expected check) for each check of the document's list."""
    nan, inf = float("nan"), float("inf")
    h, w, r, s, mj, by = (g["hello"], g["welcome"], g["refuse"], g["servo_jf"],
                          g["measured_js"], g["bye"])
    cases = []
    for name, v in g.items():
        cases += [
            ("%s: empty datagram" % name, b"", 1),
            ("%s: cut to 27 bytes" % name, v[:27], 1),
            ("%s: magic TLPC" % name, _set(v, 3, 0x43), 2),
            ("%s: magic lower case" % name, b"tlpb" + v[4:], 2),
            ("%s: version 0" % name, _set(v, 4, 0), 3),
            ("%s: version 2" % name, _set(v, 4, 2), 3),
            ("%s: kind 0" % name, _set(v, 5, 0), 4),
            ("%s: kind 7" % name, _set(v, 5, 7), 4),
            ("%s: joints 0" % name, _set(v, 6, 0), 5),
            ("%s: joints 17" % name, _set(v, 6, 17), 5),
            ("%s: reserved 1" % name, _set(v, 7, 1), 6),
            ("%s: session 0" % name, _set(v, 8, 0, 0, 0, 0), 7),
            ("%s: one byte more" % name, v + b"\x00", 9),
        ]
    # Order of the checks: the first failing one counts.
    cases += [
        ("servo_jf: 27 bytes and bad magic", b"XLPB" + s[4:27], 1),
        ("hello: bad magic and version 9", _set(h, 0, 0x58, 0x4c, 0x50, 0x42, 9), 2),
        ("hello: version 9 and kind 9", _set(h, 4, 9, 9), 3),
        ("welcome: kind 9 and joints 0", _set(w, 5, 9, 0), 4),
        ("servo_jf: joints 0 and reserved 1", _set(s, 6, 0, 1), 5),
        ("measured_js: reserved 1 and session 0", _set(_set(mj, 7, 1), 8, 0, 0, 0, 0), 6),
        ("hello: session 0 and name length 0", _set(_set(h, 8, 0, 0, 0, 0), 36, 0), 7),
        ("hello: name length 0 and a byte more", _set(h, 36, 0) + b"\x00", 8),
        ("servo_jf: NaN and a byte more", _put_real(s, 28, nan) + b"\x00", 9),
    ]
    # 8. Names.
    cases += [
        ("hello: name 1 length 0", _set(h, 36, 0), 8),
        ("hello: name 1 length 64", _set(h, 36, 64), 8),
        ("welcome: name 2 length 255", _set(w, 39, 255), 8),
        ("hello: last name length 3, past the end", _set(h, 42, 3), 8),
        ("hello: last name cut (one byte less)", h[:-1], 8),
        ("hello: name 1 byte 0xff (not UTF-8)", _set(h, 37, 0xFF), 8),
        ("hello: name 1 overlong '/' c0 af (not UTF-8)", _set(h, 37, 0xC0, 0xAF), 8),
        ("welcome: name 3 a lone continuation byte", _set(w, 43, 0x80), 8),
        ("hello: joints 4, the 4th name's length byte is missing", _set(h, 6, 4), 8),
        ("hello: exactly 36 bytes (period, no names)", h[:36], 8),
        ("welcome: joints 4 (4th length byte is 0x9a)", _set(w, 6, 4), 8),
        ("hello: a 64-byte name", encode(Message(HELLO, 1, _S, 0, 0, _PERIOD, ["a"]))[:36]
         + bytes([64]) + b"a" * 64, 8),
    ]
    # 9. Length (including the "fails check 9 instead" rule).
    cases += [
        ("hello: 35 bytes (too short for period_ns: check 9, not 8)", h[:35], 9),
        ("welcome: 28 bytes", w[:28], 9),
        ("welcome: 35 bytes", w[:35], 9),
        ("refuse: 29 bytes (under 30: check 9)", r[:29], 9),
        ("refuse: 28 bytes", r[:28], 9),
        ("hello: joints 2 (two names, a byte left over)", _set(h, 6, 2), 9),
        ("welcome: joints 2", _set(w, 6, 2), 9),
        ("welcome: one byte less", w[:-1], 9),
        ("welcome: states cut (names only)", w[:45], 9),
        ("refuse: text length 17 for 18 bytes", _set(r, 29, 17), 9),
        ("refuse: text length 19 for 18 bytes", _set(r, 29, 19), 9),
        ("servo_jf: one real less", s[:-8], 9),
        ("servo_jf: joints 2", _set(s, 6, 2), 9),
        ("servo_jf: joints 4", _set(s, 6, 4), 9),
        ("measured_js: one byte less", mj[:-1], 9),
        ("measured_js: joints 1", _set(mj, 6, 1), 9),
        ("bye: 8 bytes more", by + b"\x00" * 8, 9),
        ("bye: kind set to servo_jf (no effort)", _set(by, 5, SERVO_JF), 9),
        ("servo_jf: kind set to bye", _set(s, 5, BYE), 9),
    ]
    # 10. Reals finite, refuse text UTF-8.
    wpos = 28 + 8 + 9  # welcome states start after period_ns and 3 names of 3 bytes
    cases += [
        ("servo_jf: effort 1 NaN", _put_real(s, 28, nan), 10),
        ("servo_jf: effort 3 +inf", _put_real(s, 44, inf), 10),
        ("servo_jf: effort 2 -inf", _put_real(s, 36, -inf), 10),
        ("measured_js: velocity 2 NaN", _put_real(mj, 28 + 32, nan), 10),
        ("measured_js: effort 3 -inf", _put_real(mj, 28 + 64, -inf), 10),
        ("welcome: position 1 +inf", _put_real(w, wpos, inf), 10),
        ("welcome: effort 3 NaN", _put_real(w, wpos + 64, nan), 10),
        ("refuse: text byte 0xff (not UTF-8)", _set(r, 30, 0xFF), 10),
        ("refuse: text ends inside a character", r[:29] + bytes([1]) + b"\xc3", 10),
    ]
    return cases


class _FakePlant:
    """A plant without MuJoCo for the self-test: q += v dt, v += effort dt."""

    def __init__(self, names, period_ns):
        self.names = list(names)
        self.joints = len(names)
        self.period_ns = period_ns
        self.time_ns = 0
        self.q = [0.1 * (i + 1) for i in range(self.joints)]
        self.v = [0.0] * self.joints
        self.e = [0.0] * self.joints

    def state(self):
        return list(self.q), list(self.v), list(self.e)

    def step(self, effort):
        dt = self.period_ns * 1e-9
        self.v = [v + e * dt for v, e in zip(self.v, effort)]
        self.q = [q + v * dt for q, v in zip(self.q, self.v)]
        self.e = list(effort)
        self.time_ns += self.period_ns
        return self.state()

    def end_session(self):
        self.e = [0.0] * self.joints


def _server_checks():
    """The plant's handshake and lock-step rules against a fake plant. Yields (ok, text)."""
    p = _FakePlant(_NAMES3, _PERIOD)
    srv = Server(p, _PERIOD, session_timeout_s=1.0, late_every=3)

    def hello(session, n=3, names=None, period=_PERIOD):
        names = names or ["j%d" % (i + 1) for i in range(n)]
        return encode(Message(HELLO, n, session, 0, 0, period, names))

    def one(data, now):
        replies, delay = srv.handle(data, now)
        return (decode(replies[0]) if replies else None), replies, delay

    def refused(data, now, reason):
        m, _, _ = one(data, now)
        return (m is not None and m.kind == REFUSE and m.reason == reason
                and m.session == decode(data).session), m

    ok, m = refused(hello(5, n=2), 0.0, 1)
    yield ok, "hello with 2 joints -> refuse reason 1 (%r)" % (m and m.text)
    ok, m = refused(hello(5, names=["j1", "j2", "x3"]), 0.0, 2)
    yield ok, "hello with names j1,j2,x3 -> refuse reason 2 (%r)" % (m and m.text)
    ok, m = refused(hello(5, names=["j2", "j1", "j3"]), 0.0, 2)
    yield ok, "hello with names in another order -> refuse reason 2"
    ok, m = refused(hello(5, period=1_000_000), 0.0, 3)
    yield ok, "hello with period 1 ms -> refuse reason 3 (%r)" % (m and m.text)
    m, first, _ = one(hello(5), 0.0)
    yield (m is not None and m.kind == WELCOME and m.session == 5 and m.names == _NAMES3
           and m.period_ns == _PERIOD and m.position == p.q and m.time_ns == 0), \
        "good hello -> welcome with the plant's state"
    m, again, _ = one(hello(5), 0.05)
    yield again == first, "repeated hello of the session -> the same welcome"
    ok, m = refused(hello(6), 0.1, 4)
    yield ok, "hello of another session while one is alive -> refuse reason 4 (%r)" % (
        m and m.text)
    ok, m = refused(hello(6, n=1), 0.1, 1)
    yield ok, "another session with the wrong count -> reason 1 (count is checked first)"
    cmd = lambda seq, eff, session=5, n=3: encode(Message(SERVO_JF, n, session, seq,
                                                          seq * _PERIOD, effort=eff))
    m, _, delay = one(cmd(0, [1.0, 0.0, -1.0]), 0.2)
    yield (m is not None and m.kind == MEASURED_JS and m.seq == 0 and m.time_ns == _PERIOD
           and m.effort == [1.0, 0.0, -1.0] and delay == 0.0), \
        "servo_jf 0 -> measured_js seq 0, time one period, effort as applied"
    m, _, _ = one(cmd(0, [1.0, 0.0, -1.0]), 0.2)
    yield m is None and srv.counters["stale"] == 1, "servo_jf 0 again -> ignored (stale)"
    m, _, _ = one(cmd(5, [0.0, 0.0, 0.0]), 0.2)
    yield m is not None and m.seq == 5 and m.time_ns == 2 * _PERIOD, \
        "servo_jf 5 (seq jumps) -> applied, one more period"
    m, _, delay = one(cmd(6, [0.0, 0.0, 0.0]), 0.2)
    yield m is not None and delay == 1.5 * _PERIOD * 1e-9, "--late-every 3: third reply delayed"
    m, _, _ = one(cmd(4, [0.0, 0.0, 0.0]), 0.2)
    yield m is None and srv.counters["stale"] == 2, "older seq -> ignored (stale)"
    m, _, _ = one(cmd(7, [0.0, 0.0, 0.0], session=6), 0.2)
    yield m is None and srv.counters["wrong_session"] == 1, "servo_jf of another session"
    m, _, _ = one(cmd(7, [0.0, 0.0], n=2), 0.2)
    yield m is None and srv.counters["wrong_joint_count"] == 1, "servo_jf with 2 joints"
    m, again, _ = one(hello(5), 0.3)
    yield again == first, "hello of the session after commands -> still the first welcome"
    m, _, _ = one(GOLDEN_VECTORS_CACHE["measured_js"], 0.3)
    yield m is None and srv.counters["unexpected_kind"] == 1, "measured_js to the plant"
    m, _, _ = one(_set(cmd(8, [0.0] * 3), 7, 1), 0.3)
    yield m is None and srv.counters["malformed_by_check"]["c6_reserved"] == 1, \
        "malformed servo_jf -> dropped, counted under its check"
    srv.handle(encode(Message(BYE, 3, 5, 0, 0)), 0.4)
    yield srv.session is None and srv.counters["byes"] == 1, "bye -> session ended"
    m, _, _ = one(hello(6), 0.5)
    yield m is not None and m.kind == WELCOME and m.session == 6 and m.effort == [0.0] * 3, \
        "new session after bye -> welcome (state kept, nothing applied)"
    m, _, _ = one(hello(7), 0.6)
    yield m is not None and m.kind == REFUSE and m.reason == 4, "third session -> busy"
    m, _, _ = one(hello(7), 2.0)
    yield m is not None and m.kind == WELCOME and m.session == 7, \
        "after --session-timeout of silence -> the new session is welcomed"


GOLDEN_VECTORS_CACHE = {}


def self_test(doc_path):
    failures = []
    passed = 0

    def check(ok, what, detail=""):
        nonlocal passed
        if ok:
            passed += 1
        else:
            failures.append(what + (("\n" + detail) if detail else ""))

    try:
        with open(doc_path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        print("self-test: cannot read %s: %s" % (doc_path, e), file=sys.stderr)
        return 1
    vectors = parse_golden(text)
    GOLDEN_VECTORS_CACHE.update(vectors)
    check(set(vectors) == set(GOLDEN_MESSAGES),
          "golden vectors: the document has %s, the self-test knows %s"
          % (sorted(vectors), sorted(GOLDEN_MESSAGES)))
    for name, msg in GOLDEN_MESSAGES.items():
        want = vectors.get(name)
        if want is None:
            continue
        got = encode(msg)
        check(got == want, "encode %s differs from the document" % name, _hexdiff(got, want))
        try:
            dec = decode(want)
        except Malformed as e:
            check(False, "decode %s: %s" % (name, e))
            continue
        check(dec == msg, "decode %s gives other values" % name,
              "   got  %r\n   want %r" % (dec, msg))
        check(encode(dec) == want, "decode then encode %s does not give the vector back" % name)
    if set(vectors) >= set(GOLDEN_MESSAGES):
        per_check = {k: 0 for k in CHECKS}
        for what, data, expect in _mutations(vectors):
            per_check[expect] += 1
            try:
                decode(data)
                got = None
            except Malformed as e:
                got = e
            check(got is not None and got.check == expect,
                  "mutation '%s': expected check %d (%s), got %s"
                  % (what, expect, CHECKS[expect], got if got else "accepted"))
        # Not malformed: a refuse with an unknown reason is taken as 5.
        for code, want in ((0, 5), (5, 5), (6, 5), (255, 5), (4, 4)):
            m = decode(_set(vectors["refuse"], 28, code))
            check(m.reason == want and m.reason_code == code,
                  "refuse reason %d should be taken as %d, got %d" % (code, want, m.reason))
        # A 63-byte name is the longest.
        m63 = Message(HELLO, 1, _S, 0, 0, _PERIOD, ["a" * 63])
        check(decode(encode(m63)) == m63, "a 63-byte name should decode")
        n_server = 0
        for ok, what in _server_checks():
            n_server += 1
            check(ok, "plant: " + what)
        print("self-test: golden vectors %s encoded and decoded; mutations per check %s; "
              "%d plant-rule checks" % (",".join(sorted(vectors)),
                                        " ".join("%d:%d" % kv for kv in per_check.items()),
                                        n_server), file=sys.stderr)
    print("self-test: %d checks passed, %d failed (%d golden vectors, %s)"
          % (passed, len(failures), len(vectors), doc_path), file=sys.stderr)
    for f in failures:
        print("FAIL " + f, file=sys.stderr)
    return 0 if not failures else 1


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

class _Stop(Exception):
    pass


def _parse_listen(text):
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError("--listen wants HOST:PORT, got %r" % text)
    host = host.strip("[]")
    infos = socket.getaddrinfo(host, int(port), 0, socket.SOCK_DGRAM)
    family, _, _, _, addr = infos[0]
    return family, addr


def _csv_floats(text):
    return [float(x) for x in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description="MuJoCo plant for the plant bridge "
                                 "(PLANT-BRIDGE.md, version 1)")
    ap.add_argument("model", nargs="?", help="MJCF (.xml) or URDF (.urdf) file")
    ap.add_argument("--listen", type=_parse_listen, help="HOST:PORT to serve (UDP)")
    ap.add_argument("--rate-hz", type=float, default=500.0,
                    help="the rate served; a hello with another period_ns is refused (3)")
    ap.add_argument("--substeps", type=int, default=4, help="mj_step calls per period")
    ap.add_argument("--serve", metavar="NAMES",
                    help="comma-separated joints to serve, in that order (default: the joints of "
                    "the model's motors, or every hinge and slide joint if it has none)")
    ap.add_argument("--joint-names", help="comma-separated names replacing the model's")
    ap.add_argument("--q0", type=_csv_floats, help="initial positions, comma-separated")
    ap.add_argument("--late-every", type=int, default=0, metavar="K",
                    help="answer every K-th command only after 1.5 periods (serving the "
                    "commands that come meanwhile on time)")
    ap.add_argument("--once", action="store_true", help="exit 0 after the first bye")
    ap.add_argument("--session-timeout", type=float, default=1.0, metavar="S",
                    help="a session silent for S seconds is no longer alive (default 1)")
    ap.add_argument("--reset", action="store_true",
                    help="reset the model to its initial state for each new session")
    ap.add_argument("--fix-inertia", action="store_true",
                    help="repair, in memory, inertias MuJoCo refuses (prints the changes)")
    ap.add_argument("--armature", type=float, help="set every served dof's armature (kg m^2)")
    ap.add_argument("--no-joint-friction", action="store_true",
                    help="zero the served dofs' damping and frictionloss from the file (and "
                    "those of fixed tendons of one served joint)")
    ap.add_argument("--no-gravity", action="store_true",
                    help="switch the model's gravity off (a robot whose drives compensate its "
                    "gravity, as a scenario's robot.gravity_compensated says)")
    ap.add_argument("--quiet", action="store_true", help="no per-session log lines")
    ap.add_argument("--self-test", action="store_true",
                    help="check the encoder/decoder against PLANT-BRIDGE.md (no MuJoCo)")
    ap.add_argument("--doc", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  os.pardir, "PLANT-BRIDGE.md"),
                    help="PLANT-BRIDGE.md for --self-test")
    args = ap.parse_args(argv)

    if args.self_test:
        return self_test(os.path.normpath(args.doc))
    if not args.model or not args.listen:
        ap.error("MODEL and --listen are required (or --self-test)")
    if not args.rate_hz > 0 or args.substeps < 1 or args.late_every < 0:
        ap.error("--rate-hz must be > 0, --substeps >= 1, --late-every >= 0")
    period_ns = int(round(1e9 / args.rate_hz))

    def log(msg):
        sys.stderr.write(msg + "\n")
        sys.stderr.flush()

    names = args.joint_names.split(",") if args.joint_names else None
    serve = args.serve.split(",") if args.serve else None
    plant = MujocoPlant(args.model, period_ns, args.substeps, names, args.q0, args.fix_inertia,
                        args.armature, args.no_joint_friction, log, serve)
    if args.no_gravity:
        plant.model.opt.gravity[:] = 0.0
        plant.reset()
        log("mujoco_plant: gravity off (--no-gravity)")
    server = Server(plant, period_ns, args.session_timeout, args.late_every, args.once,
                    (lambda msg: None) if args.quiet else (lambda msg: log("mujoco_plant: " + msg)))
    if args.reset:
        plain_end = plant.end_session

        def end_and_reset():
            plain_end()
            plant.reset()
        plant.end_session = end_and_reset

    family, addr = args.listen
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.bind(addr)
    except OSError as e:
        log("mujoco_plant: cannot listen on %s: %s" % (addr, e))
        return 2
    sock.settimeout(0.2)
    log("mujoco_plant: listening on %s, period %d ns (%g Hz)" % (sock.getsockname(), period_ns,
                                                                 1e9 / period_ns))

    def stop(signum, frame):
        raise _Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)

    code = 0
    # Replies held back by --late-every: (due, reply, peer), sent when due while the plant goes
    # on serving the commands that come meanwhile (a late reply delays nothing else).
    pending = []
    try:
        while not server.done:
            now = time.monotonic()
            while pending and pending[0][0] <= now:
                _, reply, to = pending.pop(0)
                try:
                    sock.sendto(reply, to)
                except OSError:
                    server.counters["send_errors"] += 1
            sock.settimeout(max(1e-4, pending[0][0] - now) if pending else 0.2)
            try:
                data, peer = sock.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                continue  # e.g. an ICMP error reported on the socket
            try:
                replies, delay = server.handle(data, time.monotonic())
                server.counters["sim_warnings"] += getattr(plant, "sim_warnings", 0)
                plant.sim_warnings = 0
            except _Stop:
                raise
            except Exception:
                server.counters["internal_errors"] += 1
                log("mujoco_plant: internal error (datagram dropped):\n" + traceback.format_exc())
                continue
            if delay:
                pending.extend((time.monotonic() + delay, reply, peer) for reply in replies)
                pending.sort(key=lambda p: p[0])
                continue
            for reply in replies:
                try:
                    sock.sendto(reply, peer)
                except OSError:
                    server.counters["send_errors"] += 1
    except _Stop:
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        sock.close()
        sys.stderr.write(json.dumps(server.counters, sort_keys=False) + "\n")
        sys.stderr.flush()
    return code


if __name__ == "__main__":
    sys.exit(main())
