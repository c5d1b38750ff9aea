//! rummage wire contracts.
//!
//! This crate owns every message that crosses a process boundary, the Zenoh
//! key expressions they travel on ([`keys`]), and the one codec that turns
//! them into bytes ([`codec`]). Services depend on this crate and never on
//! each other.
//!
//! Messages are grouped by direction of travel so the data flow reads from
//! the module list:
//!
//! | module | from → to |
//! |---|---|
//! | [`sensor`] | camera (simulated or real bridge) → perception |
//! | [`objects`] | model library, perception → mapping, task planner, motion planner |
//! | [`map`] | mapping → task planner, motion planner, clients |
//! | [`graph`] | task planner → clients |
//! | [`motion`] | task planner ↔ motion-planner workers |
//! | [`robot`] | task planner ↔ robot driver |
//! | [`task`] | clients ↔ task planner |
//!
//! Binary payloads use [`codec::encode`] / [`codec::decode`] (bincode 2.0.1
//! inside a checked envelope); client-facing payloads (planner state,
//! graphs, reports, summaries) are JSON via [`codec::to_json`].

pub mod codec;
pub mod graph;
pub mod ids;
pub mod keys;
pub mod map;
pub mod motion;
pub mod objects;
pub mod robot;
pub mod sensor;
pub mod task;

pub use codec::{decode, encode, CodecError, Message, MessageKind};
pub use ids::{ModelId, ObjectId};
pub use rummage_geom::{CameraIntrinsics, GridSpec, Pose, Shape};

#[cfg(test)]
mod codec_props;
