//! A node's tick allocates nothing, and neither does its receiver per datagram: a counting
//! global allocator, armed only on the test's thread and for the span of the receiver's reads and
//! of the tick, over thousands of ticks with real loopback traffic in (valid authenticated,
//! unauthenticated and malformed datagrams) and out, with the watchdog running: the whole shell
//! (socket, receiver, slot, core, row and event queues), state and wave exchanges, with and
//! without the sensor model. (The receiver runs on the test's thread here, between ticks, as its
//! thread would.)
//!
//! The allocator is global to the crate's test binary, whose tests run on parallel threads. The
//! count is therefore kept per thread (a thread-local `Option<u64>`: `None` when not armed), so
//! an allocation on any other thread (another test, the node's writer thread) can never reach
//! it; `counts_only_the_armed_thread` checks that, and that an allocation in the armed span is
//! counted (so the zero below is not the zero of a counter that never counts).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::net::UdpSocket;
use std::path::Path;
use std::sync::{Arc, Barrier};

use teleop_core::SideName;
use teleop_rt::TickSlot;
use teleop_scenario::{RobotKind, Scenario, Sides, WithRobot};
use teleop_wire::{encode, encode_authenticated, Key, Kind, StateMessage, MAX_DATAGRAM};

use crate::link::{HeardSlot, Receiver};
use crate::node::NodeTick;
use crate::tick::{CoreConfig, NodeCore};

struct Counting;

thread_local! {
    /// Allocator calls on this thread since it was armed; `None`: not armed. Const-initialised
    /// and without a destructor, so the allocator can use it at any time without allocating.
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}

fn note() {
    // `try_with`: never panic inside the allocator, even while a thread is being torn down.
    let _ = COUNT.try_with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's guarantees for `alloc` are passed on as they are.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        // SAFETY: `ptr` was allocated by `System` through this allocator with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: as for `dealloc`; `new_size` is the caller's, checked by the caller.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Run `f` with counting armed on this thread; its result and the allocator calls it made here.
fn counting<R>(f: impl FnOnce() -> R) -> (R, u64) {
    COUNT.with(|c| c.set(Some(0)));
    let r = f();
    let n = COUNT.with(|c| c.replace(None)).expect("still armed");
    (r, n)
}

#[test]
fn counts_only_the_armed_thread() {
    // An allocation (and its free) in the armed span is counted.
    let ((), n) = counting(|| drop(black_box(Vec::<u64>::with_capacity(black_box(64)))));
    assert!(n >= 2, "an allocation and a free in the armed span counted {n}");
    // Another thread allocating during the armed span is not (the barrier allocates nothing).
    let barrier = Arc::new(Barrier::new(2));
    let other = {
        let barrier = barrier.clone();
        std::thread::spawn(move || {
            barrier.wait();
            let v: Vec<Vec<u8>> = (0..1000).map(|i| vec![0u8; 16 + i]).collect();
            drop(black_box(v));
            barrier.wait();
        })
    };
    let ((), n) = counting(|| {
        barrier.wait();
        barrier.wait();
    });
    other.join().expect("allocating thread");
    assert_eq!(n, 0, "allocations of another thread were counted here");
}

const PERIOD_NS: u64 = 2_000_000;
const MASTER_SESSION: u64 = 7;

/// A slave datagram of tick `k` for `N` joints (session 99, echoing the master): a state, or a
/// small wave.
fn slave_datagram<const N: usize>(kind: Kind, k: u64, key: Option<&Key>, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let t = k as f64 * PERIOD_NS as f64 * 1e-9;
    let three = |a: f64, b: f64, c: f64| -> [f64; N] { std::array::from_fn(|j| [a, b, c][j % 3]) };
    let second = if kind == Kind::SlaveWave { three(0.05 * t.cos(), 0.02, 0.0) } else { [0.0; N] };
    let msg = StateMessage::new(kind, 99, k, k * PERIOD_NS, &three(0.1 * t.sin(), 0.1, -0.1), &second)
        .expect("valid")
        .echoing(MASTER_SESSION, 0);
    let msg = if kind == Kind::SlaveWave {
        let e = 0.5 * 0.05f64.powi(2) * (k + 1) as f64 * PERIOD_NS as f64 * 1e-9;
        let energy: [f64; N] = std::array::from_fn(|j| if j % 3 == 0 { e } else { 0.0 });
        msg.with_energy(&energy).expect("N joints")
    } else {
        msg
    };
    match key {
        Some(key) => encode_authenticated(&msg, key, buf).expect("fits"),
        None => encode(&msg, buf).expect("fits"),
    }
}

/// 6 000 ticks of a keyed master of `scenario` running `controller`, its peer on loopback sending
/// `kind` datagrams every tick and garbage, unauthenticated datagrams and the other family every
/// 7th; every 1000th tick after a missed deadline (the plant coasts over it). Asserts no
/// allocation in ticks 500 and on (before that, warm-up: the first ticks may fault in lazily
/// created state, socket buffers, the queue) and that the ticks did the work.
fn ticks_allocate_nothing(scenario: &str, controller: &str, kind: Kind) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{scenario}.toml"));
    let s = Scenario::load(&path).expect("loads");
    struct Run<'a> {
        scenario: &'a str,
        controller: &'a str,
        kind: Kind,
    }
    impl WithRobot for Run<'_> {
        type Output = ();
        fn with<const N: usize, R: RobotKind<N>>(self, s: &Scenario, sides: &Sides<N, R>) {
            ticks_allocate_nothing_with(s, sides, self.scenario, self.controller, self.kind);
        }
    }
    s.dispatch(Run { scenario, controller, kind });
}

