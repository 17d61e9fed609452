//! The coordinator ↔ worker wire protocol: message types and their encoding, no I/O.
//!
//! Both binaries speak it over one iceoryx2 request-response service per sweep (the transport
//! around it is this crate's [`crate::server`], the coordinator's end, and [`crate::client`],
//! the worker's). Every message is a
//! [`FrameHeader`] (carried as the iceoryx2 *user header*) plus a byte payload (the iceoryx2
//! `[u8]` slice payload).
//!
//! * worker → coordinator: [`Request`] "I am `worker_id`, I am (not) idle, here is the result of
//!   my previous job (if any)", or [`Heartbeat`] "I am `worker_id`, alive and still running
//!   job `job_id`" (renews the job's lease).
//! * coordinator → worker: [`Reply`]: the next job (with the heartbeat interval), `Wait`
//!   (nothing to hand out right now, ask again later), `Shutdown`, or `Refused` (the request
//!   was rejected; the reason says why); to a heartbeat: `Renewed` or `Lost` (the worker no
//!   longer holds that job), or `Refused`.
//!
//! Job and result payloads are opaque bytes to the frames; [`encode_payload`] and
//! [`decode_payload`] are the one bincode 2 configuration both sides use for them.
//!
//! # Frame layout (stable across protocol versions)
//!
//! The header's first two fields (magic, version) keep their place in every version, so a peer
//! with another version is always told "version mismatch" rather than some confusing decode
//! error. Decoding checks, in this order: magic, version, reserved fields, kind, payload length,
//! checksum, then the payload's own structure.
//!
//! | field         | type | meaning                                                    |
//! |---------------|------|------------------------------------------------------------|
//! | `magic`       | u32  | [`MAGIC`] (`"INDR"`)                                       |
//! | `version`     | u32  | [`PROTOCOL_VERSION`]                                       |
//! | `kind`        | u32  | [`MessageKind`]                                            |
//! | `flags`       | u32  | reserved, 0                                                |
//! | `payload_len` | u64  | number of payload bytes that follow                        |
//! | `checksum`    | u32  | CRC-32C (Castagnoli) of the payload bytes                  |
//! | `reserved`    | u32  | 0                                                          |
//!
//! The header is `#[repr(C)]`, 32 bytes, 8-byte aligned, and has no `u128` (a 16-byte aligned
//! user header made iceoryx2 0.10's slice pool lose a bucket and fail with `OutOfMemory`).
//!
//! Request payload (version 1): `idle: u8 (0|1)`, `has_previous: u8 (0|1)`,
//! `worker_id_len: u16 LE`, `worker_id` (UTF-8, a valid [`validate_id`] id), then, when
//! `has_previous`, the previous job's result: all remaining bytes. `Heartbeat` payload (version
//! 3): `worker_id_len: u16 LE`, `worker_id`, then the job id: all remaining bytes (ASCII letters
//! and digits, 1 to [`MAX_JOB_ID_LEN`] bytes). `Job` payload (version 3): `heartbeat_ms: u32 LE`
//! (how often the worker sends a heartbeat while it runs the job; 0: never), then the job bytes.
//! `Refused` and `Lost` payloads: the reason, UTF-8. `Wait`, `Shutdown` and `Renewed`: empty.

use core::fmt;

use crate::names::{IdError, validate_id};

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Version of the wire protocol. Bump on any change of the payload layouts or message kinds.
/// 2: a job's runs carry their fidelity (SPEC 8), so the job bytes of version 1 no longer
/// decode. 3: heartbeats renew a job's lease (kinds `Heartbeat`, `Renewed`, `Lost`), and a
/// `Job` reply starts with the heartbeat interval. 4: a job's outcome names the worker's
/// lockstep engine version.
pub const PROTOCOL_VERSION: u32 = 4;

/// Longest job id a [`Heartbeat`] may carry (the plan's ids are hex hashes, far shorter).
pub const MAX_JOB_ID_LEN: usize = 128;

/// First field of every frame: the ASCII bytes `INDR` read as a little-endian `u32`.
pub const MAGIC: u32 = u32::from_le_bytes(*b"INDR");

/// Size of [`FrameHeader`] in bytes (also the size of [`FrameHeader::to_bytes`]).
pub const HEADER_LEN: usize = 32;

/// The fixed header in front of every message (the iceoryx2 user header).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("indoor_core::protocol::FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// [`MAGIC`].
    pub magic: u32,
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u32,
    /// A [`MessageKind`] as `u32`.
    pub kind: u32,
    /// Reserved, must be 0.
    pub flags: u32,
    /// Number of payload bytes.
    pub payload_len: u64,
    /// CRC-32C (Castagnoli) of the payload, by the `crc32c` crate.
    pub checksum: u32,
    /// Reserved, must be 0.
    pub reserved: u32,
}

const _: () = assert!(core::mem::size_of::<FrameHeader>() == HEADER_LEN);
const _: () = assert!(core::mem::align_of::<FrameHeader>() == 8);

impl Default for FrameHeader {
    /// An all-zero header (bad magic): what a freshly loaned sample holds before it is filled.
    fn default() -> Self {
        FrameHeader {
            magic: 0,
            version: 0,
            kind: 0,
            flags: 0,
            payload_len: 0,
            checksum: 0,
            reserved: 0,
        }
    }
}

impl FrameHeader {
    /// The header of a message of `kind` whose payload is `payload`.
    pub fn for_payload(kind: MessageKind, payload: &[u8]) -> Self {
        FrameHeader {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            kind: kind as u32,
            flags: 0,
            payload_len: payload.len() as u64,
            checksum: crc32c::crc32c(payload),
            reserved: 0,
        }
    }

