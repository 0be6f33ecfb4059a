//! `teleop-wire`: the datagram that carries one side's timestamped joint state.
//!
//! The byte layout is documented in `PROTOCOL.md` at the repository root and pinned by the golden
//! vectors at the bottom of this file. Encoding goes through `bincode = 2.0.1` with a fixed-int,
//! little-endian configuration, behind this module: nothing outside it knows bincode is used,
//! and the layout is simple enough to be written by hand if bincode is ever replaced.
//!
//! ```text
//! off      size  type      field
//! 0        4     [u8; 4]   magic "TLOP"
//! 4        2     u16 LE    protocol version (1)
//! 6        1     u8        kind: 1 master state, 2 slave state
//! 7        1     u8        joint count n, 1..=8
//! 8        8     u64 LE    session id (random per node run)
//! 16       8     u64 LE    sequence number (0, 1, 2, ... per session)
//! 24       8     u64 LE    sender's monotonic timestamp, ns since its session start
//! 32       4     u32 LE    flags: bit 0 = authenticated (a tag follows); other bits 0
//! 36       8 n   f64 LE    q   (rad)
//! 36 + 8n  8 n   f64 LE    qdot (rad/s)
//! 36 + 16n 16    [u8; 16]  only when authenticated: keyed BLAKE3 of bytes 0 .. 36 + 16n,
//!                          truncated to 16 bytes
//! total    36 + 16 n bytes (84 for n = 3), 100 when authenticated
//! ```
//!
//! Guarantees: [`decode`] never panics on any input; it returns a typed [`DecodeError`] for a
//! wrong magic, version, kind, joint count or length, set flags, and non-finite numbers.
//! Neither function allocates.

use bincode::{Decode, Encode};

/// `"TLOP"`.
pub const MAGIC: [u8; 4] = *b"TLOP";
/// The protocol version this crate speaks.
pub const VERSION: u16 = 1;
/// Largest joint count a datagram can carry.
pub const MAX_JOINTS: usize = 8;
/// Bytes before the joint values.
pub const HEADER_LEN: usize = 36;
/// Length of the authentication tag.
pub const TAG_LEN: usize = 16;
/// Flag bit 0: the datagram carries a [`TAG_LEN`]-byte tag after the joint values.
pub const FLAG_AUTH: u32 = 1;
/// Largest datagram of this protocol (with room for a trailing authentication tag).
pub const MAX_DATAGRAM: usize = HEADER_LEN + 16 * MAX_JOINTS + 32;

/// A 32-byte pre-shared key for the keyed BLAKE3 tag. `Debug` does not show it.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl Key {
    pub fn new(bytes: [u8; 32]) -> Key {
        Key(bytes)
    }

    fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        let full = blake3::keyed_hash(&self.0, data);
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full.as_bytes()[..TAG_LEN]);
        t
    }
}

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Key(<32 bytes, not shown>)")
    }
}

/// Which side sent the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    MasterState = 1,
    SlaveState = 2,
}

impl Kind {
    pub fn from_byte(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::MasterState),
            2 => Some(Kind::SlaveState),
            _ => None,
        }
    }
}

/// One side's joint state at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateMessage {
    pub kind: Kind,
    pub session_id: u64,
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub flags: u32,
    joints: u8,
    q: [f64; MAX_JOINTS],
    qd: [f64; MAX_JOINTS],
}

impl StateMessage {
    /// A message for `q.len()` joints. `None` if `q` and `qd` differ in length or the length is
    /// not in `1..=MAX_JOINTS`.
    pub fn new(kind: Kind, session_id: u64, sequence: u64, timestamp_ns: u64, q: &[f64], qd: &[f64]) -> Option<Self> {
        let n = q.len();
        if n == 0 || n > MAX_JOINTS || qd.len() != n {
            return None;
        }
        let mut m = StateMessage {
            kind,
            session_id,
            sequence,
            timestamp_ns,
            flags: 0,
            joints: n as u8,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
        };
        m.q[..n].copy_from_slice(q);
        m.qd[..n].copy_from_slice(qd);
        Some(m)
    }

