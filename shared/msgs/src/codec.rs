//! The one binary codec: bincode 2.0.1 inside a checked envelope.
//!
//! Wire layout (little endian):
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `RMG1` |
//! | 4..6 | schema version ([`SCHEMA_VERSION`]) |
//! | 6..8 | message kind ([`MessageKind`]) |
//! | 8..12 | payload length in bytes |
//! | 12.. | bincode (standard config) payload, exactly that long |
//!
//! Decoding checks every field before touching the payload, bounds the
//! payload by [`MAX_MESSAGE_BYTES`] (bincode's own limit is the same, so a
//! hostile length prefix cannot allocate more), and rejects trailing
//! bytes. It never panics.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Envelope magic.
pub const MAGIC: [u8; 4] = *b"RMG1";
/// Version of the message schemas; bumped on any incompatible change.
pub const SCHEMA_VERSION: u16 = 3;
/// Envelope header length in bytes.
pub const HEADER_LEN: usize = 12;
/// Largest payload accepted or produced (64 MiB).
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;
/// Largest sequence of envelopes ([`encode_all`]) accepted or produced:
/// the size of the largest single envelope.
pub const MAX_SEQUENCE_BYTES: usize = HEADER_LEN + MAX_MESSAGE_BYTES;

type Config = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<MAX_MESSAGE_BYTES>,
>;

fn config() -> Config {
    bincode::config::standard().with_limit::<MAX_MESSAGE_BYTES>()
}

/// Identifies the type of an encoded message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum MessageKind {
    /// [`crate::sensor::RgbdFrame`]
    RgbdFrame = 1,
    /// [`crate::sensor::CaptureRequest`]
    CaptureRequest = 2,
    /// [`crate::objects::ModelLibrary`]
    ModelLibrary = 3,
    /// [`crate::objects::PerceivedObjects`]
    PerceivedObjects = 4,
    /// [`crate::objects::LabelledFrame`]
    LabelledFrame = 5,
    /// [`crate::map::VoxelMap`]
    VoxelMap = 6,
    /// [`crate::motion::PlanRequest`]
    PlanRequest = 7,
    /// [`crate::motion::PlanReply`]
    PlanReply = 8,
    /// [`crate::robot::JointState`]
    JointState = 9,
    /// [`crate::robot::ExecuteRequest`]
    ExecuteRequest = 10,
    /// [`crate::robot::ExecuteReply`]
    ExecuteReply = 11,
    /// [`crate::robot::DriverStats`]
    DriverStats = 12,
    /// [`crate::task::TaskRequest`]
    TaskRequest = 13,
    /// [`crate::task::TaskReply`]
    TaskReply = 14,
    /// [`crate::task::TaskEvent`]
    TaskEvent = 15,
    /// [`crate::task::PlannerState`]
    PlannerState = 16,
    /// [`crate::graph::DependencyGraph`]
    DependencyGraph = 17,
}

impl MessageKind {
    /// Every kind.
    pub const ALL: [MessageKind; 17] = [
        MessageKind::RgbdFrame,
        MessageKind::CaptureRequest,
        MessageKind::ModelLibrary,
        MessageKind::PerceivedObjects,
        MessageKind::LabelledFrame,
        MessageKind::VoxelMap,
        MessageKind::PlanRequest,
        MessageKind::PlanReply,
        MessageKind::JointState,
        MessageKind::ExecuteRequest,
        MessageKind::ExecuteReply,
        MessageKind::DriverStats,
        MessageKind::TaskRequest,
        MessageKind::TaskReply,
        MessageKind::TaskEvent,
        MessageKind::PlannerState,
        MessageKind::DependencyGraph,
    ];

    /// The kind with this wire code.
    pub fn from_code(code: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u16 == code)
    }
}

/// A type that travels through the codec.
pub trait Message: Serialize + DeserializeOwned {
    /// Its kind in the envelope.
    const KIND: MessageKind;
    /// Schema name, for the Zenoh encoding (`rummage/<Name>/v<version>`).
    const SCHEMA: &'static str;
}

