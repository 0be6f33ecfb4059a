//! The node's side of the bridge, sans-I/O (PLANT-BRIDGE.md, "Timing" and "Counters"): the
//! handshake, the reply deadline, the held state and the loss bound, on the caller's clock.
//!
//! A node calls, each tick `k` at `now`: [`PlantLink::settle`] (the state to use: the reply to
//! the command of tick `k - 1` if it came by its deadline, otherwise the last state, held), then,
//! with its command computed, [`PlantLink::command`] (the `servo_jf` of tick `k` to send). Its
//! receiving side hands every datagram from the plant to [`PlantLink::handle`]. Before the first
//! tick, [`PlantLink::poll_hello`] gives the hellos to send until the plant welcomes or refuses.

use crate::wire::{self, EncodeError, Header, Kind, Message, RefuseReason, MAX_JOINTS};

/// What the node asks of the plant (from the scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// The joint names, base to tip (the scenario's; the plant must have the same, in order).
    pub names: Vec<String>,
    /// The tick period (ns).
    pub period_ns: u64,
    /// How long after a `servo_jf` is sent its `measured_js` may arrive and still be used (ns);
    /// less than the period, so that the reply is in before the next tick.
    pub reply_deadline_ns: u64,
    /// Consecutive ticks without a reply in time after which the plant counts as lost.
    pub hold_limit: u32,
    /// Time between two hellos while the plant has not answered (ns).
    pub hello_interval_ns: u64,
}

impl LinkConfig {
    /// The defaults for a period: replies due within 80 % of it, lost after 50 ticks held (0.1 s
    /// at 500 Hz, the link watchdog's default bound), a hello every 100 ms.
    pub fn for_period(names: Vec<String>, period_ns: u64) -> LinkConfig {
        LinkConfig {
            names,
            period_ns,
            reply_deadline_ns: period_ns * 4 / 5,
            hold_limit: 50,
            hello_interval_ns: 100_000_000,
        }
    }
}

/// A configuration that cannot run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{names} joint names for {joints} joints")]
    Names { names: usize, joints: usize },
    #[error("joint count {0} is not in 1..={MAX_JOINTS}")]
    Joints(usize),
    #[error("joint name {index} ({name:?}) is empty or longer than 63 bytes")]
    Name { index: usize, name: String },
    #[error("the reply deadline ({deadline_ns} ns) must be positive and shorter than the period ({period_ns} ns)")]
    Deadline { deadline_ns: u64, period_ns: u64 },
    #[error("session 0 (a session is never 0)")]
    Session,
}

/// Where the link stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Saying hello; no state yet.
    Connecting,
    /// Replies arrive (or have missed fewer than `hold_limit` ticks in a row).
    Running,
    /// More than `hold_limit` ticks in a row without a reply in time: the node goes safe. A reply
    /// in time brings the link back to `Running`.
    Lost,
    /// The plant refused the hello, or welcomed with another model ([`PlantLink::refusal`]).
    Refused,
}

/// The plant's joint state as it measured it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState<const N: usize> {
    /// The `servo_jf` it answers (0 for the welcome's initial state).
    pub seq: u64,
    /// The plant's own timestamp (ns, its clock).
    pub time_ns: u64,
    pub position: [f64; N],
    pub velocity: [f64; N],
    pub effort: [f64; N],
}

/// The state a tick uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled<const N: usize> {
    pub state: PlantState<N>,
    /// The state arrived for this tick (false: the last one, held).
    pub fresh: bool,
    /// The link is [`Phase::Lost`].
    pub lost: bool,
}

/// Why the handshake failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The plant refused, with its reason and text.
    #[error("the plant refused: {} ({text})", reason.as_str())]
    ByPlant { reason: RefuseReason, code: u8, text: String },
    /// The plant welcomed with another model.
    #[error("the plant has {what} {theirs}, the scenario {ours}")]
    Mismatch { what: &'static str, ours: String, theirs: String },
}

/// Every counter of the node's side (PLANT-BRIDGE.md, "Counters"), serialized under its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    pub hellos_sent: u64,
    pub commands_sent: u64,
    /// `measured_js` used: the reply to the awaited command, by its deadline.
    pub replies: u64,
    /// Ticks whose previous command had no reply by its deadline (the state was held).
    pub missing: u64,
    /// Replies that came after their deadline (or after the next command was sent): not used.
    pub late: u64,
    /// A second reply to a command already answered.
    pub duplicates: u64,
    /// A reply to a command never sent.
    pub unexpected_seq: u64,
    /// A message naming another session.
    pub wrong_session: u64,
    /// A message of a kind the node does not take in its phase (a hello, a `servo_jf`, a welcome
    /// once running).
    pub unexpected_kind: u64,
    /// Datagrams that are not messages ([`DecodeError`]).
    pub malformed: u64,
    /// `Running` to `Lost`.
    pub losses: u64,
    /// `Lost` to `Running`.
    pub recoveries: u64,
}

