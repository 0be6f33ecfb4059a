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
//! 4        2     u16 LE    protocol version (3)
//! 6        1     u8        kind: 1 master state, 2 slave state, 3 master wave, 4 slave wave
//! 7        1     u8        joint count n, 1..=8
//! 8        8     u64 LE    session id (random per node run, never 0)
//! 16       8     u64 LE    sequence number (0, 1, 2, ... per session)
//! 24       8     u64 LE    sender's monotonic timestamp, ns since its session start
//! 32       8     u64 LE    echo: the peer session this sender has heard (0: none yet)
//! 40       4     u32 LE    flags: bit 0 = authenticated (a tag follows); other bits 0
//! 44       4     u32 LE    challenge: how many peer sessions the sender has adopted
//! 48       4     u32 LE    echo challenge: the peer's challenge as this sender last heard it
//! 52       8 n   f64 LE    q   (rad)
//! 52 + 8n  8 n   f64 LE    qdot (rad/s); for kinds 3 and 4 the wave (sqrt(W) per joint)
//! 52 + 16n 8 n   f64 LE    kinds 3 and 4 only: E_sent, the sender's cumulative sent energy
//!                          through this wave (J per joint)
//! then     16    [u8; 16]  only when authenticated: keyed BLAKE3 of every byte before it,
//!                          truncated to 16 bytes
//! total    52 + 16 n (states; 100 for n = 3) or 52 + 24 n (waves; 124), + 16 with a tag
//! ```
//!
//! [`decode_with`] runs the datagram's checks in the one order PROTOCOL.md states (with a key,
//! the tag before anything after the fixed header is read); [`decode`] and
//! [`decode_authenticated`] are its two common settings. Guarantees: no decoder panics on any
//! input; each returns a typed [`DecodeError`], one reason per datagram. Nothing here allocates.

use bincode::{Decode, Encode};

/// `"TLOP"`.
pub const MAGIC: [u8; 4] = *b"TLOP";
/// The protocol version this crate speaks.
pub const VERSION: u16 = 3;
/// Earlier versions (1: no echo; 2: no challenge, no `E_sent`): refused with their own reason,
/// [`DecodeError::OldVersion`].
pub const OLD_VERSIONS: [u16; 2] = [1, 2];
/// Largest joint count a datagram can carry.
pub const MAX_JOINTS: usize = 8;
/// Bytes before the joint values.
pub const HEADER_LEN: usize = 52;
/// Bytes a forwarder reads ([`peek_header`]): magic to timestamp, at the same offsets in every
/// version.
pub const PEEK_LEN: usize = 32;
/// Length of the authentication tag.
pub const TAG_LEN: usize = 16;
/// Flag bit 0: the datagram carries a [`TAG_LEN`]-byte tag after the joint values.
pub const FLAG_AUTH: u32 = 1;
/// A buffer that holds any datagram of this protocol, with room to spare (a longer datagram is
/// refused for its length whatever its remainder).
pub const MAX_DATAGRAM: usize = HEADER_LEN + 24 * MAX_JOINTS + 32;

/// Offset of the flags field (read, with a key, to tell an untagged datagram from a forged one).
const FLAGS_AT: usize = 40;

/// A 32-byte pre-shared key for the keyed BLAKE3 tag. `Debug` does not show it.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl Key {
    pub fn new(bytes: [u8; 32]) -> Key {
        Key(bytes)
    }

    /// The tag of PROTOCOL.md over `data`: keyed BLAKE3, truncated to [`TAG_LEN`] bytes.
    pub fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        let full = blake3::keyed_hash(&self.0, data);
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full.as_bytes()[..TAG_LEN]);
        t
    }

    /// Whether `tag` is the tag of `data` (compared in constant time).
    fn verifies(&self, data: &[u8], tag: &[u8]) -> bool {
        let want = self.tag(data);
        tag.len() == TAG_LEN && want.iter().zip(tag).fold(0u8, |acc, (a, b)| acc | (a ^ b)) == 0
    }
}

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Key(<32 bytes, not shown>)")
    }
}

/// Which side sent the datagram, and what its fields hold.
///
/// The state kinds carry `(q, qdot)`; the wave kinds (wave-variable controllers, docs/CONTROLLERS.md
/// 2.5) carry `(q, w, E_sent)`, `w` the outgoing wave in sqrt(W) per joint (`u_m` from the master,
/// `v_s` from the slave), *not* a velocity, and `E_sent` the sender's cumulative sent energy. The
/// same header, checks and tag for all four.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    MasterState = 1,
    SlaveState = 2,
    MasterWave = 3,
    SlaveWave = 4,
}