macro_rules! messages {
    ($($ty:path => $kind:ident, $schema:literal;)*) => {
        $(impl Message for $ty {
            const KIND: MessageKind = MessageKind::$kind;
            const SCHEMA: &'static str = $schema;
        })*
    };
}

messages! {
    crate::sensor::RgbdFrame => RgbdFrame, "rummage/RgbdFrame/v3";
    crate::sensor::CaptureRequest => CaptureRequest, "rummage/CaptureRequest/v3";
    crate::objects::ModelLibrary => ModelLibrary, "rummage/ModelLibrary/v3";
    crate::objects::PerceivedObjects => PerceivedObjects, "rummage/PerceivedObjects/v3";
    crate::objects::LabelledFrame => LabelledFrame, "rummage/LabelledFrame/v3";
    crate::map::VoxelMap => VoxelMap, "rummage/VoxelMap/v3";
    crate::motion::PlanRequest => PlanRequest, "rummage/PlanRequest/v3";
    crate::motion::PlanReply => PlanReply, "rummage/PlanReply/v3";
    crate::robot::JointState => JointState, "rummage/JointState/v3";
    crate::robot::ExecuteRequest => ExecuteRequest, "rummage/ExecuteRequest/v3";
    crate::robot::ExecuteReply => ExecuteReply, "rummage/ExecuteReply/v3";
    crate::robot::DriverStats => DriverStats, "rummage/DriverStats/v3";
    crate::task::TaskRequest => TaskRequest, "rummage/TaskRequest/v3";
    crate::task::TaskReply => TaskReply, "rummage/TaskReply/v3";
    crate::task::TaskEvent => TaskEvent, "rummage/TaskEvent/v3";
    crate::task::PlannerState => PlannerState, "rummage/PlannerState/v3";
    crate::graph::DependencyGraph => DependencyGraph, "rummage/DependencyGraph/v3";
}

/// Why bytes could not be decoded (or a value encoded).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// Fewer bytes than the envelope header.
    #[error("message too short: {len} bytes, the header alone is {HEADER_LEN}")]
    TooShort {
        /// Bytes available.
        len: usize,
    },
    /// The magic does not match.
    #[error("not a rummage message (bad magic {found:02x?})")]
    BadMagic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// The schema version differs from ours.
    #[error("schema version {found} is not supported (this build speaks {SCHEMA_VERSION})")]
    UnsupportedVersion {
        /// Version in the message.
        found: u16,
    },
    /// The message is of another kind than expected.
    #[error("expected a {expected:?} message, got kind code {found}")]
    WrongKind {
        /// Kind expected.
        expected: MessageKind,
        /// Kind code found.
        found: u16,
    },
    /// The payload exceeds [`MAX_MESSAGE_BYTES`].
    #[error("payload of {len} bytes exceeds the limit of {MAX_MESSAGE_BYTES}")]
    TooLarge {
        /// Declared or actual payload length.
        len: usize,
    },
    /// The payload is shorter than declared.
    #[error("truncated message: header declares {declared} payload bytes, {available} present")]
    Truncated {
        /// Declared length.
        declared: usize,
        /// Bytes present.
        available: usize,
    },
    /// Bytes follow the declared payload, or the payload was not fully consumed.
    #[error("{0} unexpected trailing bytes")]
    TrailingBytes(usize),
    /// The payload is not a valid encoding of the type.
    #[error("malformed payload: {0}")]
    Payload(String),
}

/// Encodes `msg` into an envelope.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, CodecError> {
    let payload = bincode::serde::encode_to_vec(msg, config())
        .map_err(|e| CodecError::Payload(e.to_string()))?;
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge { len: payload.len() });
    }
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    out.extend_from_slice(&(M::KIND as u16).to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Reads and checks the envelope header; returns the kind code and the payload.
pub fn peek(bytes: &[u8]) -> Result<(u16, &[u8]), CodecError> {
    if bytes.len() < HEADER_LEN {
        return Err(CodecError::TooShort { len: bytes.len() });
    }
    let magic = [bytes[0], bytes[1], bytes[2], bytes[3]];
    if magic != MAGIC {
        return Err(CodecError::BadMagic { found: magic });
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != SCHEMA_VERSION {
        return Err(CodecError::UnsupportedVersion { found: version });
    }
    let kind = u16::from_le_bytes([bytes[6], bytes[7]]);
    let declared = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    if declared > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge { len: declared });
    }
    let available = bytes.len() - HEADER_LEN;
    if available < declared {
        return Err(CodecError::Truncated {
            declared,
            available,
        });
    }
    if available > declared {
        return Err(CodecError::TrailingBytes(available - declared));
    }
    Ok((kind, &bytes[HEADER_LEN..]))
}