/// What [`PlantLink::handle`] did with a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// The handshake is done: the link runs.
    Welcomed,
    /// The handshake failed ([`PlantLink::refusal`] says why).
    Refused,
    /// The awaited reply, in time.
    Reply,
    /// Counted and dropped.
    Dropped(Dropped),
}

/// Why a datagram from the plant was dropped: each is one counter of [`Counters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dropped {
    Late,
    Duplicate,
    UnexpectedSeq,
    WrongSession,
    UnexpectedKind,
    Malformed,
}

impl Dropped {
    /// The counter's name (PLANT-BRIDGE.md, "Counters").
    pub fn as_str(self) -> &'static str {
        match self {
            Dropped::Late => "late",
            Dropped::Duplicate => "duplicates",
            Dropped::UnexpectedSeq => "unexpected_seq",
            Dropped::WrongSession => "wrong_session",
            Dropped::UnexpectedKind => "unexpected_kind",
            Dropped::Malformed => "malformed",
        }
    }

    fn counter(self, c: &mut Counters) -> &mut u64 {
        match self {
            Dropped::Late => &mut c.late,
            Dropped::Duplicate => &mut c.duplicates,
            Dropped::UnexpectedSeq => &mut c.unexpected_seq,
            Dropped::WrongSession => &mut c.wrong_session,
            Dropped::UnexpectedKind => &mut c.unexpected_kind,
            Dropped::Malformed => &mut c.malformed,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Awaited {
    seq: u64,
    deadline_ns: u64,
    answered: bool,
}

/// The node's side of the bridge for a robot of `N` joints.
#[derive(Debug, Clone)]
pub struct PlantLink<const N: usize> {
    cfg: LinkConfig,
    session: u32,
    phase: Phase,
    refusal: Option<Refusal>,
    next_hello_ns: Option<u64>,
    awaited: Option<Awaited>,
    /// The reply in time to the awaited command.
    fresh: Option<PlantState<N>>,
    last: Option<PlantState<N>>,
    missed_in_a_row: u32,
    counters: Counters,
}

fn state<const N: usize>(
    header: &Header,
    p: wire::Values<'_>,
    v: wire::Values<'_>,
    e: wire::Values<'_>,
) -> PlantState<N> {
    let mut s = PlantState {
        seq: header.seq,
        time_ns: header.time_ns,
        position: [0.0; N],
        velocity: [0.0; N],
        effort: [0.0; N],
    };
    p.copy_to(&mut s.position);
    v.copy_to(&mut s.velocity);
    e.copy_to(&mut s.effort);
    s
}

impl<const N: usize> PlantLink<N> {
    /// The link of session `session` (the node's, never 0).
    pub fn new(cfg: LinkConfig, session: u32) -> Result<Self, ConfigError> {
        if N == 0 || N > MAX_JOINTS {
            return Err(ConfigError::Joints(N));
        }
        if cfg.names.len() != N {
            return Err(ConfigError::Names { names: cfg.names.len(), joints: N });
        }
        if let Some((index, name)) =
            cfg.names.iter().enumerate().find(|(_, n)| n.is_empty() || n.len() > wire::MAX_NAME_LEN)
        {
            return Err(ConfigError::Name { index, name: name.clone() });
        }
        if cfg.reply_deadline_ns == 0 || cfg.reply_deadline_ns >= cfg.period_ns {
            return Err(ConfigError::Deadline { deadline_ns: cfg.reply_deadline_ns, period_ns: cfg.period_ns });
        }
        if session == 0 {
            return Err(ConfigError::Session);
        }
        Ok(PlantLink {
            cfg,
            session,
            phase: Phase::Connecting,
            refusal: None,
            next_hello_ns: Some(0),
            awaited: None,
            fresh: None,
            last: None,
            missed_in_a_row: 0,
            counters: Counters::default(),
        })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    pub fn refusal(&self) -> Option<&Refusal> {
        self.refusal.as_ref()
    }

    fn header(&self, seq: u64, time_ns: u64) -> Header {
        Header { kind: Kind::Hello, joints: N as u8, session: self.session, seq, time_ns }
    }

    /// While connecting, a hello to send when one is due (the first at once, then every
    /// `hello_interval_ns`); its length in `buf` (at least [`wire::MAX_LEN`] bytes).
    pub fn poll_hello(&mut self, now_ns: u64, buf: &mut [u8]) -> Result<Option<usize>, EncodeError> {
        match self.next_hello_ns {
            Some(due) if self.phase == Phase::Connecting && now_ns >= due => {
                let names: Vec<&str> = self.cfg.names.iter().map(String::as_str).collect();
                let len = wire::encode_hello(buf, self.header(0, now_ns), self.cfg.period_ns, &names)?;
                self.next_hello_ns = Some(now_ns + self.cfg.hello_interval_ns);
                self.counters.hellos_sent += 1;
                Ok(Some(len))
            }
            _ => Ok(None),
        }
    }

    fn refuse(&mut self, r: Refusal) -> Handled {
        self.phase = Phase::Refused;
        self.refusal = Some(r);
        Handled::Refused
    }

    fn drop(&mut self, why: Dropped) -> Handled {
        *why.counter(&mut self.counters) += 1;
        Handled::Dropped(why)
    }

    /// A datagram from the plant, arrived at `now_ns`. Allocates nothing once running.
    pub fn handle(&mut self, now_ns: u64, bytes: &[u8]) -> Handled {
        let msg = match wire::decode(bytes) {
            Ok(m) => m,
            // The reason is in the message's [`wire::DecodeError`]; the count is `malformed`.
            Err(_) => return self.drop(Dropped::Malformed),
        };
        let h = *msg.header();
        if h.session != self.session {
            return self.drop(Dropped::WrongSession);
        }
        match (self.phase, msg) {
            (Phase::Connecting, Message::Welcome { period_ns, names, position, velocity, effort, .. }) => {
                if h.joints as usize != N {
                    return self.refuse(Refusal::Mismatch {
                        what: "joint count",
                        ours: N.to_string(),
                        theirs: h.joints.to_string(),
                    });
                }
                if !names.equal(&self.cfg.names) {
                    return self.refuse(Refusal::Mismatch {
                        what: "joint names",
                        ours: format!("{:?}", self.cfg.names),
                        theirs: format!("{:?}", names.iter().collect::<Vec<_>>()),
                    });
                }
                if period_ns != self.cfg.period_ns {
                    return self.refuse(Refusal::Mismatch {
                        what: "period (ns)",
                        ours: self.cfg.period_ns.to_string(),
                        theirs: period_ns.to_string(),
                    });
                }
                self.last = Some(state(&h, position, velocity, effort));
                self.phase = Phase::Running;
                Handled::Welcomed
            }
            (Phase::Connecting, Message::Refuse { reason, code, text, .. }) => {
                self.refuse(Refusal::ByPlant { reason, code, text: text.to_string() })
            }
            (Phase::Running | Phase::Lost, Message::MeasuredJs { position, velocity, effort, .. }) => {
                let Some(a) = self.awaited.as_mut() else {
                    return self.drop(if h.seq < self.counters.commands_sent {
                        Dropped::Late
                    } else {
                        Dropped::UnexpectedSeq
                    });
                };
                if h.seq > a.seq {
                    return self.drop(Dropped::UnexpectedSeq);
                }
                if h.seq < a.seq {
                    return self.drop(Dropped::Late);
                }
                if a.answered {
                    return self.drop(Dropped::Duplicate);
                }
                a.answered = true;
                if now_ns > a.deadline_ns {
                    return self.drop(Dropped::Late);
                }
                self.fresh = Some(state(&h, position, velocity, effort));
                self.counters.replies += 1;
                Handled::Reply
            }
            _ => self.drop(Dropped::UnexpectedKind),
        }
    }

    /// At the start of a tick: the state to use (`None` until the plant has welcomed). The reply
    /// to the previous command if it came by its deadline; otherwise the last state, held, and
    /// one more tick missed (more than `hold_limit` in a row: [`Phase::Lost`]).
    pub fn settle(&mut self, _now_ns: u64) -> Option<Settled<N>> {
        if !matches!(self.phase, Phase::Running | Phase::Lost) {
            return None;
        }
        let fresh = match self.awaited.take() {
            // The first tick: the welcome's state.
            None => true,
            Some(_) => match self.fresh.take() {
                Some(s) => {
                    self.last = Some(s);
                    true
                }
                None => false,
            },
        };
        if fresh {
            self.missed_in_a_row = 0;
            if self.phase == Phase::Lost {
                self.phase = Phase::Running;
                self.counters.recoveries += 1;
            }
        } else {
            self.counters.missing += 1;
            self.missed_in_a_row = self.missed_in_a_row.saturating_add(1);
            if self.missed_in_a_row > self.cfg.hold_limit && self.phase == Phase::Running {
                self.phase = Phase::Lost;
                self.counters.losses += 1;
            }
        }
        let state = self.last?;
        Some(Settled { state, fresh, lost: self.phase == Phase::Lost })
    }

    /// The `servo_jf` of tick `seq` at `now_ns` (the torques applied over the coming period),
    /// written into `buf`; its reply is awaited until `now_ns + reply_deadline_ns`. Allocates
    /// nothing.
    pub fn command(&mut self, seq: u64, now_ns: u64, effort: &[f64; N], buf: &mut [u8]) -> Result<usize, EncodeError> {
        let len = wire::encode_servo_jf(buf, self.header(seq, now_ns), effort)?;
        self.awaited = Some(Awaited { seq, deadline_ns: now_ns + self.cfg.reply_deadline_ns, answered: false });
        self.fresh = None;
        self.counters.commands_sent += 1;
        Ok(len)
    }

    /// The bye at the end of a run.
    pub fn bye(&self, now_ns: u64, buf: &mut [u8]) -> Result<usize, EncodeError> {
        wire::encode_bye(buf, self.header(0, now_ns))
    }
}