    /// Little-endian serialization, for transports other than the iceoryx2 user header.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut out = [0u8; HEADER_LEN];
        out[0..4].copy_from_slice(&self.magic.to_le_bytes());
        out[4..8].copy_from_slice(&self.version.to_le_bytes());
        out[8..12].copy_from_slice(&self.kind.to_le_bytes());
        out[12..16].copy_from_slice(&self.flags.to_le_bytes());
        out[16..24].copy_from_slice(&self.payload_len.to_le_bytes());
        out[24..28].copy_from_slice(&self.checksum.to_le_bytes());
        out[28..32].copy_from_slice(&self.reserved.to_le_bytes());
        out
    }

    /// Splits `bytes` into a header and the payload that follows it (not yet checked).
    pub fn from_bytes(bytes: &[u8]) -> Result<(FrameHeader, &[u8]), ProtocolError> {
        need(bytes, HEADER_LEN, "frame header")?;
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
        let header = FrameHeader {
            magic: u32_at(0),
            version: u32_at(4),
            kind: u32_at(8),
            flags: u32_at(12),
            payload_len: u64::from_le_bytes(bytes[16..24].try_into().unwrap()),
            checksum: u32_at(24),
            reserved: u32_at(28),
        };
        Ok((header, &bytes[HEADER_LEN..]))
    }

    /// Checks magic, version, reserved fields, kind, length and checksum against `payload`, and
    /// returns the message kind.
    pub fn check(&self, payload: &[u8]) -> Result<MessageKind, ProtocolError> {
        if self.magic != MAGIC {
            return Err(ProtocolError::BadMagic { found: self.magic });
        }
        if self.version != PROTOCOL_VERSION {
            return Err(ProtocolError::VersionMismatch {
                ours: PROTOCOL_VERSION,
                theirs: self.version,
            });
        }
        if self.flags != 0 || self.reserved != 0 {
            return Err(ProtocolError::Malformed {
                what: "frame header",
                detail: format!(
                    "reserved fields must be 0, found flags={:#x} reserved={:#x}",
                    self.flags, self.reserved
                ),
            });
        }
        let kind = MessageKind::from_u32(self.kind).ok_or(ProtocolError::UnknownKind(self.kind))?;
        if self.payload_len != payload.len() as u64 {
            return Err(ProtocolError::LengthMismatch {
                announced: self.payload_len,
                actual: payload.len(),
            });
        }
        let actual = crc32c::crc32c(payload);
        if actual != self.checksum {
            return Err(ProtocolError::ChecksumMismatch {
                expected: self.checksum,
                actual,
            });
        }
        Ok(kind)
    }
}

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum MessageKind {
    /// worker → coordinator: [`Request`].
    Request = 1,
    /// coordinator → worker: [`Reply::Job`].
    Job = 2,
    /// coordinator → worker: [`Reply::Wait`].
    Wait = 3,
    /// coordinator → worker: [`Reply::Shutdown`].
    Shutdown = 4,
    /// coordinator → worker: [`Reply::Refused`].
    Refused = 5,
    /// worker → coordinator: [`Heartbeat`].
    Heartbeat = 6,
    /// coordinator → worker, to a heartbeat: [`Reply::Renewed`].
    Renewed = 7,
    /// coordinator → worker, to a heartbeat: [`Reply::Lost`].
    Lost = 8,
}

impl MessageKind {
    /// The kind with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        Some(match value {
            1 => MessageKind::Request,
            2 => MessageKind::Job,
            3 => MessageKind::Wait,
            4 => MessageKind::Shutdown,
            5 => MessageKind::Refused,
            6 => MessageKind::Heartbeat,
            7 => MessageKind::Renewed,
            8 => MessageKind::Lost,
            _ => return None,
        })
    }
}

/// Why a frame was rejected. Every variant names what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The frame does not start with [`MAGIC`]: not one of ours.
    #[error("bad magic {found:#010x} (expected {MAGIC:#010x}): not an indoor frame")]
    BadMagic {
        /// The value found.
        found: u32,
    },
    /// The peer speaks another protocol version.
    #[error(
        "protocol version mismatch: the peer speaks version {theirs}, this build speaks version {ours}"
    )]
    VersionMismatch {
        /// [`PROTOCOL_VERSION`] of this build.
        ours: u32,
        /// Version in the frame.
        theirs: u32,
    },
    /// The kind field holds no known [`MessageKind`].
    #[error("unknown message kind {0}")]
    UnknownKind(u32),
    /// A known kind, but not one that may arrive here (e.g. a reply sent to the coordinator).
    #[error("unexpected message kind {found:?}, expected {expected}")]
    UnexpectedKind {
        /// What was acceptable.
        expected: &'static str,
        /// What arrived.
        found: MessageKind,
    },
    /// The header's payload length differs from the number of bytes that arrived.
    #[error("length mismatch: the header announces {announced} payload bytes, {actual} arrived")]
    LengthMismatch {
        /// `payload_len` in the header.
        announced: u64,
        /// Bytes present.
        actual: usize,
    },
    /// The payload does not hash to the header's checksum.
    #[error(
        "checksum mismatch: the header says {expected:#010x}, the payload hashes to {actual:#010x}"
    )]
    ChecksumMismatch {
        /// Checksum in the header.
        expected: u32,
        /// Checksum of the bytes that arrived.
        actual: u32,
    },
    /// A structure needs more bytes than there are.
    #[error("truncated {what}: needs {needed} bytes, only {available} present")]
    Truncated {
        /// The structure being read.
        what: &'static str,
        /// Bytes it needs.
        needed: usize,
        /// Bytes present.
        available: usize,
    },
    /// A field holds an impossible value.
    #[error("malformed {what}: {detail}")]
    Malformed {
        /// The field or structure.
        what: &'static str,
        /// What is wrong with it.
        detail: String,
    },
}

