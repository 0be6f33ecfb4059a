//! Kernel receive timestamps on UDP sockets (`SO_TIMESTAMPNS`): when a datagram reached the
//! socket, not when a thread got round to reading it.
//!
//! The delay proxy maps each sender's timestamps onto its own clock from the samples
//! `arrival - timestamp`, and refuses timestamps that no real clock could produce
//! (`teleop_proxy::send_time`). A receiver thread that reads late (a hypervisor stall, start-up
//! work, a preemption) stamps a backlog of datagrams with one late instant: the first of them
//! looks tens of milliseconds slower than it was, and the genuine datagrams after it look like a
//! clock that jumped ahead. The kernel stamps every datagram as it is queued, so the backlog
//! keeps its real arrival times.
//!
//! The kernel's stamp is on `CLOCK_REALTIME`. [`arrival_ns`] turns it into an instant of the
//! caller's monotonic clock through its *age*: `realtime now - stamp`, read beside the monotonic
//! `now`, so a realtime offset cancels and only a step of the realtime clock between the stamp
//! and the read can mislead it; an age that is negative or over [`MAX_AGE_NS`] is taken as that
//! and the read instant is used instead.
//!
//! The kernel turns stamping on a moment after the first socket of the system asks for it
//! (deferred work); a datagram that arrives before then is stamped when it is read, which is what
//! happened without stamps. The proxy asks when it binds, well before t = 0.

use std::io;
use std::mem::{size_of, size_of_val, MaybeUninit};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6, UdpSocket};
use std::os::fd::AsRawFd;

/// The oldest a kernel stamp may be and still be used (ns): older is a realtime clock step, not
/// a backlog.
pub const MAX_AGE_NS: i128 = 1_000_000_000;

/// A kernel receive stamp: `CLOCK_REALTIME` in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelStamp(pub i128);

/// Ask the kernel to stamp every datagram `sock` receives ([`recv_stamped`] returns the stamps).
pub fn enable(sock: &UdpSocket) -> io::Result<()> {
    crate::udp::set_option(sock, libc::SO_TIMESTAMPNS, 1)
}

/// Receive one datagram into `buf` like [`UdpSocket::recv_from`] (the same timeout, the same
/// truncation of a datagram longer than `buf`), with the kernel's stamp if it gave one.
pub fn recv_stamped(sock: &UdpSocket, buf: &mut [u8]) -> io::Result<(usize, SocketAddr, Option<KernelStamp>)> {
    let mut name = MaybeUninit::<libc::sockaddr_storage>::zeroed();
    // Room for one `timespec` control message and then some; u64 keeps it aligned for cmsghdr.
    let mut control = [0u64; 16];
    let mut iov = libc::iovec { iov_base: buf.as_mut_ptr().cast(), iov_len: buf.len() };
    // SAFETY: msghdr is plain data; all-zero is a valid empty header, filled in below.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_name = name.as_mut_ptr().cast();
    msg.msg_namelen = size_of::<libc::sockaddr_storage>() as libc::socklen_t;
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.as_mut_ptr().cast();
    msg.msg_controllen = size_of_val(&control) as _;
    let n = recvmsg(sock, &mut msg)?;
    // SAFETY: recvmsg succeeded, so it wrote `msg_namelen` bytes of a socket address into `name`
    // (zeroed beforehand, so every byte is initialised).
    let from = socket_addr(unsafe { name.assume_init_ref() }, msg.msg_namelen)?;
    Ok((n, from, stamp_of(&msg)))
}

/// `recvmsg(2)` on `sock`, retried on `EINTR`.
fn recvmsg(sock: &UdpSocket, msg: &mut libc::msghdr) -> io::Result<usize> {
    loop {
        // SAFETY: `msg` points at a name buffer, one iovec over the caller's `buf` and a control
        // buffer, each live and of the lengths recorded in it (set by `recv_stamped`); the kernel
        // writes within them.
        let n = unsafe { libc::recvmsg(sock.as_raw_fd(), msg, 0) };
        if n >= 0 {
            return Ok(n as usize);
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// The `SCM_TIMESTAMPNS` control message of a received `msg`, if any.
fn stamp_of(msg: &libc::msghdr) -> Option<KernelStamp> {
    // SAFETY: `msg` was filled by a successful recvmsg: its control buffer holds
    // `msg_controllen` bytes of well-formed control messages, which the CMSG_* macros walk
    // without leaving it; the timespec is read unaligned from the message's data.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<libc::timespec>());
                return Some(KernelStamp(ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128));
            }
            c = libc::CMSG_NXTHDR(msg, c);
        }
    }
    None
}