fn ticks_allocate_nothing_with<const N: usize, R: RobotKind<N>>(
    s: &Scenario,
    sides: &Sides<N, R>,
    scenario: &str,
    controller: &str,
    kind: Kind,
) {
    let key = Key::new([5; 32]);
    let node_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let peer = UdpSocket::bind("127.0.0.1:0").expect("bind peer");
    let node_addr = node_sock.local_addr().expect("addr");
    let config = CoreConfig {
        role: SideName::Master,
        session_id: MASTER_SESSION,
        peer: peer.local_addr().expect("addr"),
        accept_from: None,
        key: Some(key.clone()),
    };
    let (core, endpoint) = NodeCore::<N, R>::new(s, sides, s.require_controller(controller).expect("has it"), config);
    let dir = tempfile::tempdir().expect("temp dir");
    let header = core.columns().header();
    let (rows, writer) = teleop_record::rows::spawn(&dir.path().join("samples.csv"), header, 1 << 14).expect("writer");
    let (events_tx, events) = crossbeam_channel::bounded(1024);
    let slot = Arc::new(HeardSlot::new(endpoint.snapshot()));
    let rx_sock = node_sock.try_clone().expect("clone");
    rx_sock.set_nonblocking(true).expect("non-blocking");
    let mut receiver = Receiver::new(rx_sock, endpoint, slot.clone());
    let mut node = NodeTick::new(core, node_sock, slot, rows, events_tx).expect("node");
    let other = if kind == Kind::SlaveWave { Kind::SlaveState } else { Kind::SlaveWave };
    let mut buf = [0u8; MAX_DATAGRAM];
    let (mut counted, mut allocations) = (0u64, 0u64);
    for k in 0..6000u64 {
        let n = slave_datagram::<N>(kind, k, Some(&key), &mut buf);
        peer.send_to(&buf[..n], node_addr).expect("send");
        if k % 7 == 0 {
            peer.send_to(b"not a datagram of ours", node_addr).expect("send");
            let n = slave_datagram::<N>(kind, k, None, &mut buf);
            peer.send_to(&buf[..n], node_addr).expect("send");
            let n = slave_datagram::<N>(other, k, Some(&key), &mut buf);
            peer.send_to(&buf[..n], node_addr).expect("send");
        }
        let skipped = u64::from(k % 1000 == 999);
        let slot = TickSlot { index: k, deadline_ns: k * PERIOD_NS, lateness_ns: 1_000, skipped };
        let now = k * PERIOD_NS + 1_000;
        let receive = |receiver: &mut Receiver<N>| while receiver.receive_one(|| now) {};
        if k >= 500 {
            let ((), n) = counting(|| {
                receive(&mut receiver);
                node.tick(slot, now)
            });
            allocations += n;
            counted += 1;
        } else {
            receive(&mut receiver);
            node.tick(slot, now);
        }
        while events.try_recv().is_ok() {}
    }
    assert_eq!(allocations, 0, "{scenario} {controller}: {allocations} allocations in {counted} ticks");
    // The ticks did real work: datagrams were received, garbage and strangers rejected, rows
    // written.
    let summary = node.summary(receiver.endpoint());
    let p = &summary.packets;
    assert!(p.received > 5000, "{p:?}");
    assert!(p.rejected_by_reason.unauthenticated > 800 && p.rejected_by_reason.kind > 800, "{p:?}");
    assert!(p.rejected_by_reason.length > 800, "{p:?}");
    assert_eq!(summary.overruns, 6);
    drop(node);
    assert_eq!(writer.join().expect("writer thread").expect("writer io"), 6000);
}