    pub fn joints(&self) -> usize {
        self.joints as usize
    }

    pub fn q(&self) -> &[f64] {
        &self.q[..self.joints()]
    }

    pub fn qd(&self) -> &[f64] {
        &self.qd[..self.joints()]
    }

    /// Encoded length in bytes.
    pub fn encoded_len(&self) -> usize {
        encoded_len(self.joints())
    }
}

/// Encoded length for `n` joints.
pub const fn encoded_len(n: usize) -> usize {
    HEADER_LEN + 16 * n
}

/// Why a datagram was rejected. Each variant is a distinct, countable reason.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    TooShort { len: usize },
    #[error("wrong magic {found:02x?} (expected \"TLOP\")")]
    BadMagic { found: [u8; 4] },
    #[error("unsupported protocol version {found} (this build speaks {VERSION})")]
    BadVersion { found: u16 },
    #[error("unknown message kind {found}")]
    BadKind { found: u8 },
    #[error("joint count {found} is not in 1..={MAX_JOINTS}")]
    BadJointCount { found: u8 },
    #[error("datagram of {len} bytes, expected {expected} for its joint count")]
    BadLength { len: usize, expected: usize },
    #[error("unknown flag bits {found:#x}")]
    BadFlags { found: u32 },
    #[error("non-finite {field}[{index}]")]
    NonFinite { field: &'static str, index: usize },
    #[error("datagram is not authenticated, and a key is configured")]
    Unauthenticated,
    #[error("authentication tag does not match (wrong key or altered datagram)")]
    BadTag,
}

/// The buffer is too small for the message (a programming error: use [`MAX_DATAGRAM`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("buffer of {len} bytes is too small for a {needed}-byte datagram")]
pub struct EncodeError {
    pub len: usize,
    pub needed: usize,
}

/// The fixed header, as bincode encodes it (declaration order = wire order).
#[derive(Debug, Clone, Copy, Encode, Decode)]
struct Header {
    magic: [u8; 4],
    version: u16,
    kind: u8,
    joints: u8,
    session_id: u64,
    sequence: u64,
    timestamp_ns: u64,
    flags: u32,
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_little_endian().with_fixed_int_encoding()
}

/// Encode into `buf`, returning the length written.
pub fn encode(msg: &StateMessage, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let needed = msg.encoded_len();
    if buf.len() < needed {
        return Err(EncodeError { len: buf.len(), needed });
    }
    let header = Header {
        magic: MAGIC,
        version: VERSION,
        kind: msg.kind as u8,
        joints: msg.joints,
        session_id: msg.session_id,
        sequence: msg.sequence,
        timestamp_ns: msg.timestamp_ns,
        flags: msg.flags,
    };
    let mut at = put(&header, &mut buf[..needed], 0);
    for x in msg.q().iter().chain(msg.qd()) {
        at = put(x, &mut buf[..needed], at);
    }
    debug_assert_eq!(at, needed);
    Ok(needed)
}

/// Encode one value at `at`; the caller has checked the room, so bincode cannot fail here.
fn put<T: Encode>(value: &T, buf: &mut [u8], at: usize) -> usize {
    match bincode::encode_into_slice(value, &mut buf[at..], config()) {
        Ok(n) => at + n,
        // Unreachable: the length was checked against `encoded_len`.
        Err(_) => buf.len(),
    }
}

/// Encode with [`FLAG_AUTH`] set and the keyed tag appended; returns the length written.
pub fn encode_authenticated(msg: &StateMessage, key: &Key, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let body = msg.encoded_len();
    let needed = body + TAG_LEN;
    if buf.len() < needed {
        return Err(EncodeError { len: buf.len(), needed });
    }
    let mut m = *msg;
    m.flags |= FLAG_AUTH;
    encode(&m, buf)?;
    let tag = key.tag(&buf[..body]);
    buf[body..needed].copy_from_slice(&tag);
    Ok(needed)
}