/// The sender's address from the `sockaddr_storage` recvmsg filled in.
fn socket_addr(s: &libc::sockaddr_storage, len: libc::socklen_t) -> io::Result<SocketAddr> {
    let len = len as usize;
    match s.ss_family as libc::c_int {
        libc::AF_INET if len >= size_of::<libc::sockaddr_in>() => {
            // SAFETY: the family says the storage holds a sockaddr_in, and it is that long;
            // sockaddr_storage is aligned for every socket address type.
            let a = unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
            let ip = Ipv4Addr::from(u32::from_be(a.sin_addr.s_addr));
            Ok(SocketAddr::V4(SocketAddrV4::new(ip, u16::from_be(a.sin_port))))
        }
        libc::AF_INET6 if len >= size_of::<libc::sockaddr_in6>() => {
            // SAFETY: as above, for sockaddr_in6.
            let a = unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>() };
            let ip = Ipv6Addr::from(a.sin6_addr.s6_addr);
            let port = u16::from_be(a.sin6_port);
            Ok(SocketAddr::V6(SocketAddrV6::new(ip, port, a.sin6_flowinfo, a.sin6_scope_id)))
        }
        _ => Err(io::Error::new(io::ErrorKind::InvalidData, "recvmsg: not an IPv4 or IPv6 sender address")),
    }
}

/// `CLOCK_REALTIME` now, in nanoseconds.
pub fn realtime_now() -> KernelStamp {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a live timespec for the kernel to fill; CLOCK_REALTIME always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    KernelStamp(ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128)
}

/// The arrival instant on the caller's monotonic clock of a datagram read at `read_ns` (that
/// clock) and `realtime` (read beside it) with kernel stamp `stamp`: `read_ns - age`, the age
/// `realtime - stamp` if it is in `0..=MAX_AGE_NS`, else `read_ns` (no stamp, or a realtime
/// step). Never after `read_ns`.
pub fn arrival_ns(read_ns: u64, realtime: KernelStamp, stamp: Option<KernelStamp>) -> u64 {
    match stamp.map(|s| realtime.0 - s.0) {
        Some(age) if (0..=MAX_AGE_NS).contains(&age) => read_ns.saturating_sub(age as u64),
        _ => read_ns,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn the_age_moves_the_arrival_back_within_bounds() {
        let now = KernelStamp(5_000_000_000_000);
        assert_eq!(arrival_ns(10_000_000, now, Some(KernelStamp(now.0 - 3_000_000))), 7_000_000);
        assert_eq!(arrival_ns(10_000_000, now, Some(now)), 10_000_000);
        // No stamp, a stamp from the future (a realtime step back), one older than 1 s (a step
        // forward): the read instant.
        assert_eq!(arrival_ns(10_000_000, now, None), 10_000_000);
        assert_eq!(arrival_ns(10_000_000, now, Some(KernelStamp(now.0 + 1))), 10_000_000);
        assert_eq!(arrival_ns(10_000_000, now, Some(KernelStamp(now.0 - MAX_AGE_NS - 1))), 10_000_000);
        // An age longer than the monotonic clock has run: its origin, not an underflow.
        assert_eq!(arrival_ns(2_000_000, now, Some(KernelStamp(now.0 - 3_000_000))), 0);
    }

    #[test]
    fn a_datagram_read_late_keeps_the_instant_it_arrived() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        enable(&rx).unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        // The kernel turns receive stamping on a moment after the first socket asks (deferred
        // work); what arrives before is stamped when read (a 10 us age seen here once).
        std::thread::sleep(Duration::from_millis(200));
        let sent = Instant::now();
        tx.send_to(b"late", rx.local_addr().unwrap()).unwrap();
        std::thread::sleep(Duration::from_millis(30));
        let mut buf = [0u8; 2];
        let (n, from, stamp) = recv_stamped(&rx, &mut buf).unwrap();
        let read = Instant::now();
        // Truncated to the buffer as recv_from does; the sender's address.
        assert_eq!((n, &buf), (2, b"la"));
        assert_eq!(from, tx.local_addr().unwrap());
        // The stamp is when it arrived, just after the send and before the 30 ms sleep: its age
        // is at least the 30 ms slept and at most the time since the send (1 ms allowed for the
        // reads of the two clocks).
        let age = realtime_now().0 - stamp.expect("a kernel stamp").0;
        let since_sent = read.duration_since(sent).as_nanos() as i128;
        assert!(age >= 30_000_000 && age <= since_sent + 1_000_000, "age {age} ns, {since_sent} ns since sent");
    }
}
