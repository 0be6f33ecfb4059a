//! `flood`: send valid-looking datagrams with a wrong tag to a node, paced or as fast as the
//! socket takes them, for the flood benchmark of BENCHMARKS.md (a local process flooding an
//! authenticated node). Each datagram is a well-formed, tagged 3-joint master state of protocol
//! version 2 or 3 whose tag is random: a keyed node counts every one it reads as `bad_tag`.
//!
//! ```text
//! flood --to 127.0.0.1:47002 --rate 20000 --duration 3 [--start-at-unix-ms MS] [--version 3]
//! flood --to 127.0.0.1:47002 --rate 0 --duration 3        # unpaced
//! ```
//!
//! Paced, it sends each millisecond the datagrams due by then. Prints the number sent and the session times of the first and the last (s after
//! `--start-at-unix-ms`, when given).

use std::net::{SocketAddr, UdpSocket};
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

struct Args {
    to: SocketAddr,
    rate: f64,
    duration: f64,
    start_ms: Option<u64>,
    at_s: f64,
    version: u16,
}

fn usage() -> ExitCode {
    eprintln!(
        "usage: flood --to ADDR --rate HZ (0: unpaced) --duration S [--start-at-unix-ms MS --at S] [--version 2|3]"
    );
    ExitCode::from(2)
}

fn parse() -> Option<Args> {
    let mut a =
        Args { to: "127.0.0.1:0".parse().ok()?, rate: 0.0, duration: 0.0, start_ms: None, at_s: 0.0, version: 3 };
    let mut it = std::env::args().skip(1);
    let mut to = None;
    while let Some(flag) = it.next() {
        let v = it.next()?;
        match flag.as_str() {
            "--to" => to = Some(v.parse().ok()?),
            "--rate" => a.rate = v.parse().ok()?,
            "--duration" => a.duration = v.parse().ok()?,
            "--start-at-unix-ms" => a.start_ms = Some(v.parse().ok()?),
            "--at" => a.at_s = v.parse().ok()?,
            "--version" => a.version = v.parse().ok()?,
            _ => return None,
        }
    }
    a.to = to?;
    (a.duration > 0.0 && a.rate >= 0.0 && (a.version == 2 || a.version == 3)).then_some(a)
}

/// A tagged 3-joint master state (kind 1) of `version` with a random-looking tag.
fn datagram(version: u16, seq: u64) -> Vec<u8> {
    let mut b = Vec::with_capacity(128);
    b.extend_from_slice(b"TLOP");
    b.extend_from_slice(&version.to_le_bytes());
    b.push(1);
    b.push(3);
    for v in [0x0bad_5eed_u64, seq, seq * 2_000_000, 0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&1u32.to_le_bytes());
    if version >= 3 {
        b.extend_from_slice(&[0u8; 8]);
    }
    for _ in 0..6 {
        b.extend_from_slice(&0.0f64.to_le_bytes());
    }
    let mut x = seq.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    for _ in 0..16 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        b.push(x as u8);
    }
    b
}

fn session_s(start_ms: Option<u64>) -> f64 {
    let now = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
    start_ms.map_or(0.0, |ms| now - ms as f64 / 1000.0)
}

fn main() -> ExitCode {
    let Some(a) = parse() else { return usage() };
    let Ok(socket) = UdpSocket::bind("127.0.0.1:0") else {
        eprintln!("flood: cannot bind a UDP socket");
        return ExitCode::FAILURE;
    };
    let wait = a.at_s - session_s(a.start_ms);
    if a.start_ms.is_some() && wait > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(wait));
    }
    let first = session_s(a.start_ms);
    let begin = Instant::now();
    let mut sent = 0u64;
    let mut failed = 0u64;
    let template: Vec<Vec<u8>> = (0..1024).map(|i| datagram(a.version, i)).collect();
    // Paced: each millisecond, as many as the rate has accrued by then (sleeping in between, so
    // the flooder takes little CPU); unpaced: back to back.
    while begin.elapsed().as_secs_f64() < a.duration {
        let due = if a.rate > 0.0 { (begin.elapsed().as_secs_f64() * a.rate) as u64 } else { sent + failed + 1 };
        while sent + failed < due {
            match socket.send_to(&template[((sent + failed) % 1024) as usize], a.to) {
                Ok(_) => sent += 1,
                Err(_) => failed += 1,
            }
        }
        if a.rate > 0.0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let last = session_s(a.start_ms);
    println!("flood: sent {sent} (send errors {failed}) from {first:.3} s to {last:.3} s");
    ExitCode::SUCCESS
}