/// Decodes an envelope holding an `M`.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, CodecError> {
    let (kind, payload) = peek(bytes)?;
    if kind != M::KIND as u16 {
        return Err(CodecError::WrongKind {
            expected: M::KIND,
            found: kind,
        });
    }
    let (value, used) =
        bincode::serde::decode_from_slice::<M, _>(payload, config()).map_err(|e| match e {
            bincode::error::DecodeError::LimitExceeded => {
                CodecError::TooLarge { len: payload.len() }
            }
            bincode::error::DecodeError::UnexpectedEnd { .. } => CodecError::Truncated {
                declared: payload.len() + 1,
                available: payload.len(),
            },
            other => CodecError::Payload(other.to_string()),
        })?;
    if used != payload.len() {
        return Err(CodecError::TrailingBytes(payload.len() - used));
    }
    Ok(value)
}

/// Encodes several messages into one payload: their envelopes one after
/// another (each carries its own length, so a sequence of one is exactly
/// [`encode`]'s output). The whole is bounded like one envelope, by
/// [`MAX_SEQUENCE_BYTES`].
pub fn encode_all<M: Message>(msgs: &[&M]) -> Result<Vec<u8>, CodecError> {
    let mut out = Vec::new();
    for m in msgs {
        out.extend_from_slice(&encode(*m)?);
        if out.len() > MAX_SEQUENCE_BYTES {
            return Err(CodecError::TooLarge { len: out.len() });
        }
    }
    Ok(out)
}

/// Decodes a payload of [`encode_all`]: one or more envelopes, each
/// checked as [`decode`] checks one. An empty payload is
/// [`CodecError::TooShort`], like one shorter than a header.
pub fn decode_all<M: Message>(bytes: &[u8]) -> Result<Vec<M>, CodecError> {
    if bytes.len() > MAX_SEQUENCE_BYTES {
        return Err(CodecError::TooLarge { len: bytes.len() });
    }
    let mut out = Vec::new();
    let mut rest = bytes;
    loop {
        if rest.len() < HEADER_LEN {
            return Err(CodecError::TooShort { len: rest.len() });
        }
        let declared = u32::from_le_bytes([rest[8], rest[9], rest[10], rest[11]]) as usize;
        // The header's own checks (magic, version, length) come from
        // `decode` on exactly this envelope's bytes.
        let end = HEADER_LEN.saturating_add(declared).min(rest.len());
        out.push(decode::<M>(&rest[..end])?);
        rest = &rest[end..];
        if rest.is_empty() {
            return Ok(out);
        }
    }
}

/// Why a JSON payload could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("malformed JSON payload: {0}")]
pub struct JsonError(pub String);

/// Client-facing JSON encoding (planner state, graphs, reports, summaries).
pub fn to_json<T: Serialize>(value: &T) -> Vec<u8> {
    // Serialising our own plain data types to JSON cannot fail (no maps
    // with non-string keys); fall back to `null` rather than panic.
    serde_json::to_vec(value).unwrap_or_else(|_| b"null".to_vec())
}

/// Reads a client-facing JSON payload.
pub fn from_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, JsonError> {
    serde_json::from_slice(bytes).map_err(|e| JsonError(e.to_string()))
}

/// Media type of binary payloads (with the schema as the Zenoh encoding's schema).
pub const BINARY_ENCODING: &str = "application/octet-stream";
/// Media type of JSON payloads.
pub const JSON_ENCODING: &str = "application/json";
