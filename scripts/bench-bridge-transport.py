#!/usr/bin/env python3
"""The plant bridge's transport, measured (BENCHMARKS.md, "Plant bridge"): the round trip of one
bridge-sized message (a 100-byte servo_jf out, a 100-byte measured_js back) between two processes
on this host, paced at the node's rate, over

- loopback UDP (what the bridge uses), the peer blocking in recvfrom; and
- a shared-memory ring (multiprocessing.shared_memory), the peer busy-polling a sequence word,
  the fastest a ring can answer (and a core kept busy for it).

Both peers are Python, as scripts/mujoco_plant.py is, so the difference is the transport's.

    python3 scripts/bench-bridge-transport.py [--rate-hz 500] [--count 5000]
"""

import argparse
import multiprocessing as mp
import socket
import time
from multiprocessing import shared_memory

SIZE = 100


def quantiles(xs):
    xs = sorted(xs)
    q = lambda p: xs[min(len(xs) - 1, int(p * len(xs)))]
    return "p50 %.1f us, p99 %.1f us, p99.9 %.1f us, max %.1f us (%d round trips)" % (
        q(0.5) * 1e6, q(0.99) * 1e6, q(0.999) * 1e6, xs[-1] * 1e6, len(xs))


def udp_peer(port, count):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    for _ in range(count):
        data, peer = s.recvfrom(2048)
        s.sendto(data, peer)


def udp(rate_hz, count):
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    p = mp.Process(target=udp_peer, args=(port, count + 1))
    p.start()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(2.0)
    msg = bytes(SIZE)
    while True:  # until the peer is bound
        try:
            s.sendto(msg, ("127.0.0.1", port))
            s.recvfrom(2048)
            break
        except (ConnectionRefusedError, socket.timeout):
            time.sleep(0.05)
    out = []
    period = 1.0 / rate_hz
    next_t = time.perf_counter()
    for _ in range(count):
        next_t += period
        while time.perf_counter() < next_t:
            time.sleep(max(0.0, next_t - time.perf_counter() - 2e-4))
        t0 = time.perf_counter()
        s.sendto(msg, ("127.0.0.1", port))
        s.recvfrom(2048)
        out.append(time.perf_counter() - t0)
    p.join()
    return out


def shm_peer(name, count):
    m = shared_memory.SharedMemory(name=name)
    buf = m.buf
    # The sequence words through a view of 8-byte items: one store each (struct.pack_into
    # zeroes its bytes before it writes them, which a spinning reader can see).
    seqs = buf.cast("Q")
    last = 0
    for _ in range(count):
        while seqs[0] == last:
            pass
        last = seqs[0]
        buf[16 + SIZE:16 + 2 * SIZE] = bytes(buf[16:16 + SIZE])  # the reply
        seqs[1] = last
    seqs.release()
    del buf
    m.close()


def shm(rate_hz, count):
    m = shared_memory.SharedMemory(create=True, size=16 + 2 * SIZE)
    buf = m.buf
    seqs = buf.cast("Q")
    seqs[0] = seqs[1] = 0
    p = mp.Process(target=shm_peer, args=(m.name, count))
    p.start()
    time.sleep(0.3)
    out = []
    period = 1.0 / rate_hz
    next_t = time.perf_counter()
    msg = bytes(SIZE)
    for k in range(1, count + 1):
        next_t += period
        while time.perf_counter() < next_t:
            time.sleep(max(0.0, next_t - time.perf_counter() - 2e-4))
        t0 = time.perf_counter()
        buf[16:16 + SIZE] = msg
        seqs[0] = k
        while seqs[1] != k:
            pass
        out.append(time.perf_counter() - t0)
    p.join()
    seqs.release()
    del buf
    m.close()
    m.unlink()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--count", type=int, default=5000)
    a = ap.parse_args()
    print("loopback UDP:        " + quantiles(udp(a.rate_hz, a.count)))
    print("shared-memory ring:  " + quantiles(shm(a.rate_hz, a.count)))


if __name__ == "__main__":
    main()