/// A message cannot be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The worker id is not a valid id.
    #[error(transparent)]
    Id(#[from] IdError),
    /// The job id cannot be sent in a heartbeat.
    #[error("job id {job_id:?} cannot be sent in a heartbeat: {reason}")]
    JobId {
        /// The id.
        job_id: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The output buffer does not have the exact encoded length.
    #[error("output buffer has {actual} bytes, the message needs exactly {needed}")]
    BufferSize {
        /// Bytes needed ([`RequestRef::encoded_len`] / [`ReplyRef::encoded_len`]).
        needed: usize,
        /// Bytes given.
        actual: usize,
    },
}

// ---------------------------------------------------------------------------------------------
// Messages.

/// worker → coordinator, owned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// Who asks.
    pub worker_id: String,
    /// `true`: give me a job. `false`: I am delivering `previous` and leaving (answer `Shutdown`).
    pub idle: bool,
    /// The encoded result of the previous job, if there is one to deliver.
    pub previous: Option<Vec<u8>>,
}

/// worker → coordinator, borrowed (what is encoded and what decoding returns, without copying
/// a result of several megabytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestRef<'a> {
    /// Who asks.
    pub worker_id: &'a str,
    /// See [`Request::idle`].
    pub idle: bool,
    /// See [`Request::previous`].
    pub previous: Option<&'a [u8]>,
}

const REQUEST_FIXED: usize = 4;

impl Request {
    /// Borrowed view.
    pub fn as_ref(&self) -> RequestRef<'_> {
        RequestRef {
            worker_id: &self.worker_id,
            idle: self.idle,
            previous: self.previous.as_deref(),
        }
    }
}

impl RequestRef<'_> {
    /// Owned copy.
    pub fn to_owned(&self) -> Request {
        Request {
            worker_id: self.worker_id.to_owned(),
            idle: self.idle,
            previous: self.previous.map(<[u8]>::to_vec),
        }
    }

    /// Exact payload length of the encoded request.
    pub fn encoded_len(&self) -> usize {
        REQUEST_FIXED + self.worker_id.len() + self.previous.map_or(0, <[u8]>::len)
    }

    /// Writes the payload into `out` (exactly [`encoded_len`](Self::encoded_len) bytes, e.g. a
    /// loaned shared-memory slice) and returns its header.
    pub fn encode_into(&self, out: &mut [u8]) -> Result<FrameHeader, EncodeError> {
        validate_id("worker id", self.worker_id)?;
        exact_size(out, self.encoded_len())?;
        let id = self.worker_id.as_bytes();
        out[0] = self.idle as u8;
        out[1] = self.previous.is_some() as u8;
        out[2..4].copy_from_slice(&(id.len() as u16).to_le_bytes());
        out[4..4 + id.len()].copy_from_slice(id);
        if let Some(previous) = self.previous {
            out[4 + id.len()..].copy_from_slice(previous);
        }
        Ok(FrameHeader::for_payload(MessageKind::Request, out))
    }

    /// Encodes into a new buffer.
    pub fn encode(&self) -> Result<(FrameHeader, Vec<u8>), EncodeError> {
        let mut out = vec![0u8; self.encoded_len()];
        let header = self.encode_into(&mut out)?;
        Ok((header, out))
    }
}

fn flag(byte: u8, what: &'static str) -> Result<bool, ProtocolError> {
    match byte {
        0 => Ok(false),
        1 => Ok(true),
        other => Err(ProtocolError::Malformed {
            what,
            detail: format!("expected 0 or 1, found {other}"),
        }),
    }
}

/// Checks the frame and decodes a request (borrowing from `payload`); any other kind, a
/// [`Heartbeat`] too, is an error (the coordinator's end reads both with
/// [`decode_to_coordinator`]).
pub fn decode_request<'a>(
    header: &FrameHeader,
    payload: &'a [u8],
) -> Result<RequestRef<'a>, ProtocolError> {
    match header.check(payload)? {
        MessageKind::Request => request_payload(payload),
        found => Err(ProtocolError::UnexpectedKind {
            expected: "Request",
            found,
        }),
    }
}

/// A message a worker may send: what [`decode_to_coordinator`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToCoordinator<'a> {
    /// Asks for work and/or delivers a result.
    Request(RequestRef<'a>),
    /// Renews the lease of the job the worker runs.
    Heartbeat(HeartbeatRef<'a>),
}

/// Checks the frame and decodes a worker's message, a request or a heartbeat (borrowing from
/// `payload`); a reply kind is an error.
pub fn decode_to_coordinator<'a>(
    header: &FrameHeader,
    payload: &'a [u8],
) -> Result<ToCoordinator<'a>, ProtocolError> {
    match header.check(payload)? {
        MessageKind::Request => request_payload(payload).map(ToCoordinator::Request),
        MessageKind::Heartbeat => heartbeat_payload(payload).map(ToCoordinator::Heartbeat),
        found => Err(ProtocolError::UnexpectedKind {
            expected: "a worker's message (Request or Heartbeat)",
            found,
        }),
    }
}