/// Decode a datagram that must carry a valid tag under `key` (checked in constant time before
/// anything else of the datagram is trusted).
pub fn decode_authenticated(bytes: &[u8], key: &Key) -> Result<StateMessage, DecodeError> {
    let msg = decode(bytes)?;
    if msg.flags & FLAG_AUTH == 0 {
        return Err(DecodeError::Unauthenticated);
    }
    let body = bytes.len() - TAG_LEN;
    let want = key.tag(&bytes[..body]);
    let diff = want.iter().zip(&bytes[body..]).fold(0u8, |acc, (a, b)| acc | (a ^ b));
    if diff != 0 {
        return Err(DecodeError::BadTag);
    }
    Ok(msg)
}

/// Decode and check a datagram. An authenticated datagram is accepted with its tag *unchecked*
/// (for a receiver without a key); use [`decode_authenticated`] to require and check it.
pub fn decode(bytes: &[u8]) -> Result<StateMessage, DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::TooShort { len: bytes.len() });
    }
    let header: Header = get(&bytes[..HEADER_LEN]).ok_or(DecodeError::TooShort { len: bytes.len() })?;
    if header.magic != MAGIC {
        return Err(DecodeError::BadMagic { found: header.magic });
    }
    if header.version != VERSION {
        return Err(DecodeError::BadVersion { found: header.version });
    }
    let kind = Kind::from_byte(header.kind).ok_or(DecodeError::BadKind { found: header.kind })?;
    let n = header.joints as usize;
    if n == 0 || n > MAX_JOINTS {
        return Err(DecodeError::BadJointCount { found: header.joints });
    }
    if header.flags & !FLAG_AUTH != 0 {
        return Err(DecodeError::BadFlags { found: header.flags });
    }
    let tag = if header.flags & FLAG_AUTH != 0 { TAG_LEN } else { 0 };
    let expected = encoded_len(n) + tag;
    if bytes.len() != expected {
        return Err(DecodeError::BadLength { len: bytes.len(), expected });
    }
    let mut q = [0.0; MAX_JOINTS];
    let mut qd = [0.0; MAX_JOINTS];
    for (field, out, base) in [("q", &mut q, HEADER_LEN), ("qd", &mut qd, HEADER_LEN + 8 * n)] {
        for (index, slot) in out.iter_mut().take(n).enumerate() {
            let at = base + 8 * index;
            let x: f64 = get(&bytes[at..at + 8]).ok_or(DecodeError::BadLength { len: bytes.len(), expected })?;
            if !x.is_finite() {
                return Err(DecodeError::NonFinite { field, index });
            }
            *slot = x;
        }
    }
    Ok(StateMessage {
        kind,
        session_id: header.session_id,
        sequence: header.sequence,
        timestamp_ns: header.timestamp_ns,
        flags: header.flags,
        joints: header.joints,
        q,
        qd,
    })
}

/// The header fields a forwarder needs, read without checking the rest of the datagram (the
/// delay proxy forwards every datagram, authenticated or not, and leaves judging it to the nodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeaderView {
    pub kind: u8,
    pub session_id: u64,
    pub sequence: u64,
    pub timestamp_ns: u64,
}

/// Read the header of anything that starts with the magic and is at least [`HEADER_LEN`] long.
pub fn peek_header(bytes: &[u8]) -> Option<HeaderView> {
    if bytes.len() < HEADER_LEN {
        return None;
    }
    let h: Header = get(&bytes[..HEADER_LEN])?;
    (h.magic == MAGIC).then_some(HeaderView {
        kind: h.kind,
        session_id: h.session_id,
        sequence: h.sequence,
        timestamp_ns: h.timestamp_ns,
    })
}

