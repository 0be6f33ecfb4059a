//! The forwarder allocates nothing after warm-up: a counting global allocator, armed only on the
//! test thread and only around `handle`, `poll_timeout`, `poll_release` and `on_sent`, over 20 s
//! of both directions at 500 Hz under the paper's delays with loss, duplication, jitter, tag
//! verification, and refused datagrams (a stranger's, a forged tag, an implausible timestamp),
//! on a fake clock.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use std::net::SocketAddr;
use teleop_core::delay::DelayProfile;

use teleop_proxy::{Direction, DirectionSettings, Forwarder, Handled, Impairments, Refusal};
use teleop_wire::{encode_authenticated, Key, Kind, StateMessage, MAX_DATAGRAM};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if ARMED.with(|a| a.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's contract for `alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        // SAFETY: `ptr` was allocated by `System` with `layout` (every allocation goes there).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: as for `dealloc`; the caller's contract for `realloc` is passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Count the allocations of `f` on this thread.
fn counted<T>(f: impl FnOnce() -> T) -> T {
    ARMED.with(|a| a.set(true));
    let v = f();
    ARMED.with(|a| a.set(false));
    v
}

#[test]
fn forwarding_allocates_nothing_after_warm_up() {
    let imp = Impairments { loss: 0.05, duplicate: 0.05, jitter_us: 200.0, ..Default::default() };
    let master: SocketAddr = "127.0.0.1:47100".parse().expect("address");
    let slave: SocketAddr = "127.0.0.1:47101".parse().expect("address");
    let stranger: SocketAddr = "127.0.0.1:47999".parse().expect("address");
    let key = Key::new([5; 32]);
    let mut f = Forwarder::new(
        DirectionSettings { profile: DelayProfile::PAPER_MASTER, impairments: imp, source: master },
        DirectionSettings { profile: DelayProfile::PAPER_SLAVE, impairments: imp, source: slave },
        3,
        Some(key.clone()),
    );
    let mut refused = 0u64;
    let mut bufs = [[0u8; MAX_DATAGRAM]; 2];
    let mut lens = [0usize; 2];
    let q = [0.1, -0.5, 1.0];
    let qd = [0.0, 2.0, -0.25];
    let period = 2_000_000u64;
    // Warm-up: 5 s (more than one period of 0.6 sin^2 t's queue growth); then count over 20 s.
    let warm_up = 2_500u64;
    let mut released = 0u64;
    for k in 0..warm_up + 10_000 {
        if k == warm_up {
            ALLOCATIONS.store(0, Ordering::Relaxed);
        }
        let now = k * period;
        for (i, (dir, kind, from)) in
            [(Direction::MasterToSlave, Kind::MasterState, master), (Direction::SlaveToMaster, Kind::SlaveState, slave)]
                .into_iter()
                .enumerate()
        {
            let arrival = now + 40_000 + (k % 7) * 5_000;
            // Every 100th datagram from a stranger, every 100th (another) with a forged tag:
            // refused; every 100th (another) 10 s ahead: mapped at arrival.
            let (from, ts, forged) = match k % 100 {
                97 => (stranger, now, false),
                98 => (from, now, true),
                99 => (from, now + 10_000_000_000, false),
                _ => (from, now, false),
            };
            let m = StateMessage::new(kind, 9, k, ts, &q, &qd).expect("3 joints");
            lens[i] = encode_authenticated(&m, &key, &mut bufs[i]).expect("fits");
            if forged {
                bufs[i][lens[i] - 1] ^= 1;
            }
            let h = counted(|| f.handle(arrival, dir, from, &bufs[i][..lens[i]]));
            if let Handled::Refused(why) = h {
                assert!(k % 100 == 97 || k % 100 == 98, "datagram {k}: {why:?}");
                assert!(Refusal::ALL.contains(&why));
                refused += 1;
            }
        }
        // Release everything due before the next tick, each at its instant.
        let until = now + period;
        counted(|| {
            while let Some(t) = f.poll_timeout().filter(|t| *t < until) {
                while let Some(r) = f.poll_release(t) {
                    let _ = f.on_sent(&r, t + 3_000);
                    released += 1;
                }
            }
        });
    }
    assert!(released > 20_000, "{released} released");
    assert_eq!(refused, 2 * 2 * (warm_up + 10_000) / 100, "refused: a stranger, a forged tag");
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0, "allocations after warm-up");
}