impl Kind {
    pub fn from_byte(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::MasterState),
            2 => Some(Kind::SlaveState),
            3 => Some(Kind::MasterWave),
            4 => Some(Kind::SlaveWave),
            _ => None,
        }
    }

    /// The kind the other side of the link sends in the same family (master state <-> slave
    /// state, master wave <-> slave wave).
    pub fn peer(self) -> Kind {
        match self {
            Kind::MasterState => Kind::SlaveState,
            Kind::SlaveState => Kind::MasterState,
            Kind::MasterWave => Kind::SlaveWave,
            Kind::SlaveWave => Kind::MasterWave,
        }
    }

    /// True for the wave kinds 3 and 4.
    pub fn is_wave(self) -> bool {
        matches!(self, Kind::MasterWave | Kind::SlaveWave)
    }

    /// How many arrays of `n` values follow the header: 2 for a state, 3 for a wave.
    pub fn arrays(self) -> usize {
        if self.is_wave() {
            3
        } else {
            2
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
    /// The peer session the sender has heard (0 before any): with `echo_challenge`, the proof,
    /// to the peer, that this sender has heard the peer's current run since its last adoption
    /// (PROTOCOL.md, "Sessions").
    pub echo_session: u64,
    pub flags: u32,
    /// How many peer sessions the sender has adopted: its challenge, which changes with every
    /// adoption.
    pub challenge: u32,
    /// The peer's challenge, as the sender last heard it with `echo_session`.
    pub echo_challenge: u32,
    joints: u8,
    q: [f64; MAX_JOINTS],
    qd: [f64; MAX_JOINTS],
    energy: [f64; MAX_JOINTS],
}

impl StateMessage {
    /// A message for `q.len()` joints, echoing no session (see [`StateMessage::echoing`]), a
    /// wave kind's `E_sent` all zero (see [`StateMessage::with_energy`]). `None` if `q` and `qd`
    /// differ in length or the length is not in `1..=MAX_JOINTS`.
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
            echo_session: 0,
            flags: 0,
            challenge: 0,
            echo_challenge: 0,
            joints: n as u8,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            energy: [0.0; MAX_JOINTS],
        };
        m.q[..n].copy_from_slice(q);
        m.qd[..n].copy_from_slice(qd);
        Some(m)
    }

    /// The same message echoing the peer's `session` and `challenge`.
    pub fn echoing(mut self, session: u64, challenge: u32) -> Self {
        self.echo_session = session;
        self.echo_challenge = challenge;
        self
    }

    /// The same message with the sender's own `challenge`.
    pub fn with_challenge(mut self, challenge: u32) -> Self {
        self.challenge = challenge;
        self
    }

    /// The same message with `E_sent` per joint (sent only by the wave kinds); `None` if the
    /// length is not the joint count.
    pub fn with_energy(mut self, energy: &[f64]) -> Option<Self> {
        if energy.len() != self.joints() {
            return None;
        }
        self.energy[..energy.len()].copy_from_slice(energy);
        Some(self)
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

    /// `E_sent` per joint: a wave kind's third array (all zero for a state kind, which carries
    /// none).
    pub fn energy(&self) -> &[f64] {
        &self.energy[..self.joints()]
    }

    /// Encoded length in bytes (without a tag).
    pub fn encoded_len(&self) -> usize {
        encoded_len(self.kind, self.joints())
    }
}

/// Encoded length of a datagram of `kind` for `n` joints (without a tag).
pub const fn encoded_len(kind: Kind, n: usize) -> usize {
    HEADER_LEN + 8 * n * if matches!(kind, Kind::MasterWave | Kind::SlaveWave) { 3 } else { 2 }
}

/// Why a datagram was rejected. Each variant is a distinct, countable reason.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram of {len} bytes is shorter than the {min}-byte minimum")]
    TooShort { len: usize, min: usize },
    #[error("wrong magic {found:02x?} (expected \"TLOP\")")]
    BadMagic { found: [u8; 4] },
    #[error("protocol version {found} (this build speaks {VERSION}: upgrade the sender)")]
    OldVersion { found: u16 },
    #[error("unsupported protocol version {found} (this build speaks {VERSION})")]
    BadVersion { found: u16 },
    #[error("datagram is not authenticated, and a key is configured")]
    Unauthenticated,
    #[error("authentication tag does not match (wrong key or altered datagram)")]
    BadTag,
    #[error("datagram carries an authentication tag, and no key is configured to check it")]
    UnexpectedTag,
    #[error("unknown message kind {found}")]
    BadKind { found: u8 },
    #[error("message kind {found:?}, expected {expected:?}")]
    UnexpectedKind { found: Kind, expected: Kind },
    #[error("joint count {found} is not in 1..={MAX_JOINTS}")]
    BadJointCount { found: u8 },
    #[error("joint count {found}, expected {expected}")]
    UnexpectedJointCount { found: u8, expected: usize },
    #[error("unknown flag bits {found:#x}")]
    BadFlags { found: u32 },
    #[error("datagram of {len} bytes, expected {expected} for its kind, joint count and flags")]
    BadLength { len: usize, expected: usize },
    #[error("non-finite {field}[{index}]")]
    NonFinite { field: &'static str, index: usize },
}

/// The buffer is too small for the message (a programming error: use [`MAX_DATAGRAM`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("buffer of {len} bytes is too small for a {needed}-byte datagram")]
pub struct EncodeError {
    pub len: usize,
    pub needed: usize,
}

/// The fixed header, as bincode encodes it (declaration order = wire order; a nested struct adds
/// no bytes): the prefix every version shares, then this version's fields.
#[derive(Debug, Clone, Copy, Encode, Decode)]
struct Header {
    peek: Peek,
    echo_session: u64,
    flags: u32,
    challenge: u32,
    echo_challenge: u32,
}

/// The bytes every version shares (0 to 31): what a forwarder reads.
#[derive(Debug, Clone, Copy, Encode, Decode)]
struct Peek {
    magic: [u8; 4],
    version: u16,
    kind: u8,
    joints: u8,
    session_id: u64,
    sequence: u64,
    timestamp_ns: u64,
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_little_endian().with_fixed_int_encoding()
}