#[test]
fn a_node_tick_allocates_nothing() {
    ticks_allocate_nothing("comparison", "paper", Kind::SlaveState);
}

/// A 7-joint node: two Panda arms from their URDF (the generic chain dynamics in the plant).
#[test]
fn a_seven_joint_node_tick_allocates_nothing() {
    ticks_allocate_nothing("panda-comparison", "paper", Kind::SlaveState);
}

/// With the sensor model on (quantization, filters and seeded noise, docs/MODEL.md section 1.6).
#[test]
fn a_node_tick_with_sensors_allocates_nothing() {
    ticks_allocate_nothing("comparison-sensors-noisy", "paper", Kind::SlaveState);
}

/// A wave master (docs/CONTROLLERS.md 2.6: credits per accepted datagram, the estimated rate
/// gain's ring, the outgoing wave): valid slave waves every tick, slave states (the other family,
/// refused as `kind`) and garbage in between.
#[test]
fn a_wave_node_tick_allocates_nothing() {
    ticks_allocate_nothing("comparison", "wave", Kind::SlaveWave);
}

/// A node whose plant runs in another process (PLANT-BRIDGE.md): a fake plant on loopback
/// answers every `servo_jf` with a `measured_js` (every 50th late, after the next tick, to be
/// counted), the bridge's receiver reads on the test's thread between ticks as its thread would,
/// the tick drains its queue, settles the state and sends the command. Nothing allocates in
/// ticks 500 and on.
#[test]
fn a_node_tick_with_an_external_plant_allocates_nothing() {
    use teleop_bridge::wire::{self, Header, Kind as PlantKind, Message};
    use teleop_bridge::{LinkConfig as BridgeConfig, PlantLink};

    use crate::node::PlantIo;
    use crate::plant::{ExternalPlant, PlantReceiver, PLANT_QUEUE};

    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
    let s = Scenario::load(&path).expect("loads");
    let teleop_scenario::Setup::Phantom(sides) = &s.setup else { panic!("a PHANToM scenario") };
    let node_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let peer = UdpSocket::bind("127.0.0.1:0").expect("bind peer");
    let node_addr = node_sock.local_addr().expect("addr");
    let config = CoreConfig {
        role: SideName::Master,
        session_id: MASTER_SESSION,
        peer: peer.local_addr().expect("addr"),
        accept_from: None,
        key: None,
    };
    let (core, endpoint) = NodeCore::new(&s, sides, s.require_controller("paper").expect("has it"), config);
    // The bridge: the plant's socket and the node's, connected to each other; welcomed.
    let plant = UdpSocket::bind("127.0.0.1:0").expect("bind plant");
    plant.set_read_timeout(Some(std::time::Duration::from_secs(2))).expect("timeout");
    let bridge = UdpSocket::bind("127.0.0.1:0").expect("bind bridge");
    bridge.connect(plant.local_addr().expect("addr")).expect("connect");
    let bridge_addr = bridge.local_addr().expect("addr");
    let session = 0x77;
    let mut link =
        PlantLink::<3>::new(BridgeConfig::for_period(s.joint_names.clone(), PERIOD_NS), session).expect("ok");
    let mut pbuf = [0u8; wire::MAX_LEN];
    link.poll_hello(0, &mut pbuf).expect("hello");
    let header = |kind, seq| Header { kind, joints: 3, session, seq, time_ns: seq * PERIOD_NS };
    let n = wire::encode_welcome(
        &mut pbuf,
        header(PlantKind::Welcome, 0),
        PERIOD_NS,
        &["j1", "j2", "j3"],
        &[0.1, 0.1, -0.1],
        &[0.0; 3],
        &[0.0; 3],
    )
    .expect("welcome");
    assert_eq!(link.handle(0, &pbuf[..n]), teleop_bridge::Handled::Welcomed);
    let core = core.with_external_plant(ExternalPlant::new(link, plant.local_addr().expect("addr"), 0.002));
    let dir = tempfile::tempdir().expect("temp dir");
    let header_row = core.columns().header();
    let (rows, writer) =
        teleop_record::rows::spawn(&dir.path().join("samples.csv"), header_row, 1 << 14).expect("writer");
    let (events_tx, events) = crossbeam_channel::bounded(1024);
    let slot = Arc::new(HeardSlot::new(endpoint.snapshot()));
    let rx_sock = node_sock.try_clone().expect("clone");
    rx_sock.set_nonblocking(true).expect("non-blocking");
    let mut receiver = Receiver::new(rx_sock, endpoint, slot.clone());
    let (queue_tx, queue_rx) = crossbeam_channel::bounded(PLANT_QUEUE);
    let dropped = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let plant_rx = bridge.try_clone().expect("clone");
    plant_rx.set_nonblocking(true).expect("non-blocking");
    let mut plant_receiver = PlantReceiver::new(plant_rx, queue_tx, dropped.clone());
    let io = PlantIo::new(bridge, queue_rx, Vec::new()).expect("io");
    let mut node = NodeTick::new(core, node_sock, slot, rows, events_tx).expect("node").with_plant(io);
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut cmd = [0u8; wire::MAX_LEN];
    let (mut counted, mut allocations) = (0u64, 0u64);
    let mut late: Option<(usize, [u8; wire::MAX_LEN])> = None;
    for k in 0..3000u64 {
        let n = slave_datagram::<3>(Kind::SlaveState, k, None, &mut buf);
        peer.send_to(&buf[..n], node_addr).expect("send");
        let slot = TickSlot { index: k, deadline_ns: k * PERIOD_NS, lateness_ns: 1_000, skipped: 0 };
        let now = k * PERIOD_NS + 1_000;
        // Replies "arrive" 100 us after the last tick; the late one held back arrives now.
        let arrived = now - PERIOD_NS + 100_000;
        let receive = |receiver: &mut Receiver<3>, plant: &mut PlantReceiver| {
            while receiver.receive_one(|| now) {}
            while plant.receive_one(|| arrived) {}
        };
        let work = |node: &mut NodeTick<3, teleop_core::Phantom>| node.tick(slot, now);
        if k >= 500 {
            let ((), n) = counting(|| {
                receive(&mut receiver, &mut plant_receiver);
                work(&mut node)
            });
            allocations += n;
            counted += 1;
        } else {
            receive(&mut receiver, &mut plant_receiver);
            work(&mut node);
        }
        // The plant: the command of this tick, answered (every 50th after the next tick).
        let (len, _) = plant.recv_from(&mut cmd).expect("a servo_jf");
        let Ok(Message::ServoJf { header: h, .. }) = wire::decode(&cmd[..len]) else { panic!("not a servo_jf") };
        assert_eq!(h.seq, k);
        let mut reply = [0u8; wire::MAX_LEN];
        let q = [0.1 + 1e-5 * k as f64, 0.1, -0.1];
        let n = wire::encode_measured_js(&mut reply, header(PlantKind::MeasuredJs, k), &q, &[0.005; 3], &[0.0; 3])
            .expect("reply");
        if let Some((n, bytes)) = late.take() {
            plant.send_to(&bytes[..n], bridge_addr).expect("send");
        }
        if k % 50 == 49 {
            late = Some((n, reply));
        } else {
            plant.send_to(&reply[..n], bridge_addr).expect("send");
        }
        while events.try_recv().is_ok() {}
    }
    assert_eq!(allocations, 0, "{allocations} allocations in {counted} ticks with an external plant");
    let summary = node.summary(receiver.endpoint());
    let c = summary.plant.expect("external").counters;
    assert_eq!(c.commands_sent, 3000);
    assert!(c.replies > 2900 && c.late >= 50 && c.missing >= 59, "{c:?}");
    assert_eq!(dropped.load(std::sync::atomic::Ordering::Relaxed), 0);
    drop(node);
    assert_eq!(writer.join().expect("writer thread").expect("writer io"), 3000);
}