/// `BufferSize` unless `out` is exactly the `needed` bytes of the payload to encode.
fn exact_size(out: &[u8], needed: usize) -> Result<(), EncodeError> {
    if out.len() != needed {
        return Err(EncodeError::BufferSize {
            needed,
            actual: out.len(),
        });
    }
    Ok(())
}

/// `Truncated` naming `what` unless `bytes` holds at least `needed` bytes.
fn need(bytes: &[u8], needed: usize, what: &'static str) -> Result<(), ProtocolError> {
    if bytes.len() < needed {
        return Err(ProtocolError::Truncated {
            what,
            needed,
            available: bytes.len(),
        });
    }
    Ok(())
}

/// `bytes` as UTF-8 text, or `Malformed` naming `what`.
fn text<'a>(bytes: &'a [u8], what: &'static str) -> Result<&'a str, ProtocolError> {
    core::str::from_utf8(bytes).map_err(|e| ProtocolError::Malformed {
        what,
        detail: e.to_string(),
    })
}

/// Reads the worker id at `payload[start..]`, announced by the `u16 LE` at
/// `payload[start - 2..start]`; returns it and where it ends.
fn worker_id_at<'a>(
    payload: &'a [u8],
    start: usize,
    what: &'static str,
) -> Result<(&'a str, usize), ProtocolError> {
    let id_len = u16::from_le_bytes([payload[start - 2], payload[start - 1]]) as usize;
    let id_end = start + id_len;
    need(payload, id_end, what)?;
    let worker_id = text(&payload[start..id_end], what)?;
    validate_id("worker id", worker_id).map_err(|e| ProtocolError::Malformed {
        what,
        detail: e.to_string(),
    })?;
    Ok((worker_id, id_end))
}

/// A request's payload (the frame is checked already).
fn request_payload(payload: &[u8]) -> Result<RequestRef<'_>, ProtocolError> {
    need(payload, REQUEST_FIXED, "request")?;
    let idle = flag(payload[0], "request idle flag")?;
    let has_previous = flag(payload[1], "request has-previous flag")?;
    let (worker_id, id_end) = worker_id_at(payload, REQUEST_FIXED, "request worker id")?;
    let rest = &payload[id_end..];
    let previous = if has_previous {
        Some(rest)
    } else if rest.is_empty() {
        None
    } else {
        return Err(ProtocolError::Malformed {
            what: "request",
            detail: format!(
                "{} trailing bytes after a request without a result",
                rest.len()
            ),
        });
    };
    Ok(RequestRef {
        worker_id,
        idle,
        previous,
    })
}

/// worker → coordinator: "I am `worker_id`, alive and still running `job_id`". The
/// coordinator renews the job's lease if the worker holds it ([`Reply::Renewed`]), and
/// answers [`Reply::Lost`] if not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Heartbeat {
    /// Who beats.
    pub worker_id: String,
    /// The job it runs (the plan's job id).
    pub job_id: String,
}

/// [`Heartbeat`], borrowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatRef<'a> {
    /// Who beats.
    pub worker_id: &'a str,
    /// The job it runs.
    pub job_id: &'a str,
}

const HEARTBEAT_FIXED: usize = 2;

impl Heartbeat {
    /// Borrowed view.
    pub fn as_ref(&self) -> HeartbeatRef<'_> {
        HeartbeatRef {
            worker_id: &self.worker_id,
            job_id: &self.job_id,
        }
    }
}

/// Checks a job id as a heartbeat carries it: 1 to [`MAX_JOB_ID_LEN`] ASCII letters and digits.
fn check_job_id(job_id: &str) -> Result<(), String> {
    if job_id.is_empty() || job_id.len() > MAX_JOB_ID_LEN {
        return Err(format!(
            "a job id has 1 to {MAX_JOB_ID_LEN} bytes, found {}",
            job_id.len()
        ));
    }
    if !job_id.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(format!(
            "a job id holds only ASCII letters and digits, found {job_id:?}"
        ));
    }
    Ok(())
}

impl HeartbeatRef<'_> {
    /// Owned copy.
    pub fn to_owned(&self) -> Heartbeat {
        Heartbeat {
            worker_id: self.worker_id.to_owned(),
            job_id: self.job_id.to_owned(),
        }
    }

    /// Exact payload length of the encoded heartbeat.
    pub fn encoded_len(&self) -> usize {
        HEARTBEAT_FIXED + self.worker_id.len() + self.job_id.len()
    }

    /// Writes the payload into `out` (exactly [`encoded_len`](Self::encoded_len) bytes) and
    /// returns its header.
    pub fn encode_into(&self, out: &mut [u8]) -> Result<FrameHeader, EncodeError> {
        validate_id("worker id", self.worker_id)?;
        check_job_id(self.job_id).map_err(|reason| EncodeError::JobId {
            job_id: self.job_id.to_owned(),
            reason,
        })?;
        exact_size(out, self.encoded_len())?;
        let id = self.worker_id.as_bytes();
        out[0..2].copy_from_slice(&(id.len() as u16).to_le_bytes());
        out[2..2 + id.len()].copy_from_slice(id);
        out[2 + id.len()..].copy_from_slice(self.job_id.as_bytes());
        Ok(FrameHeader::for_payload(MessageKind::Heartbeat, out))
    }

    /// Encodes into a new buffer.
    pub fn encode(&self) -> Result<(FrameHeader, Vec<u8>), EncodeError> {
        let mut out = vec![0u8; self.encoded_len()];
        let header = self.encode_into(&mut out)?;
        Ok((header, out))
    }
}