fn get<T: Decode<()>>(bytes: &[u8]) -> Option<T> {
    bincode::decode_from_slice(bytes, config()).ok().map(|(v, _)| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The golden vector of PROTOCOL.md: a slave state, session 0x0102030405060708, sequence 42,
    /// timestamp 2 ms, q = [0.1, -0.5, 1.0], qd = [0.0, 2.0, -0.25].
    const GOLDEN: [u8; 84] = [
        0x54, 0x4c, 0x4f, 0x50, // magic "TLOP"
        0x01, 0x00, // version 1
        0x02, // kind: slave state
        0x03, // 3 joints
        0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // session id
        0x2a, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // sequence 42
        0x80, 0x84, 0x1e, 0x00, 0x00, 0x00, 0x00, 0x00, // timestamp 2 000 000 ns
        0x00, 0x00, 0x00, 0x00, // flags
        0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, // q1 = 0.1
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf, // q2 = -0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, // q3 = 1.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // qd1 = 0.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x40, // qd2 = 2.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0xbf, // qd3 = -0.25
    ];

    fn golden_message() -> StateMessage {
        StateMessage::new(Kind::SlaveState, 0x0102030405060708, 42, 2_000_000, &[0.1, -0.5, 1.0], &[0.0, 2.0, -0.25])
            .expect("3 joints")
    }

    #[test]
    fn encodes_the_golden_vector() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&golden_message(), &mut buf).expect("fits");
        assert_eq!(&buf[..n], &GOLDEN[..]);
    }

    #[test]
    fn decodes_the_golden_vector() {
        assert_eq!(decode(&GOLDEN), Ok(golden_message()));
    }

    #[test]
    fn rejects_each_bad_field_with_its_reason() {
        let mut b = GOLDEN;
        b[0] = b'X';
        assert_eq!(decode(&b), Err(DecodeError::BadMagic { found: *b"XLOP" }));
        let mut b = GOLDEN;
        b[4] = 2;
        assert_eq!(decode(&b), Err(DecodeError::BadVersion { found: 2 }));
        let mut b = GOLDEN;
        b[6] = 7;
        assert_eq!(decode(&b), Err(DecodeError::BadKind { found: 7 }));
        let mut b = GOLDEN;
        b[7] = 0;
        assert_eq!(decode(&b), Err(DecodeError::BadJointCount { found: 0 }));
        let mut b = GOLDEN;
        b[7] = 9;
        assert_eq!(decode(&b), Err(DecodeError::BadJointCount { found: 9 }));
        let mut b = GOLDEN;
        b[7] = 2;
        assert_eq!(decode(&b), Err(DecodeError::BadLength { len: 84, expected: 68 }));
        assert_eq!(decode(&GOLDEN[..83]), Err(DecodeError::BadLength { len: 83, expected: 84 }));
        assert_eq!(decode(&GOLDEN[..10]), Err(DecodeError::TooShort { len: 10 }));
        let mut b = GOLDEN;
        b[32] = 2;
        assert_eq!(decode(&b), Err(DecodeError::BadFlags { found: 2 }));
        let mut b = GOLDEN;
        b[32] = 1;
        assert_eq!(decode(&b), Err(DecodeError::BadLength { len: 84, expected: 100 }));
        let mut b = GOLDEN;
        b[36 + 8 * 4..36 + 8 * 5].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "qd", index: 1 }));
        let mut b = GOLDEN;
        b[36..44].copy_from_slice(&f64::INFINITY.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "q", index: 0 }));
    }

    #[test]
    fn peek_reads_the_header_only() {
        let h = peek_header(&GOLDEN).expect("header");
        assert_eq!((h.kind, h.session_id, h.sequence, h.timestamp_ns), (2, 0x0102030405060708, 42, 2_000_000));
        assert_eq!(peek_header(&GOLDEN[..36]).map(|h| h.sequence), Some(42));
        assert_eq!(peek_header(&GOLDEN[..35]), None);
        let mut b = GOLDEN;
        b[1] = 0;
        assert_eq!(peek_header(&b), None);
    }

    /// The authenticated golden vector of PROTOCOL.md: the same message with flag bit 0 set,
    /// under the key 00 01 02 .. 1f. (Cross-checked with the Python `blake3` package:
    /// `blake3.blake3(body, key=bytes(range(32))).digest()[:16]`.)
    const GOLDEN_AUTH_TAG: [u8; TAG_LEN] =
        [0xa4, 0x01, 0x74, 0xd0, 0xc8, 0x05, 0x0e, 0x0b, 0x8f, 0x4c, 0x0b, 0xae, 0xd5, 0x1f, 0x94, 0xfc];

    fn golden_key() -> Key {
        Key::new(std::array::from_fn(|i| i as u8))
    }

    #[test]
    fn authenticated_golden_vector() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_authenticated(&golden_message(), &golden_key(), &mut buf).expect("fits");
        assert_eq!(n, 100);
        let mut body = GOLDEN;
        body[32] = 1;
        assert_eq!(&buf[..84], &body[..]);
        assert_eq!(&buf[84..100], &GOLDEN_AUTH_TAG[..], "tag {:02x?}", &buf[84..100]);
        let m = decode_authenticated(&buf[..n], &golden_key()).expect("valid");
        assert_eq!((m.sequence, m.q()), (42, &[0.1, -0.5, 1.0][..]));
    }

    #[test]
    fn authentication_rejects_wrong_key_alteration_and_plain() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_authenticated(&golden_message(), &golden_key(), &mut buf).expect("fits");
        let other = Key::new([7; 32]);
        assert_eq!(decode_authenticated(&buf[..n], &other), Err(DecodeError::BadTag));
        for i in [0usize, 8, 16, 24, 40, 83, 84, 99] {
            let mut b = buf;
            b[i] ^= 0x01;
            let r = decode_authenticated(&b[..n], &golden_key());
            assert!(r.is_err(), "flipping byte {i} was accepted");
        }
        assert_eq!(decode_authenticated(&GOLDEN, &golden_key()), Err(DecodeError::Unauthenticated));
        // A keyless receiver still reads it.
        assert!(decode(&buf[..n]).is_ok());
        assert_eq!(format!("{:?}", golden_key()), "Key(<32 bytes, not shown>)");
    }

    #[test]
    fn encode_refuses_a_small_buffer() {
        let mut small = [0u8; 40];
        assert_eq!(encode(&golden_message(), &mut small), Err(EncodeError { len: 40, needed: 84 }));
    }

    #[test]
    fn new_checks_lengths() {
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[], &[]).is_none());
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[0.0; 9], &[0.0; 9]).is_none());
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[0.0; 2], &[0.0; 3]).is_none());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000)
        ))]

        /// Arbitrary bytes never panic the decoder; whatever it accepts re-encodes to the same bytes.
        #[test]
        fn decoder_total_on_arbitrary_bytes(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..200)) {
            if let Ok(m) = decode(&bytes) {
                let mut buf = [0u8; MAX_DATAGRAM];
                let n = encode(&m, &mut buf).expect("fits");
                proptest::prop_assert_eq!(&buf[..n], &bytes[..]);
            }
        }

        /// Single-byte corruptions of a valid datagram (which reach the deeper checks that random
        /// bytes rarely pass) never panic, and are either rejected or decode to a valid message.
        #[test]
        fn decoder_total_on_mutated_golden(pos in 0usize..100, val in proptest::prelude::any::<u8>(), cut in 0usize..=100) {
            let mut original = [0u8; MAX_DATAGRAM];
            let n = encode_authenticated(&golden_message(), &golden_key(), &mut original).expect("fits");
            let mut buf = original;
            buf[pos % n] = val;
            let len = cut.min(n);
            if let Ok(m) = decode(&buf[..len]) {
                proptest::prop_assert!(m.q().iter().chain(m.qd()).all(|x| x.is_finite()));
            }
            // Any real change (or truncation) of an authenticated datagram must be caught.
            if buf[..len] != original[..n] {
                proptest::prop_assert!(decode_authenticated(&buf[..len], &golden_key()).is_err());
            }
        }

        /// Valid messages round-trip.
        #[test]
        fn round_trip(n in 1usize..=MAX_JOINTS, seq in 0u64.., ts in 0u64.., sid in 0u64..,
                      vals in proptest::collection::vec(-1e6f64..1e6, 16)) {
            let m = StateMessage::new(Kind::MasterState, sid, seq, ts, &vals[..n], &vals[8..8 + n]).expect("valid");
            let mut buf = [0u8; MAX_DATAGRAM];
            let len = encode(&m, &mut buf).expect("fits");
            proptest::prop_assert_eq!(decode(&buf[..len]), Ok(m));
        }
    }
}
