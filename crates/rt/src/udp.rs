//! UDP socket settings the executables share: one `setsockopt` wrapper for `SOL_SOCKET`
//! integer options (the receive stamps of [`crate::rxstamp`], a node's receive buffer), and the
//! kernel's count of the datagrams it dropped at a socket, and the wait for a datagram of a
//! receiver thread.

use std::io;
use std::mem::size_of;
use std::net::UdpSocket;
use std::os::fd::AsRawFd;

/// `setsockopt(SOL_SOCKET, option, value)` on `socket`.
pub fn set_option(socket: &UdpSocket, option: libc::c_int, value: libc::c_int) -> io::Result<()> {
    // SAFETY: the descriptor is the open socket `socket` borrows for the call; the option value
    // is a live `c_int` of the length passed, which the kernel only reads.
    let r = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            option,
            (&value as *const libc::c_int).cast(),
            size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Wait until `socket` has a datagram (or an error, such as an ICMP report of an earlier send) to
/// read, at most `timeout`; whether it has. The handles of one socket share its non-blocking
/// flag (a `try_clone` is a `dup`), so a receiver thread whose socket the tick's handle made
/// non-blocking waits here, not in `recv`, which would return at once and spin.
pub fn wait_readable(socket: &UdpSocket, timeout: std::time::Duration) -> bool {
    let mut fd = libc::pollfd { fd: socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    let ms = libc::c_int::try_from(timeout.as_millis()).unwrap_or(libc::c_int::MAX);
    // SAFETY: one live `pollfd` of the open socket `socket` borrows for the call, count 1.
    let r = unsafe { libc::poll(&mut fd, 1, ms) };
    r > 0
}

/// Ask the kernel for a receive buffer of `bytes` on `socket` (`SO_RCVBUFFORCE` where permitted,
/// else `SO_RCVBUF`, which `net.core.rmem_max` caps); returns what it granted (Linux reports
/// twice the size asked, for its bookkeeping).
pub fn set_receive_buffer(socket: &UdpSocket, bytes: usize) -> std::io::Result<usize> {
    let fd = socket.as_raw_fd();
    let want = libc::c_int::try_from(bytes).unwrap_or(libc::c_int::MAX);
    // Past `net.core.rmem_max` where permitted (CAP_NET_ADMIN), else up to it.
    set_option(socket, libc::SO_RCVBUFFORCE, want).or_else(|_| set_option(socket, libc::SO_RCVBUF, want))?;
    let mut got: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: as above; the kernel writes at most `len` bytes into the live `got`.
    let r = unsafe {
        libc::getsockopt(fd, libc::SOL_SOCKET, libc::SO_RCVBUF, (&mut got as *mut libc::c_int).cast(), &mut len)
    };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(got.max(0) as usize)
}

/// Datagrams the kernel dropped at `socket` so far (its receive buffer was full): the `drops`
/// column of `/proc/net/udp` or `/proc/net/udp6` on the line of the socket's inode. `None` where
/// the kernel does not say (not Linux, no `/proc`).
pub fn kernel_drops(socket: &UdpSocket) -> Option<u64> {
    let link = std::fs::read_link(format!("/proc/self/fd/{}", socket.as_raw_fd())).ok()?;
    let inode = link.to_str()?.strip_prefix("socket:[")?.strip_suffix(']')?.to_owned();
    ["/proc/net/udp", "/proc/net/udp6"].iter().find_map(|table| {
        let text = std::fs::read_to_string(table).ok()?;
        drops_of(&text, &inode)
    })
}

/// The `drops` (last) column of the line of `inode` (the tenth column) in a `/proc/net/udp`
/// table.
fn drops_of(table: &str, inode: &str) -> Option<u64> {
    table.lines().skip(1).find_map(|line| {
        let cols: Vec<&str> = line.split_whitespace().collect();
        (cols.get(9) == Some(&inode)).then(|| cols.last()?.parse().ok()).flatten()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drops_column_of_the_sockets_line() {
        let table = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n\
  1: 0100007F:A1B2 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 4242 2 0000000000000000 0\n\
  2: 0100007F:C3D4 00000000:0000 07 00000000:00034000 00:00000000 00000000     0        0 777 2 0000000000000000 1234\n";
        assert_eq!(drops_of(table, "777"), Some(1234));
        assert_eq!(drops_of(table, "4242"), Some(0));
        assert_eq!(drops_of(table, "77"), None);
    }

    #[test]
    fn a_real_socket_has_a_drop_count_that_grows_when_its_buffer_overflows() {
        let rx = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let tx = UdpSocket::bind("127.0.0.1:0").expect("bind");
        assert_eq!(kernel_drops(&rx), Some(0));
        // The smallest buffer the kernel grants, then far more than it holds, never read.
        assert!(set_receive_buffer(&rx, 1).expect("SO_RCVBUF") < 8192);
        let to = rx.local_addr().expect("addr");
        for _ in 0..2000 {
            let _ = tx.send_to(&[0u8; 200], to);
        }
        assert!(kernel_drops(&rx).expect("a count") > 0);
    }
}