/// A heartbeat's payload (the frame is checked already).
fn heartbeat_payload(payload: &[u8]) -> Result<HeartbeatRef<'_>, ProtocolError> {
    need(payload, HEARTBEAT_FIXED, "heartbeat")?;
    let (worker_id, id_end) = worker_id_at(payload, HEARTBEAT_FIXED, "heartbeat worker id")?;
    let job_id = text(&payload[id_end..], "heartbeat job id")?;
    check_job_id(job_id).map_err(|detail| ProtocolError::Malformed {
        what: "heartbeat job id",
        detail,
    })?;
    Ok(HeartbeatRef { worker_id, job_id })
}

/// coordinator → worker, owned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// The next job (encoded), and how often to send a [`Heartbeat`] while running it.
    Job {
        /// The job bytes.
        job: Vec<u8>,
        /// Milliseconds between heartbeats (0: send none).
        heartbeat_ms: u32,
    },
    /// Nothing to hand out right now; ask again later.
    Wait,
    /// Stop: finish, exit 0.
    Shutdown,
    /// The request was rejected; the reason says why (e.g. protocol version mismatch).
    Refused(String),
    /// To a heartbeat: the job's lease is renewed.
    Renewed,
    /// To a heartbeat: the worker does not hold that job (its lease ran out, or it is done);
    /// the reason says which. A result sent anyway is still taken while the job is open.
    Lost(String),
}

/// coordinator → worker, borrowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyRef<'a> {
    /// See [`Reply::Job`].
    Job {
        /// The job bytes.
        job: &'a [u8],
        /// Milliseconds between heartbeats (0: send none).
        heartbeat_ms: u32,
    },
    /// See [`Reply::Wait`].
    Wait,
    /// See [`Reply::Shutdown`].
    Shutdown,
    /// See [`Reply::Refused`].
    Refused(&'a str),
    /// See [`Reply::Renewed`].
    Renewed,
    /// See [`Reply::Lost`].
    Lost(&'a str),
}

/// Bytes in front of a `Job` reply's job: the heartbeat interval.
const JOB_FIXED: usize = 4;

impl Reply {
    /// Borrowed view.
    pub fn as_ref(&self) -> ReplyRef<'_> {
        match self {
            Reply::Job { job, heartbeat_ms } => ReplyRef::Job {
                job,
                heartbeat_ms: *heartbeat_ms,
            },
            Reply::Wait => ReplyRef::Wait,
            Reply::Shutdown => ReplyRef::Shutdown,
            Reply::Refused(reason) => ReplyRef::Refused(reason),
            Reply::Renewed => ReplyRef::Renewed,
            Reply::Lost(reason) => ReplyRef::Lost(reason),
        }
    }
}

impl<'a> ReplyRef<'a> {
    /// Owned copy.
    pub fn to_owned(&self) -> Reply {
        match *self {
            ReplyRef::Job { job, heartbeat_ms } => Reply::Job {
                job: job.to_vec(),
                heartbeat_ms,
            },
            ReplyRef::Wait => Reply::Wait,
            ReplyRef::Shutdown => Reply::Shutdown,
            ReplyRef::Refused(reason) => Reply::Refused(reason.to_owned()),
            ReplyRef::Renewed => Reply::Renewed,
            ReplyRef::Lost(reason) => Reply::Lost(reason.to_owned()),
        }
    }

    /// The wire kind.
    pub fn kind(&self) -> MessageKind {
        match self {
            ReplyRef::Job { .. } => MessageKind::Job,
            ReplyRef::Wait => MessageKind::Wait,
            ReplyRef::Shutdown => MessageKind::Shutdown,
            ReplyRef::Refused(_) => MessageKind::Refused,
            ReplyRef::Renewed => MessageKind::Renewed,
            ReplyRef::Lost(_) => MessageKind::Lost,
        }
    }

    /// The fixed part in front of the body (the heartbeat interval of a job), and the body.
    fn parts(&self) -> (Option<[u8; JOB_FIXED]>, &'a [u8]) {
        match *self {
            ReplyRef::Job { job, heartbeat_ms } => (Some(heartbeat_ms.to_le_bytes()), job),
            ReplyRef::Wait | ReplyRef::Shutdown | ReplyRef::Renewed => (None, &[]),
            ReplyRef::Refused(reason) | ReplyRef::Lost(reason) => (None, reason.as_bytes()),
        }
    }

    /// Exact payload length of the encoded reply.
    pub fn encoded_len(&self) -> usize {
        let (fixed, body) = self.parts();
        fixed.map_or(0, |f| f.len()) + body.len()
    }

    /// Writes the payload into `out` (exactly [`encoded_len`](Self::encoded_len) bytes) and
    /// returns its header.
    pub fn encode_into(&self, out: &mut [u8]) -> Result<FrameHeader, EncodeError> {
        exact_size(out, self.encoded_len())?;
        let (fixed, body) = self.parts();
        let fixed = fixed.as_ref().map_or(&[][..], |f| &f[..]);
        out[..fixed.len()].copy_from_slice(fixed);
        out[fixed.len()..].copy_from_slice(body);
        Ok(FrameHeader::for_payload(self.kind(), out))
    }

    /// Encodes into a new buffer.
    pub fn encode(&self) -> (FrameHeader, Vec<u8>) {
        let mut out = vec![0u8; self.encoded_len()];
        let header = self
            .encode_into(&mut out)
            .expect("the buffer has the encoded length");
        (header, out)
    }
}

