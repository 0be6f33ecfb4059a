//! A node's tick allocates nothing: a counting global allocator, armed only on the thread and
//! for the span of `NodeTick::tick`, over thousands of ticks with real loopback traffic in (valid
//! authenticated, unauthenticated and malformed datagrams) and out, with the watchdog running.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use teleop_core::Phantom;
use teleop_node::node::{NodeOptions, NodeTick, Role};
use teleop_node::rt::RtMode;
use teleop_node::timing::TickSlot;
use teleop_scenario::{RobotSpec, Scenario};
use teleop_wire::{encode, encode_authenticated, Key, Kind, StateMessage, MAX_DATAGRAM};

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
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_node_tick_allocates_nothing() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&root.join("configs/comparison.toml")).expect("config loads");
    let RobotSpec::Phantom(robot) = scenario.robot else { panic!("comparison uses the PHANToM") };
    let node_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let peer = UdpSocket::bind("127.0.0.1:0").expect("bind peer");
    let node_addr = node_sock.local_addr().expect("addr");
    let dir = tempfile::tempdir().expect("temp dir");
    let opts = NodeOptions {
        role: Role::Master,
        scenario: scenario.clone(),
        controller: scenario.controller,
        bind: node_addr,
        peer: peer.local_addr().expect("addr"),
        accept_from: None,
        out_dir: dir.path().to_path_buf(),
        rt: RtMode::Off,
        rt_priority: 80,
        cpu: None,
        spin_us: 0,
        start_at: None,
        key: Some(teleop_wire::Key::new([5; 32])),
    };
    let header = NodeTick::<3, Phantom>::header(Role::Master);
    let (rows, writer) = teleop_node::writer::spawn(&dir.path().join("samples.csv"), header, 1 << 14).expect("writer");
    let (events, events_rx) = crossbeam_channel::bounded(1024);
    let mut node = NodeTick::<3, Phantom>::new(&opts, &robot, node_sock, 7, rows, events).expect("node");

    let mut buf = [0u8; MAX_DATAGRAM];
    let mut counted = 0u64;
    for k in 0..6000u64 {
        // The peer sends a valid slave state every tick and some garbage every 7th.
        let t = k as f64 * 0.002;
        let msg = StateMessage::new(Kind::SlaveState, 99, k, k * 2_000_000, &[0.1 * t.sin(), 0.1, -0.1], &[0.0; 3])
            .expect("valid");
        let n = encode_authenticated(&msg, &Key::new([5; 32]), &mut buf).expect("fits");
        peer.send_to(&buf[..n], node_addr).expect("send");
        if k % 7 == 0 {
            peer.send_to(b"not a datagram of ours", node_addr).expect("send");
            // Unauthenticated and replayed datagrams are rejected too.
            let n = encode(&msg, &mut buf).expect("fits");
            peer.send_to(&buf[..n], node_addr).expect("send");
        }
        let slot =
            TickSlot { index: k, deadline_ns: k * 2_000_000, lateness_ns: 1_000, skipped: u64::from(k % 1000 == 999) };
        // Warm-up: the first ticks may fault in lazily created state (socket buffers, the queue).
        let armed = k >= 500;
        ARMED.with(|a| a.set(armed));
        node.tick(slot, k * 2_000_000 + 1_000);
        ARMED.with(|a| a.set(false));
        counted += u64::from(armed);
        // Keep the log queue from filling (events are Copy; receiving does not affect the count).
        while events_rx.try_recv().is_ok() {}
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(allocations, 0, "{allocations} allocations in {counted} ticks");
    // The ticks did real work: datagrams were received, garbage rejected, rows written.
    let summary = node.summary();
    assert!(summary["packets"]["received"].as_u64().expect("received") > 5000, "{summary:#}");
    assert!(summary["packets"]["rejected"].as_u64().expect("rejected") > 1500, "{summary:#}");
    assert!(summary["packets"]["rejected_by_reason"]["unauthenticated"].as_u64().expect("count") > 800, "{summary:#}");
    assert_eq!(summary["overruns"].as_u64(), Some(6), "{summary:#}");
    drop(node);
    assert_eq!(writer.join().expect("writer thread").expect("writer io"), 6000);
}