/// Encode into `buf` (untagged: `msg.flags` as they are), returning the length written.
pub fn encode(msg: &StateMessage, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let needed = msg.encoded_len();
    if buf.len() < needed {
        return Err(EncodeError { len: buf.len(), needed });
    }
    let header = Header {
        peek: Peek {
            magic: MAGIC,
            version: VERSION,
            kind: msg.kind as u8,
            joints: msg.joints,
            session_id: msg.session_id,
            sequence: msg.sequence,
            timestamp_ns: msg.timestamp_ns,
        },
        echo_session: msg.echo_session,
        flags: msg.flags,
        challenge: msg.challenge,
        echo_challenge: msg.echo_challenge,
    };
    let mut at = put(&header, &mut buf[..needed], 0);
    let energy: &[f64] = if msg.kind.is_wave() { msg.energy() } else { &[] };
    for x in msg.q().iter().chain(msg.qd()).chain(energy) {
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

/// How a receiver treats the tag.
#[derive(Debug, Clone, Copy)]
pub enum Auth<'a> {
    /// Every datagram must be tagged, and the tag (the last [`TAG_LEN`] bytes) must verify under
    /// this key, before anything after the fixed header is read.
    Key(&'a Key),
    /// No key: a tagged datagram is refused ([`DecodeError::UnexpectedTag`]), since its tag
    /// cannot be checked; what the sender meant to protect is not taken unprotected.
    Plain,
    /// Read a tagged datagram without checking its tag (for tools that only look; never for a
    /// receiver that acts on the state).
    Unchecked,
}

/// What a receiver expects of a datagram, beyond the protocol's own rules.
#[derive(Debug, Clone, Copy)]
pub struct Expect<'a> {
    pub auth: Auth<'a>,
    /// The kind the receiver takes (a node takes its peer's, never its own); `None`: either.
    pub kind: Option<Kind>,
    /// The receiver's joint count; `None`: any in `1..=MAX_JOINTS`.
    pub joints: Option<usize>,
}

/// Decode a datagram, running the checks in the order of PROTOCOL.md ("Checks", numbered as
/// there; check 1, the sender's address, is the node's), so that each rejected datagram has
/// exactly one reason:
///
/// 2. length at least [`HEADER_LEN`] (`TooShort`); 3. magic (`BadMagic`); 4. version:
///    1 and 2 are `OldVersion`, any other but [`VERSION`] `BadVersion`;
/// 5. the tag. With [`Auth::Key`]: flag bit 0 set (`Unauthenticated`), at least
///    [`HEADER_LEN`] + [`TAG_LEN`] bytes (`TooShort`), and the last [`TAG_LEN`] bytes are the tag
///    of everything before them (`BadTag`): from here on, every byte read is authenticated.
///    With [`Auth::Plain`]: flag bit 0 clear (`UnexpectedTag`);
/// 6. kind: known (`BadKind`), the expected one (`UnexpectedKind`);
/// 7. joint count: in `1..=MAX_JOINTS` (`BadJointCount`), the expected one
///    (`UnexpectedJointCount`);
/// 8. no flag bits but [`FLAG_AUTH`] (`BadFlags`);
/// 9. the length is exactly that of the kind, joint count and flags (`BadLength`);
/// 10. every `q`, then every second-field value, then (waves) every `E_sent`, finite
///     (`NonFinite`).
pub fn decode_with(bytes: &[u8], expect: &Expect) -> Result<StateMessage, DecodeError> {
    let len = bytes.len();
    if len < HEADER_LEN {
        return Err(DecodeError::TooShort { len, min: HEADER_LEN });
    }
    if bytes[..4] != MAGIC {
        return Err(DecodeError::BadMagic { found: [bytes[0], bytes[1], bytes[2], bytes[3]] });
    }
    match u16::from_le_bytes([bytes[4], bytes[5]]) {
        VERSION => {}
        found if OLD_VERSIONS.contains(&found) => return Err(DecodeError::OldVersion { found }),
        found => return Err(DecodeError::BadVersion { found }),
    }
    let flag_bytes = [bytes[FLAGS_AT], bytes[FLAGS_AT + 1], bytes[FLAGS_AT + 2], bytes[FLAGS_AT + 3]];
    let tagged = u32::from_le_bytes(flag_bytes) & FLAG_AUTH != 0;
    match expect.auth {
        Auth::Key(key) => {
            if !tagged {
                return Err(DecodeError::Unauthenticated);
            }
            if len < HEADER_LEN + TAG_LEN {
                return Err(DecodeError::TooShort { len, min: HEADER_LEN + TAG_LEN });
            }
            let (body, tag) = bytes.split_at(len - TAG_LEN);
            if !key.verifies(body, tag) {
                return Err(DecodeError::BadTag);
            }
        }
        Auth::Plain if tagged => return Err(DecodeError::UnexpectedTag),
        Auth::Plain | Auth::Unchecked => {}
    }
    let header: Header = get(&bytes[..HEADER_LEN]).ok_or(DecodeError::TooShort { len, min: HEADER_LEN })?;
    let kind = Kind::from_byte(header.peek.kind).ok_or(DecodeError::BadKind { found: header.peek.kind })?;
    if let Some(expected) = expect.kind.filter(|&k| k != kind) {
        return Err(DecodeError::UnexpectedKind { found: kind, expected });
    }
    let n = header.peek.joints as usize;
    if n == 0 || n > MAX_JOINTS {
        return Err(DecodeError::BadJointCount { found: header.peek.joints });
    }
    if let Some(expected) = expect.joints.filter(|&j| j != n) {
        return Err(DecodeError::UnexpectedJointCount { found: header.peek.joints, expected });
    }
    if header.flags & !FLAG_AUTH != 0 {
        return Err(DecodeError::BadFlags { found: header.flags });
    }
    let expected = encoded_len(kind, n) + if tagged { TAG_LEN } else { 0 };
    if len != expected {
        return Err(DecodeError::BadLength { len, expected });
    }
    let mut q = [0.0; MAX_JOINTS];
    let mut qd = [0.0; MAX_JOINTS];
    let mut energy = [0.0; MAX_JOINTS];
    let arrays: [(&'static str, &mut [f64; MAX_JOINTS]); 3] = [("q", &mut q), ("qd", &mut qd), ("e_sent", &mut energy)];
    for (a, (field, out)) in arrays.into_iter().take(kind.arrays()).enumerate() {
        let base = HEADER_LEN + 8 * n * a;
        for (index, slot) in out.iter_mut().take(n).enumerate() {
            let at = base + 8 * index;
            let x: f64 = get(&bytes[at..at + 8]).ok_or(DecodeError::BadLength { len, expected })?;
            if !x.is_finite() {
                return Err(DecodeError::NonFinite { field, index });
            }
            *slot = x;
        }
    }
    Ok(StateMessage {
        kind,
        session_id: header.peek.session_id,
        sequence: header.peek.sequence,
        timestamp_ns: header.peek.timestamp_ns,
        echo_session: header.echo_session,
        flags: header.flags,
        challenge: header.challenge,
        echo_challenge: header.echo_challenge,
        joints: header.peek.joints,
        q,
        qd,
        energy,
    })
}

/// Decode a datagram that must carry a valid tag under `key` ([`decode_with`], [`Auth::Key`]).
pub fn decode_authenticated(bytes: &[u8], key: &Key) -> Result<StateMessage, DecodeError> {
    decode_with(bytes, &Expect { auth: Auth::Key(key), kind: None, joints: None })
}

/// Decode any datagram of this protocol; a tagged one is read with its tag *unchecked*
/// ([`Auth::Unchecked`]). A receiver that acts on the state uses [`decode_with`] with
/// [`Auth::Key`] or [`Auth::Plain`].
pub fn decode(bytes: &[u8]) -> Result<StateMessage, DecodeError> {
    decode_with(bytes, &Expect { auth: Auth::Unchecked, kind: None, joints: None })
}

/// The header fields a forwarder needs, read without checking the rest of the datagram (the
/// delay proxy forwards every datagram, authenticated or not, and leaves judging it to the nodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeaderView {
    pub version: u16,
    pub kind: u8,
    pub session_id: u64,
    pub sequence: u64,
    pub timestamp_ns: u64,
}

/// Read the first [`PEEK_LEN`] bytes of anything that starts with the magic and is at least that
/// long. The fields it returns are at the same offsets in every version (bytes 4, 6, 8, 16, 24),
/// and the version is not checked: judging the datagram is the receiving node's business.
pub fn peek_header(bytes: &[u8]) -> Option<HeaderView> {
    if bytes.len() < PEEK_LEN {
        return None;
    }
    let h: Peek = get(&bytes[..PEEK_LEN])?;
    (h.magic == MAGIC).then_some(HeaderView {
        version: h.version,
        kind: h.kind,
        session_id: h.session_id,
        sequence: h.sequence,
        timestamp_ns: h.timestamp_ns,
    })
}

fn get<T: Decode<()>>(bytes: &[u8]) -> Option<T> {
    bincode::decode_from_slice(bytes, config()).ok().map(|(v, _)| v)
}

/// Reading a pre-shared key file (`--key-file` of the nodes and the proxy: one rule, one set of
/// messages).
mod key_file {
    use std::path::PathBuf;

    use super::Key;

    /// A pre-shared key file is unusable.
    #[derive(Debug, thiserror::Error)]
    pub enum KeyError {
        #[error("--key-file {}: {source}", path.display())]
        Read { path: PathBuf, source: std::io::Error },
        #[error("--key-file {}: the key file is world-readable (mode {mode:o}); restrict it with `chmod 600 {}`", path.display(), path.display())]
        WorldReadable { path: PathBuf, mode: u32 },
        #[error("--key-file {}: expected 32 raw bytes or 64 hex digits, found {len} bytes", path.display())]
        Format { path: PathBuf, len: usize },
    }

    /// Read a pre-shared key: exactly 32 bytes, or 64 hex digits (surrounding whitespace allowed).
    /// A file that others can read is refused.
    pub fn load_key(path: &std::path::Path) -> Result<Key, KeyError> {
        use std::os::unix::fs::PermissionsExt;
        let read_error = |source| KeyError::Read { path: path.to_path_buf(), source };
        let mode = std::fs::metadata(path).map_err(read_error)?.permissions().mode();
        if mode & 0o004 != 0 {
            return Err(KeyError::WorldReadable { path: path.to_path_buf(), mode: mode & 0o777 });
        }
        let bytes = std::fs::read(path).map_err(read_error)?;
        if let Ok(k) = <[u8; 32]>::try_from(bytes.as_slice()) {
            return Ok(Key::new(k));
        }
        let hex = String::from_utf8_lossy(&bytes);
        let hex = hex.trim().as_bytes();
        let digit = |c: u8| char::from(c).to_digit(16).map(|d| d as u8);
        if hex.len() == 64 {
            let mut k = [0u8; 32];
            let all_hex =
                k.iter_mut().zip(hex.chunks_exact(2)).all(|(b, pair)| match (digit(pair[0]), digit(pair[1])) {
                    (Some(hi), Some(lo)) => {
                        *b = hi << 4 | lo;
                        true
                    }
                    _ => false,
                });
            if all_hex {
                return Ok(Key::new(k));
            }
        }
        Err(KeyError::Format { path: path.to_path_buf(), len: bytes.len() })
    }
}

pub use key_file::{load_key, KeyError};

#[cfg(test)]
mod tests {
    use super::*;

    /// The golden vector of PROTOCOL.md: a slave state, session 0x0102030405060708, sequence 42,
    /// timestamp 2 ms, echoing session 0x1112131415161718 and its challenge 9, its own challenge
    /// 5, q = [0.1, -0.5, 1.0], qd = [0.0, 2.0, -0.25]. (Written byte by byte with Python's
    /// `struct.pack("<4sHBBQQQQIII", ...)` as well.)
    const GOLDEN: [u8; 100] = [
        0x54, 0x4c, 0x4f, 0x50, // magic "TLOP"
        0x03, 0x00, // version 3
        0x02, // kind: slave state
        0x03, // 3 joints
        0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // session id
        0x2a, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // sequence 42
        0x80, 0x84, 0x1e, 0x00, 0x00, 0x00, 0x00, 0x00, // timestamp 2 000 000 ns
        0x18, 0x17, 0x16, 0x15, 0x14, 0x13, 0x12, 0x11, // echo: session heard
        0x00, 0x00, 0x00, 0x00, // flags
        0x05, 0x00, 0x00, 0x00, // challenge 5
        0x09, 0x00, 0x00, 0x00, // echo challenge 9
        0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, // q1 = 0.1
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf, // q2 = -0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, // q3 = 1.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // qd1 = 0.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x40, // qd2 = 2.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0xbf, // qd3 = -0.25
    ];

    /// The authenticated golden vector's tag: the message above with flag bit 0 set, under the
    /// key 00 01 02 .. 1f. (Cross-checked with the Python `blake3` package 1.0.12:
    /// `blake3.blake3(body, key=bytes(range(32))).digest()[:16]`.)
    const GOLDEN_AUTH_TAG: [u8; TAG_LEN] =
        [0x64, 0x45, 0xec, 0xec, 0xa5, 0x55, 0x09, 0xaf, 0xc6, 0xf0, 0xea, 0xa2, 0xd1, 0xb8, 0x1d, 0x95];

    /// The wave golden vector's tag (flag bit 0 set, key 00 01 .. 1f).
    const GOLDEN_WAVE_AUTH_TAG: [u8; TAG_LEN] =
        [0xa1, 0x5a, 0xdb, 0x62, 0x07, 0xa7, 0xc8, 0xba, 0xd1, 0x76, 0xe8, 0x72, 0xb9, 0xf1, 0xad, 0x61];

    /// A version 2 datagram (the golden vector of version 2: no challenges, 44-byte header).
    const V2_GOLDEN: [u8; 92] = [
        0x54, 0x4c, 0x4f, 0x50, 0x02, 0x00, 0x02, 0x03, 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, 0x2a, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x84, 0x1e, 0x00, 0x00, 0x00, 0x00, 0x00, 0x18, 0x17, 0x16, 0x15,
        0x14, 0x13, 0x12, 0x11, 0x00, 0x00, 0x00, 0x00, 0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0xd0, 0xbf,
    ];

    /// A version 1 datagram (the v1 golden vector: 36-byte header, no echo).
    const V1_GOLDEN: [u8; 84] = [
        0x54, 0x4c, 0x4f, 0x50, 0x01, 0x00, 0x02, 0x03, 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, 0x2a, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x84, 0x1e, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0xbf,
    ];

    fn golden_message() -> StateMessage {
        StateMessage::new(Kind::SlaveState, 0x0102030405060708, 42, 2_000_000, &[0.1, -0.5, 1.0], &[0.0, 2.0, -0.25])
            .expect("3 joints")
            .echoing(0x1112131415161718, 9)
            .with_challenge(5)
    }

    /// The wave golden vector of PROTOCOL.md: a master wave (kind 3), session
    /// 0x0102030405060708, sequence 7, timestamp 14 ms, echoing session 0x1112131415161718 and
    /// challenge 9, challenge 5, q = [0.1, -0.5, 1.0], wave u_m = [0.25, -0.125, 0.0],
    /// E_sent = [0.5, 0.25, 0.0].
    const GOLDEN_WAVE: [u8; 124] = [
        0x54, 0x4c, 0x4f, 0x50, // magic "TLOP"
        0x03, 0x00, // version 3
        0x03, // kind: master wave
        0x03, // 3 joints
        0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // session id
        0x07, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // sequence 7
        0x80, 0x9f, 0xd5, 0x00, 0x00, 0x00, 0x00, 0x00, // timestamp 14 000 000 ns
        0x18, 0x17, 0x16, 0x15, 0x14, 0x13, 0x12, 0x11, // echo: session heard
        0x00, 0x00, 0x00, 0x00, // flags
        0x05, 0x00, 0x00, 0x00, // challenge 5
        0x09, 0x00, 0x00, 0x00, // echo challenge 9
        0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, // q1 = 0.1
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf, // q2 = -0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, // q3 = 1.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0x3f, // u1 = 0.25
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc0, 0xbf, // u2 = -0.125
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // u3 = 0.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0x3f, // E_sent1 = 0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0x3f, // E_sent2 = 0.25
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // E_sent3 = 0.0
    ];

    fn golden_wave_message() -> StateMessage {
        StateMessage::new(Kind::MasterWave, 0x0102030405060708, 7, 14_000_000, &[0.1, -0.5, 1.0], &[0.25, -0.125, 0.0])
            .expect("3 joints")
            .echoing(0x1112131415161718, 9)
            .with_challenge(5)
            .with_energy(&[0.5, 0.25, 0.0])
            .expect("3 joints")
    }

    #[test]
    fn the_wave_golden_vector() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&golden_wave_message(), &mut buf).expect("fits");
        assert_eq!(&buf[..n], &GOLDEN_WAVE[..]);
        assert_eq!(decode_with(&GOLDEN_WAVE, &PLAIN), Ok(golden_wave_message()));
        assert_eq!(decode(&GOLDEN_WAVE).map(|m| m.energy()[1]), Ok(0.25));
        // Kind 4 is the slave wave; the state receivers take neither.
        let mut b = GOLDEN_WAVE;
        b[6] = 4;
        assert_eq!(decode(&b).map(|m| m.kind), Ok(Kind::SlaveWave));
        let state_master = Expect { auth: Auth::Plain, kind: Some(Kind::SlaveState), joints: Some(3) };
        assert_eq!(
            decode_with(&b, &state_master),
            Err(DecodeError::UnexpectedKind { found: Kind::SlaveWave, expected: Kind::SlaveState })
        );
        let wave_slave = Expect { kind: Some(Kind::MasterWave), ..state_master };
        assert_eq!(
            decode_with(&GOLDEN, &wave_slave),
            Err(DecodeError::UnexpectedKind { found: Kind::SlaveState, expected: Kind::MasterWave })
        );
        assert_eq!(decode_with(&GOLDEN_WAVE, &wave_slave), Ok(golden_wave_message()));
        // A wave is 8 n bytes longer than a state: the state's length is refused for a wave.
        let mut b = GOLDEN;
        b[6] = 3;
        assert_eq!(decode(&b), Err(DecodeError::BadLength { len: 100, expected: 124 }));
        let mut b = GOLDEN_WAVE;
        b[100 + 8..100 + 16].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "e_sent", index: 1 }));
        // Tagged as the state kinds are (the tag cross-checked with the Python `blake3` package
        // 1.0.12, as the state vector's).
        let mut tagged = [0u8; 140];
        assert_eq!(encode_authenticated(&golden_wave_message(), &golden_key(), &mut tagged), Ok(140));
        assert_eq!(&tagged[124..], &GOLDEN_WAVE_AUTH_TAG[..], "tag {:02x?}", &tagged[124..]);
        assert_eq!(decode_authenticated(&tagged, &golden_key()).map(|m| m.qd()[1]), Ok(-0.125));
        for (kind, peer) in [(Kind::MasterState, Kind::SlaveState), (Kind::MasterWave, Kind::SlaveWave)] {
            assert_eq!((kind.peer(), peer.peer()), (peer, kind));
            assert_eq!(Kind::from_byte(kind as u8), Some(kind));
            assert_eq!(kind.is_wave(), kind as u8 >= 3);
        }
        assert_eq!(Kind::from_byte(5), None);
        assert_eq!(Kind::from_byte(0), None);
    }

    fn golden_key() -> Key {
        Key::new(std::array::from_fn(|i| i as u8))
    }

    fn tagged_golden() -> [u8; 116] {
        let mut buf = [0u8; 116];
        let n = encode_authenticated(&golden_message(), &golden_key(), &mut buf).expect("fits");
        assert_eq!(n, 116);
        buf
    }

    fn keyed(key: &Key) -> Expect<'_> {
        Expect { auth: Auth::Key(key), kind: None, joints: None }
    }

    const PLAIN: Expect<'static> = Expect { auth: Auth::Plain, kind: None, joints: None };

    #[test]
    fn encodes_the_golden_vector() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&golden_message(), &mut buf).expect("fits");
        assert_eq!(&buf[..n], &GOLDEN[..]);
    }

    #[test]
    fn decodes_the_golden_vector() {
        assert_eq!(decode(&GOLDEN), Ok(golden_message()));
        assert_eq!(decode_with(&GOLDEN, &PLAIN), Ok(golden_message()));
        let m = decode(&GOLDEN).expect("valid");
        assert_eq!((m.echo_session, m.challenge, m.echo_challenge), (0x1112131415161718, 5, 9));
        assert_eq!(m.energy(), &[0.0; 3], "a state carries no E_sent");
    }

    #[test]
    fn authenticated_golden_vector() {
        let buf = tagged_golden();
        let mut body = GOLDEN;
        body[40] = 1;
        assert_eq!(&buf[..100], &body[..]);
        assert_eq!(&buf[100..], &GOLDEN_AUTH_TAG[..], "tag {:02x?}", &buf[100..]);
        assert_eq!(golden_key().tag(&body), GOLDEN_AUTH_TAG);
        let m = decode_authenticated(&buf, &golden_key()).expect("valid");
        assert_eq!((m.sequence, m.echo_session, m.q()), (42, 0x1112131415161718, &[0.1, -0.5, 1.0][..]));
        assert_eq!(m.flags, FLAG_AUTH);
    }

    #[test]
    fn rejects_each_bad_field_with_its_reason() {
        let mut b = GOLDEN;
        b[0] = b'X';
        assert_eq!(decode(&b), Err(DecodeError::BadMagic { found: *b"XLOP" }));
        let mut b = GOLDEN;
        b[4] = 4;
        assert_eq!(decode(&b), Err(DecodeError::BadVersion { found: 4 }));
        let mut b = GOLDEN;
        b[4] = 0;
        assert_eq!(decode(&b), Err(DecodeError::BadVersion { found: 0 }));
        let mut b = GOLDEN;
        b[6] = 7;
        assert_eq!(decode(&b), Err(DecodeError::BadKind { found: 7 }));
        let mut b = GOLDEN;
        b[6] = 5;
        assert_eq!(decode(&b), Err(DecodeError::BadKind { found: 5 }));
        let mut b = GOLDEN;
        b[7] = 0;
        assert_eq!(decode(&b), Err(DecodeError::BadJointCount { found: 0 }));
        let mut b = GOLDEN;
        b[7] = 9;
        assert_eq!(decode(&b), Err(DecodeError::BadJointCount { found: 9 }));
        let mut b = GOLDEN;
        b[7] = 2;
        assert_eq!(decode(&b), Err(DecodeError::BadLength { len: 100, expected: 84 }));
        assert_eq!(decode(&GOLDEN[..99]), Err(DecodeError::BadLength { len: 99, expected: 100 }));
        assert_eq!(decode(&GOLDEN[..51]), Err(DecodeError::TooShort { len: 51, min: 52 }));
        assert_eq!(decode(&[]), Err(DecodeError::TooShort { len: 0, min: 52 }));
        let mut b = GOLDEN;
        b[40] = 2;
        assert_eq!(decode(&b), Err(DecodeError::BadFlags { found: 2 }));
        let mut b = GOLDEN;
        b[43] = 0x80;
        assert_eq!(decode(&b), Err(DecodeError::BadFlags { found: 0x8000_0000 }));
        let mut b = GOLDEN;
        b[40] = 1;
        assert_eq!(decode(&b), Err(DecodeError::BadLength { len: 100, expected: 116 }));
        let mut b = GOLDEN;
        b[52 + 8 * 4..52 + 8 * 5].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "qd", index: 1 }));
        let mut b = GOLDEN;
        b[52..60].copy_from_slice(&f64::INFINITY.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "q", index: 0 }));
        // A datagram longer than any valid one is refused for its length.
        let mut long = [0u8; MAX_DATAGRAM];
        long[..100].copy_from_slice(&GOLDEN);
        assert_eq!(decode(&long), Err(DecodeError::BadLength { len: MAX_DATAGRAM, expected: 100 }));
    }

    #[test]
    fn versions_1_and_2_are_refused_with_their_own_reason() {
        for (old, found) in [(&V1_GOLDEN[..], 1), (&V2_GOLDEN[..], 2)] {
            assert_eq!(decode(old), Err(DecodeError::OldVersion { found }));
            assert_eq!(decode_authenticated(old, &golden_key()), Err(DecodeError::OldVersion { found }));
            assert_eq!(decode_with(old, &PLAIN), Err(DecodeError::OldVersion { found }));
            // Shorter than a version 3 header: refused for its length first.
            assert_eq!(decode(&old[..40]), Err(DecodeError::TooShort { len: 40, min: 52 }));
        }
        assert!(DecodeError::OldVersion { found: 2 }.to_string().contains("protocol version 2"));
    }

    #[test]
    fn the_expected_kind_and_joint_count() {
        let slave = Expect { auth: Auth::Plain, kind: Some(Kind::SlaveState), joints: Some(3) };
        assert_eq!(decode_with(&GOLDEN, &slave), Ok(golden_message()));
        let master = Expect { kind: Some(Kind::MasterState), ..slave };
        assert_eq!(
            decode_with(&GOLDEN, &master),
            Err(DecodeError::UnexpectedKind { found: Kind::SlaveState, expected: Kind::MasterState })
        );
        let two = Expect { joints: Some(2), ..slave };
        assert_eq!(decode_with(&GOLDEN, &two), Err(DecodeError::UnexpectedJointCount { found: 3, expected: 2 }));
        // Kind before joint count; joint count before flags and length.
        let mut b = GOLDEN;
        b[7] = 2;
        b[40] = 4;
        assert_eq!(
            decode_with(&b, &master),
            Err(DecodeError::UnexpectedKind { found: Kind::SlaveState, expected: Kind::MasterState })
        );
        assert_eq!(decode_with(&b, &slave), Err(DecodeError::UnexpectedJointCount { found: 2, expected: 3 }));
        assert_eq!(decode_with(&b, &PLAIN), Err(DecodeError::BadFlags { found: 4 }));
    }

    #[test]
    fn a_keyless_receiver_refuses_a_tag_it_cannot_check() {
        let buf = tagged_golden();
        assert_eq!(decode_with(&buf, &PLAIN), Err(DecodeError::UnexpectedTag));
        // Before kind, joint count and values: a tagged datagram of any content.
        let mut b = buf;
        b[6] = 9;
        b[52..60].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode_with(&b, &PLAIN), Err(DecodeError::UnexpectedTag));
        // A reader that only looks takes it, tag unchecked.
        assert_eq!(decode(&buf).map(|m| m.sequence), Ok(42));
    }

    #[test]
    fn with_a_key_the_tag_is_checked_before_the_body_is_read() {
        let key = golden_key();
        // A forged datagram holding a NaN (and a bad kind, joint count and flag): bad tag.
        let mut b = tagged_golden();
        b[52..60].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadTag));
        assert_eq!(decode(&b), Err(DecodeError::NonFinite { field: "q", index: 0 }));
        let mut b = tagged_golden();
        b[6] = 9;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadTag));
        let mut b = tagged_golden();
        b[7] = 2;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadTag));
        let mut b = tagged_golden();
        b[40] = 3;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadTag));
        // The challenges are under the tag too.
        let mut b = tagged_golden();
        b[48] = 10;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadTag));
        // Truncated or extended: the last 16 bytes are no longer the tag of what precedes them.
        let b = tagged_golden();
        assert_eq!(decode_authenticated(&b[..108], &key), Err(DecodeError::BadTag));
        let mut long = [0u8; 118];
        long[..116].copy_from_slice(&b);
        assert_eq!(decode_authenticated(&long, &key), Err(DecodeError::BadTag));
        assert_eq!(decode_authenticated(&b[..60], &key), Err(DecodeError::TooShort { len: 60, min: 68 }));
        // Untagged: unauthenticated (the flag is the one field read before the tag).
        assert_eq!(decode_authenticated(&GOLDEN, &key), Err(DecodeError::Unauthenticated));
        // Only magic, version and length come before the tag.
        let mut b = tagged_golden();
        b[4] = 2;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::OldVersion { found: 2 }));
        let mut b = tagged_golden();
        b[1] = 0;
        assert_eq!(decode_authenticated(&b, &key), Err(DecodeError::BadMagic { found: [0x54, 0, 0x4f, 0x50] }));
    }

    #[test]
    fn authentication_rejects_wrong_key_and_every_alteration() {
        let buf = tagged_golden();
        let other = Key::new([7; 32]);
        assert_eq!(decode_authenticated(&buf, &other), Err(DecodeError::BadTag));
        for i in 0..116 {
            let mut b = buf;
            b[i] ^= 0x01;
            let r = decode_authenticated(&b, &golden_key());
            assert!(r.is_err(), "flipping byte {i} was accepted");
        }
        assert_eq!(format!("{:?}", golden_key()), "Key(<32 bytes, not shown>)");
        assert_eq!(decode_with(&buf, &keyed(&golden_key())).map(|m| m.sequence), Ok(42));
    }

    #[test]
    fn peek_reads_the_shared_bytes_in_every_version() {
        let h = peek_header(&GOLDEN).expect("header");
        assert_eq!(
            (h.version, h.kind, h.session_id, h.sequence, h.timestamp_ns),
            (3, 2, 0x0102030405060708, 42, 2_000_000)
        );
        assert_eq!(peek_header(&tagged_golden()), Some(h));
        assert_eq!(peek_header(&GOLDEN[..PEEK_LEN]).map(|h| h.sequence), Some(42));
        assert_eq!(peek_header(&GOLDEN[..PEEK_LEN - 1]), None);
        // Versions 1 and 2 keep these fields at the same offsets.
        assert_eq!(peek_header(&V1_GOLDEN), Some(HeaderView { version: 1, ..h }));
        assert_eq!(peek_header(&V2_GOLDEN), Some(HeaderView { version: 2, ..h }));
        let mut b = GOLDEN;
        b[1] = 0;
        assert_eq!(peek_header(&b), None);
    }

    #[test]
    fn encode_refuses_a_small_buffer() {
        let mut small = [0u8; 40];
        assert_eq!(encode(&golden_message(), &mut small), Err(EncodeError { len: 40, needed: 100 }));
        let mut short = [0u8; 110];
        assert_eq!(
            encode_authenticated(&golden_message(), &golden_key(), &mut short),
            Err(EncodeError { len: 110, needed: 116 })
        );
    }

    #[test]
    fn new_checks_lengths() {
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[], &[]).is_none());
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[0.0; 9], &[0.0; 9]).is_none());
        assert!(StateMessage::new(Kind::MasterState, 1, 0, 0, &[0.0; 2], &[0.0; 3]).is_none());
        let m = StateMessage::new(Kind::MasterState, 1, 0, 0, &[0.0; 8], &[0.0; 8]).expect("8 joints");
        assert_eq!((m.echo_session, m.encoded_len()), (0, HEADER_LEN + 128));
        assert!(m.with_energy(&[0.0; 7]).is_none());
        let w = StateMessage::new(Kind::SlaveWave, 1, 0, 0, &[0.0; 8], &[0.0; 8]).expect("8 joints");
        assert_eq!(w.encoded_len(), HEADER_LEN + 192);
        assert!(w.encoded_len() + TAG_LEN <= MAX_DATAGRAM);
    }

    fn a_kind() -> impl proptest::strategy::Strategy<Value = Kind> {
        proptest::prop_oneof![
            proptest::strategy::Just(Kind::MasterState),
            proptest::strategy::Just(Kind::SlaveState),
            proptest::strategy::Just(Kind::MasterWave),
            proptest::strategy::Just(Kind::SlaveWave),
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000)
        ))]

        /// Arbitrary bytes never panic the decoders; whatever `decode` accepts re-encodes to the
        /// same bytes (a tagged one: its body).
        #[test]
        fn decoder_total_on_arbitrary_bytes(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300)) {
            let _ = decode_with(&bytes, &PLAIN);
            let _ = decode_authenticated(&bytes, &golden_key());
            let _ = peek_header(&bytes);
            if let Ok(m) = decode(&bytes) {
                let mut buf = [0u8; MAX_DATAGRAM];
                let n = encode(&m, &mut buf).expect("fits");
                proptest::prop_assert_eq!(&buf[..n], &bytes[..n]);
            }
        }

        /// The same with a valid v3 header in front (so the deeper checks are reached).
        #[test]
        fn decoder_total_behind_a_valid_header(kind in 0u8..6, joints in 0u8..10, flags in 0u32..4, tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..260)) {
            let mut bytes = GOLDEN[..HEADER_LEN].to_vec();
            bytes[6] = kind;
            bytes[7] = joints;
            bytes[40..44].copy_from_slice(&flags.to_le_bytes());
            bytes.extend_from_slice(&tail);
            let _ = decode_with(&bytes, &PLAIN);
            let _ = decode_authenticated(&bytes, &golden_key());
            if let Ok(m) = decode(&bytes) {
                proptest::prop_assert!(m.q().iter().chain(m.qd()).chain(m.energy()).all(|x| x.is_finite()));
                let mut buf = [0u8; MAX_DATAGRAM];
                let n = encode(&m, &mut buf).expect("fits");
                proptest::prop_assert_eq!(&buf[..n], &bytes[..n]);
            }
        }

        /// Single-byte corruptions and truncations of a valid authenticated datagram never panic,
        /// and any real change is caught by the tag.
        #[test]
        fn decoder_total_on_mutated_golden(pos in 0usize..116, val in proptest::prelude::any::<u8>(), cut in 0usize..=116) {
            let original = tagged_golden();
            let mut buf = original;
            buf[pos] = val;
            let len = cut;
            if let Ok(m) = decode(&buf[..len]) {
                proptest::prop_assert!(m.q().iter().chain(m.qd()).all(|x| x.is_finite()));
            }
            if buf[..len] != original[..] {
                proptest::prop_assert!(decode_authenticated(&buf[..len], &golden_key()).is_err());
            } else {
                proptest::prop_assert!(decode_authenticated(&buf[..len], &golden_key()).is_ok());
            }
        }

        /// Valid messages of every kind round-trip, plain and tagged.
        #[test]
        fn round_trip(kind in a_kind(), n in 1usize..=MAX_JOINTS, seq in 0u64.., ts in 0u64.., sid in 0u64.., echo in 0u64..,
                      challenges in (0u32.., 0u32..), vals in proptest::collection::vec(-1e6f64..1e6, 24)) {
            let m = StateMessage::new(kind, sid, seq, ts, &vals[..n], &vals[8..8 + n]).expect("valid")
                .echoing(echo, challenges.1)
                .with_challenge(challenges.0);
            // A state carries no E_sent: what it decodes to has zeros there.
            let m = if kind.is_wave() { m.with_energy(&vals[16..16 + n]).expect("n values") } else { m };
            let mut buf = [0u8; MAX_DATAGRAM];
            let len = encode(&m, &mut buf).expect("fits");
            proptest::prop_assert_eq!(decode_with(&buf[..len], &PLAIN), Ok(m));
            let len = encode_authenticated(&m, &golden_key(), &mut buf).expect("fits");
            let mut tagged = m;
            tagged.flags = FLAG_AUTH;
            proptest::prop_assert_eq!(decode_authenticated(&buf[..len], &golden_key()), Ok(tagged));
        }
    }
}