/// Checks the frame and decodes a reply (borrowing from `payload`).
pub fn decode_reply<'a>(
    header: &FrameHeader,
    payload: &'a [u8],
) -> Result<ReplyRef<'a>, ProtocolError> {
    let empty = |kind: &'static str| -> Result<(), ProtocolError> {
        if payload.is_empty() {
            Ok(())
        } else {
            Err(ProtocolError::Malformed {
                what: kind,
                detail: format!("expected an empty payload, found {} bytes", payload.len()),
            })
        }
    };
    Ok(match header.check(payload)? {
        MessageKind::Job => {
            need(payload, JOB_FIXED, "Job reply")?;
            let (fixed, job) = payload.split_at(JOB_FIXED);
            ReplyRef::Job {
                job,
                heartbeat_ms: u32::from_le_bytes(fixed.try_into().expect("4 bytes")),
            }
        }
        MessageKind::Wait => {
            empty("Wait reply")?;
            ReplyRef::Wait
        }
        MessageKind::Shutdown => {
            empty("Shutdown reply")?;
            ReplyRef::Shutdown
        }
        MessageKind::Renewed => {
            empty("Renewed reply")?;
            ReplyRef::Renewed
        }
        MessageKind::Refused => ReplyRef::Refused(text(payload, "Refused reason")?),
        MessageKind::Lost => ReplyRef::Lost(text(payload, "Lost reason")?),
        found @ (MessageKind::Request | MessageKind::Heartbeat) => {
            return Err(ProtocolError::UnexpectedKind {
                expected: "a reply (Job, Wait, Shutdown, Refused, Renewed or Lost)",
                found,
            });
        }
    })
}

/// Decodes a request from header bytes followed by payload bytes ([`FrameHeader::to_bytes`]).
pub fn decode_request_bytes(frame: &[u8]) -> Result<RequestRef<'_>, ProtocolError> {
    let (header, payload) = FrameHeader::from_bytes(frame)?;
    decode_request(&header, payload)
}

/// Decodes a reply from header bytes followed by payload bytes ([`FrameHeader::to_bytes`]).
pub fn decode_reply_bytes(frame: &[u8]) -> Result<ReplyRef<'_>, ProtocolError> {
    let (header, payload) = FrameHeader::from_bytes(frame)?;
    decode_reply(&header, payload)
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

// ---------------------------------------------------------------------------------------------
// Job and result payloads: bincode 2 (serde), one configuration for both sides.

/// Largest payload [`decode_payload`] will allocate for (a guard against a corrupt length).
pub const MAX_PAYLOAD_DECODE: usize = 1 << 30;

fn payload_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_PAYLOAD_DECODE>()
}

/// A job or result payload cannot be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// bincode failed to encode.
    #[error("cannot encode the {what} payload: {detail}")]
    Encode {
        /// e.g. "job".
        what: &'static str,
        /// bincode's message.
        detail: String,
    },
    /// bincode failed to decode.
    #[error("cannot decode the {what} payload: {detail}")]
    Decode {
        /// e.g. "job".
        what: &'static str,
        /// bincode's message.
        detail: String,
    },
    /// Decoding left bytes over.
    #[error("the {what} payload has {extra} trailing bytes")]
    Trailing {
        /// e.g. "job".
        what: &'static str,
        /// Bytes left over.
        extra: usize,
    },
}

/// Encodes a job or result (`what` names it in errors) as the payload of a [`Reply::Job`] or
/// [`Request::previous`].
pub fn encode_payload<T: serde::Serialize>(
    what: &'static str,
    value: &T,
) -> Result<Vec<u8>, PayloadError> {
    bincode::serde::encode_to_vec(value, payload_config()).map_err(|e| PayloadError::Encode {
        what,
        detail: e.to_string(),
    })
}

