//! Zenoh plumbing shared by every rummage service and client.
//!
//! - [`BusConfig`] turns connection settings (endpoints, an optional Zenoh
//!   json5 file, the cell name) into a `zenoh::Config`. Services and
//!   clients always run in **client mode with multicast scouting off** and
//!   connect to one router (since Zenoh 1.9 peers do not relay for each
//!   other).
//! - [`Router`] runs a Zenoh router in-process (the embedded default of
//!   `rummage up`) or stand-alone (`rummage router`).
//! - [`Bus`] is an open session plus the cell's [`Keys`]: typed
//!   [`Bus::put`], [`Bus::subscribe`], [`Bus::query`] and [`Bus::serve`],
//!   all through `rummage_msgs::codec`, with the Zenoh encoding set.
//!   Malformed messages are counted ([`Bus::malformed`]) and logged, never
//!   fatal.
//! - [`WorkerPool`] spreads plan requests over the motion-planner workers;
//!   [`Presence`] follows which services are up ([`Bus::announce`]).
//!
//! Zenoh needs tokio's multi-thread runtime.

mod bus;
mod config;
mod mailbox;
pub mod pool;
pub mod presence;
mod router;

pub use bus::{
    BatchItem, BatchReplies, Bus, Incoming, Queryable, RawSubscriber, Subscriber, DEFAULT_QUEUE,
};
pub use config::{free_local_endpoint, BusConfig, DEFAULT_ENDPOINT};
pub use pool::{PoolError, WorkerPool};
pub use presence::Presence;
pub use router::Router;
pub use rummage_msgs::keys::Keys;

use rummage_msgs::CodecError;

/// Default query timeout.
pub const DEFAULT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Why a bus operation failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// Zenoh itself failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The configuration is unusable.
    #[error("{origin}: {reason}")]
    Config {
        /// Which file or field.
        origin: String,
        /// Why.
        reason: String,
    },
    /// A payload could not be decoded.
    #[error("malformed reply on `{key}`: {source}")]
    Codec {
        /// The key.
        key: String,
        /// The codec error.
        source: CodecError,
    },
    /// Nobody answered in time.
    #[error("no reply on `{key}` within {timeout_ms} ms")]
    Timeout {
        /// The key.
        key: String,
        /// The timeout.
        timeout_ms: u64,
    },
    /// The answerer replied with an error.
    #[error("`{key}` answered with an error: {message}")]
    Remote {
        /// The key.
        key: String,
        /// The error text.
        message: String,
    },
    /// A key segment was invalid.
    #[error(transparent)]
    Key(#[from] rummage_msgs::keys::BadSegment),
}

impl From<zenoh::Error> for BusError {
    fn from(e: zenoh::Error) -> Self {
        BusError::Zenoh(e.to_string())
    }
}