/// Decodes a payload made by [`encode_payload`]; every byte must be used.
pub fn decode_payload<T: serde::de::DeserializeOwned>(
    what: &'static str,
    bytes: &[u8],
) -> Result<T, PayloadError> {
    let (value, used) =
        bincode::serde::decode_from_slice(bytes, payload_config()).map_err(|e| {
            PayloadError::Decode {
                what,
                detail: e.to_string(),
            }
        })?;
    if used != bytes.len() {
        return Err(PayloadError::Trailing {
            what,
            extra: bytes.len() - used,
        });
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_is_crc32c_castagnoli() {
        // The standard check values of CRC-32C: a peer written in another language that uses
        // any CRC-32C implementation computes the same header checksums.
        assert_eq!(crc32c::crc32c(b""), 0);
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c::crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c::crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
    }

    #[test]
    fn request_round_trip() {
        for previous in [None, Some(&b""[..]), Some(&b"result bytes"[..])] {
            for idle in [false, true] {
                let req = RequestRef {
                    worker_id: "w-3",
                    idle,
                    previous,
                };
                let (header, payload) = req.encode().unwrap();
                assert_eq!(header.payload_len as usize, payload.len());
                assert_eq!(decode_request(&header, &payload).unwrap(), req);
                let mut frame = header.to_bytes().to_vec();
                frame.extend_from_slice(&payload);
                assert_eq!(decode_request_bytes(&frame).unwrap(), req);
                assert_eq!(req.to_owned().as_ref(), req);
            }
        }
    }

    #[test]
    fn reply_round_trip() {
        for reply in [
            ReplyRef::Job {
                job: b"job",
                heartbeat_ms: 30_000,
            },
            ReplyRef::Job {
                job: b"",
                heartbeat_ms: 0,
            },
            ReplyRef::Job {
                job: b"x",
                heartbeat_ms: u32::MAX,
            },
            ReplyRef::Wait,
            ReplyRef::Shutdown,
            ReplyRef::Refused("nope"),
            ReplyRef::Renewed,
            ReplyRef::Lost("job abc is done"),
        ] {
            let (header, payload) = reply.encode();
            assert_eq!(decode_reply(&header, &payload).unwrap(), reply);
            let mut frame = header.to_bytes().to_vec();
            frame.extend_from_slice(&payload);
            assert_eq!(decode_reply_bytes(&frame).unwrap(), reply);
            let mut buf = vec![0; reply.encoded_len()];
            assert_eq!(reply.encode_into(&mut buf).unwrap(), header);
            assert_eq!(reply.to_owned().as_ref(), reply);
        }
    }

    fn sample() -> (FrameHeader, Vec<u8>) {
        RequestRef {
            worker_id: "w0",
            idle: true,
            previous: Some(b"0123456789"),
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn rejects_bad_magic() {
        let (mut h, p) = sample();
        h.magic = 0xdead_beef;
        assert_eq!(
            decode_request(&h, &p),
            Err(ProtocolError::BadMagic { found: 0xdead_beef })
        );
        // garbage bytes
        let garbage: Vec<u8> = (0..100u8).map(|i| i.wrapping_mul(97)).collect();
        assert!(matches!(
            decode_request_bytes(&garbage),
            Err(ProtocolError::BadMagic { .. })
        ));
    }

    #[test]
    fn rejects_wrong_version_naming_both() {
        let (mut h, p) = sample();
        h.version = PROTOCOL_VERSION + 1;
        let err = decode_request(&h, &p).unwrap_err();
        assert_eq!(
            err,
            ProtocolError::VersionMismatch {
                ours: PROTOCOL_VERSION,
                theirs: PROTOCOL_VERSION + 1
            }
        );
        let text = err.to_string();
        assert!(text.contains(&PROTOCOL_VERSION.to_string()));
        assert!(text.contains(&(PROTOCOL_VERSION + 1).to_string()));
    }

    #[test]
    fn rejects_length_and_checksum_and_truncation() {
        let (h, p) = sample();
        assert_eq!(
            decode_request(&h, &p[..p.len() - 3]),
            Err(ProtocolError::LengthMismatch {
                announced: p.len() as u64,
                actual: p.len() - 3
            })
        );
        let mut q = p.clone();
        q[7] ^= 0x10;
        assert!(matches!(
            decode_request(&h, &q),
            Err(ProtocolError::ChecksumMismatch { .. })
        ));
        // a consistent frame (length and checksum match) whose content is cut short
        let short = &p[..3];
        let h2 = FrameHeader::for_payload(MessageKind::Request, short);
        assert!(matches!(
            decode_request(&h2, short),
            Err(ProtocolError::Truncated {
                what: "request",
                ..
            })
        ));
        // worker id length pointing past the end
        let mut cut = p.clone();
        cut[2] = 200;
        let h3 = FrameHeader::for_payload(MessageKind::Request, &cut);
        assert!(matches!(
            decode_request(&h3, &cut),
            Err(ProtocolError::Truncated {
                what: "request worker id",
                ..
            })
        ));
        // header itself truncated
        assert!(matches!(
            decode_request_bytes(&h.to_bytes()[..10]),
            Err(ProtocolError::Truncated {
                what: "frame header",
                ..
            })
        ));
    }

    #[test]
    fn rejects_wrong_kinds_and_fields() {
        let (mut h, p) = sample();
        assert!(matches!(
            decode_reply(&h, &p),
            Err(ProtocolError::UnexpectedKind {
                found: MessageKind::Request,
                ..
            })
        ));
        h.kind = 99;
        assert_eq!(decode_request(&h, &p), Err(ProtocolError::UnknownKind(99)));
        let (mut h, p) = sample();
        h.flags = 1;
        assert!(matches!(
            decode_request(&h, &p),
            Err(ProtocolError::Malformed { .. })
        ));
        let (h, p) = ReplyRef::Job {
            job: b"x",
            heartbeat_ms: 250,
        }
        .encode();
        assert!(matches!(
            decode_request(&h, &p),
            Err(ProtocolError::UnexpectedKind {
                found: MessageKind::Job,
                ..
            })
        ));
        let mut bad = b"\x02\x00\x02\x00w0".to_vec();
        let hb = FrameHeader::for_payload(MessageKind::Request, &bad);
        assert!(matches!(
            decode_request(&hb, &bad),
            Err(ProtocolError::Malformed { .. })
        ));
        bad[0] = 1;
        bad[2] = 2;
        bad[4] = b'/';
        let hb = FrameHeader::for_payload(MessageKind::Request, &bad);
        assert!(matches!(
            decode_request(&hb, &bad),
            Err(ProtocolError::Malformed { .. })
        ));
    }

    #[test]
    fn heartbeat_round_trip() {
        let beat = HeartbeatRef {
            worker_id: "w1-c42",
            job_id: "8d356cf9e9a0b1c2",
        };
        let (header, payload) = beat.encode().unwrap();
        assert_eq!(header.kind, MessageKind::Heartbeat as u32);
        assert_eq!(payload.len(), beat.encoded_len());
        assert_eq!(
            decode_to_coordinator(&header, &payload).unwrap(),
            ToCoordinator::Heartbeat(beat)
        );
        let mut buf = vec![0; beat.encoded_len()];
        assert_eq!(beat.encode_into(&mut buf).unwrap(), header);
        assert_eq!(beat.to_owned().as_ref(), beat);
        // A request decodes through the coordinator's entry point too.
        let (h, p) = sample();
        assert!(matches!(
            decode_to_coordinator(&h, &p),
            Ok(ToCoordinator::Request(RequestRef {
                worker_id: "w0",
                ..
            }))
        ));
    }

    #[test]
    fn heartbeat_rejects_bad_ids_and_kinds() {
        // Encoding checks both ids.
        let bad_worker = HeartbeatRef {
            worker_id: "w/1",
            job_id: "ab",
        };
        assert!(matches!(bad_worker.encode(), Err(EncodeError::Id(_))));
        for job_id in ["", "ab-cd", &"a".repeat(MAX_JOB_ID_LEN + 1)] {
            let beat = HeartbeatRef {
                worker_id: "w1",
                job_id,
            };
            assert!(
                matches!(beat.encode(), Err(EncodeError::JobId { .. })),
                "{job_id:?}"
            );
        }
        let beat = HeartbeatRef {
            worker_id: "w1",
            job_id: "ab12",
        };
        let (h, p) = beat.encode().unwrap();
        // Not a request, not a reply.
        assert!(matches!(
            decode_request(&h, &p),
            Err(ProtocolError::UnexpectedKind {
                found: MessageKind::Heartbeat,
                ..
            })
        ));
        assert!(matches!(
            decode_reply(&h, &p),
            Err(ProtocolError::UnexpectedKind {
                found: MessageKind::Heartbeat,
                ..
            })
        ));
        let (rh, rp) = ReplyRef::Renewed.encode();
        assert!(matches!(
            decode_to_coordinator(&rh, &rp),
            Err(ProtocolError::UnexpectedKind {
                found: MessageKind::Renewed,
                ..
            })
        ));
        // Another version is refused naming both.
        let mut old = h;
        old.version = 2;
        assert_eq!(
            decode_to_coordinator(&old, &p),
            Err(ProtocolError::VersionMismatch {
                ours: PROTOCOL_VERSION,
                theirs: 2
            })
        );
        // Consistent frames (length and checksum match) with a malformed payload.
        let frame = |bytes: &[u8]| {
            let header = FrameHeader::for_payload(MessageKind::Heartbeat, bytes);
            decode_to_coordinator(&header, bytes).map(|_| ())
        };
        assert!(matches!(
            frame(b"\x02"),
            Err(ProtocolError::Truncated {
                what: "heartbeat",
                ..
            })
        ));
        assert!(matches!(
            frame(b"\x09\x00w1ab"),
            Err(ProtocolError::Truncated {
                what: "heartbeat worker id",
                ..
            })
        ));
        assert!(matches!(
            frame(b"\x02\x00w/ab"),
            Err(ProtocolError::Malformed {
                what: "heartbeat worker id",
                ..
            })
        ));
        for job in [&b""[..], b"a b", b"\xff\xfe"] {
            let mut bytes = b"\x02\x00w1".to_vec();
            bytes.extend_from_slice(job);
            assert!(
                matches!(
                    frame(&bytes),
                    Err(ProtocolError::Malformed {
                        what: "heartbeat job id",
                        ..
                    })
                ),
                "{job:?}"
            );
        }
        // A damaged heartbeat fails its checksum.
        let mut q = p.clone();
        q[3] ^= 0x01;
        assert!(matches!(
            decode_to_coordinator(&h, &q),
            Err(ProtocolError::ChecksumMismatch { .. })
        ));
    }

    #[test]
    fn replies_reject_malformed_payloads() {
        let check = |kind: MessageKind, bytes: &[u8]| {
            let header = FrameHeader::for_payload(kind, bytes);
            decode_reply(&header, bytes).map(|_| ())
        };
        // A job reply shorter than its heartbeat interval.
        assert!(matches!(
            check(MessageKind::Job, b"\x01\x02\x03"),
            Err(ProtocolError::Truncated {
                what: "Job reply",
                needed: 4,
                available: 3
            })
        ));
        assert!(matches!(
            check(MessageKind::Renewed, b"x"),
            Err(ProtocolError::Malformed {
                what: "Renewed reply",
                ..
            })
        ));
        assert!(matches!(
            check(MessageKind::Lost, b"\xff"),
            Err(ProtocolError::Malformed {
                what: "Lost reason",
                ..
            })
        ));
        let mut buf = [0u8; 3];
        assert_eq!(
            ReplyRef::Job {
                job: b"",
                heartbeat_ms: 1
            }
            .encode_into(&mut buf),
            Err(EncodeError::BufferSize {
                needed: 4,
                actual: 3
            })
        );
    }

    #[test]
    fn payload_round_trip_and_errors() {
        #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        struct Outcome {
            id: String,
            curve: Vec<f32>,
            results: Result<Vec<u64>, String>,
        }
        let value = Outcome {
            id: "ab12".into(),
            curve: vec![0.5, -1.0, 3.25],
            results: Ok(vec![1, 2, 300]),
        };
        let bytes = encode_payload("result", &value).unwrap();
        assert_eq!(decode_payload::<Outcome>("result", &bytes).unwrap(), value);
        let err = decode_payload::<Outcome>("result", &bytes[..bytes.len() - 1]).unwrap_err();
        assert!(
            matches!(err, PayloadError::Decode { what: "result", .. }),
            "{err}"
        );
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(
            decode_payload::<Outcome>("result", &longer),
            Err(PayloadError::Trailing {
                what: "result",
                extra: 1
            })
        );
    }
}
