//! Property tests of the codec over every message type, including hostile input.

use crate::codec::*;
use crate::graph::DependencyGraph;
use crate::map::VoxelMap;
use crate::motion::{PlanReply, PlanRequest};
use crate::objects::{LabelledFrame, ModelLibrary, PerceivedObjects};
use crate::robot::{DriverStats, ExecuteReply, ExecuteRequest, JointState};
use crate::sensor::{CaptureRequest, RgbdFrame};
use crate::task::{PlannerState, TaskEvent, TaskReply, TaskRequest};
use proptest::prelude::*;

/// Decodes `bytes` as every message type; none may panic.
fn decode_as_every_type(bytes: &[u8]) {
    let _ = decode::<RgbdFrame>(bytes);
    let _ = decode::<CaptureRequest>(bytes);
    let _ = decode::<ModelLibrary>(bytes);
    let _ = decode::<PerceivedObjects>(bytes);
    let _ = decode::<LabelledFrame>(bytes);
    let _ = decode::<VoxelMap>(bytes);
    let _ = decode::<PlanRequest>(bytes);
    let _ = decode::<PlanReply>(bytes);
    let _ = decode::<JointState>(bytes);
    let _ = decode::<ExecuteRequest>(bytes);
    let _ = decode::<ExecuteReply>(bytes);
    let _ = decode::<DriverStats>(bytes);
    let _ = decode::<TaskRequest>(bytes);
    let _ = decode::<TaskReply>(bytes);
    let _ = decode::<TaskEvent>(bytes);
    let _ = decode::<PlannerState>(bytes);
    let _ = decode::<DependencyGraph>(bytes);
}

fn header(kind: u16, len: u32) -> Vec<u8> {
    let mut h = MAGIC.to_vec();
    h.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    h.extend_from_slice(&kind.to_le_bytes());
    h.extend_from_slice(&len.to_le_bytes());
    h
}

macro_rules! codec_props {
    ($($name:ident: $ty:ty;)*) => {$(
        mod $name {
            use super::*;
            proptest! {
                #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

                #[test]
                fn round_trips(msg in any::<$ty>()) {
                    let bytes = encode(&msg).unwrap();
                    let back: $ty = decode(&bytes).unwrap();
                    // Compare encodings, not values: NaN != NaN.
                    prop_assert_eq!(encode(&back).unwrap(), bytes);
                }

                #[test]
                fn truncation_is_an_error(msg in any::<$ty>(), cut in any::<prop::sample::Index>()) {
                    let bytes = encode(&msg).unwrap();
                    let n = cut.index(bytes.len());
                    prop_assert!(decode::<$ty>(&bytes[..n]).is_err());
                }

                #[test]
                fn trailing_bytes_are_an_error(msg in any::<$ty>(), extra in 1usize..16) {
                    let mut bytes = encode(&msg).unwrap();
                    bytes.extend(std::iter::repeat_n(0u8, extra));
                    prop_assert_eq!(decode::<$ty>(&bytes), Err(CodecError::TrailingBytes(extra)));
                    // A payload that does not consume its declared length is rejected too.
                    let mut padded = encode(&msg).unwrap();
                    let len = (padded.len() - HEADER_LEN + extra) as u32;
                    padded[8..12].copy_from_slice(&len.to_le_bytes());
                    padded.extend(std::iter::repeat_n(0u8, extra));
                    prop_assert!(matches!(decode::<$ty>(&padded), Err(CodecError::TrailingBytes(_)) | Err(CodecError::Payload(_))));
                }

                #[test]
                fn wrong_version_and_kind_are_errors(msg in any::<$ty>(), version in any::<u16>(), kind in any::<u16>()) {
                    let good = encode(&msg).unwrap();
                    let mut bytes = good.clone();
                    bytes[4..6].copy_from_slice(&version.to_le_bytes());
                    if version != SCHEMA_VERSION {
                        prop_assert_eq!(decode::<$ty>(&bytes), Err(CodecError::UnsupportedVersion { found: version }));
                    }
                    let mut bytes = good;
                    bytes[6..8].copy_from_slice(&kind.to_le_bytes());
                    if kind != <$ty as Message>::KIND as u16 {
                        prop_assert_eq!(
                            decode::<$ty>(&bytes),
                            Err(CodecError::WrongKind { expected: <$ty as Message>::KIND, found: kind })
                        );
                    }
                }

                #[test]
                fn hostile_payloads_never_panic(payload in prop::collection::vec(any::<u8>(), 0..512)) {
                    // A valid header around arbitrary bytes reaches bincode itself.
                    let mut bytes = header(<$ty as Message>::KIND as u16, payload.len() as u32);
                    bytes.extend_from_slice(&payload);
                    let _ = decode::<$ty>(&bytes);
                }
            }

            #[test]
            fn oversized_declaration_is_rejected_before_reading() {
                let bytes = header(<$ty as Message>::KIND as u16, u32::MAX);
                assert_eq!(decode::<$ty>(&bytes), Err(CodecError::TooLarge { len: u32::MAX as usize }));
            }

            #[test]
            fn huge_length_prefix_is_bounded() {
                // Varint marker 253 (u64 follows) with u64::MAX: read as a
                // length it claims 2^64 − 1 elements; bincode's limit must
                // refuse it without allocating. Every field of every message
                // fails on this input (0xFF is not a valid varint marker).
                let mut payload = vec![253u8];
                payload.extend_from_slice(&u64::MAX.to_le_bytes());
                payload.extend(std::iter::repeat_n(0xFFu8, 55));
                let mut bytes = header(<$ty as Message>::KIND as u16, payload.len() as u32);
                bytes.extend_from_slice(&payload);
                assert!(decode::<$ty>(&bytes).is_err());
                for prefix in 0..bytes.len() {
                    assert!(decode::<$ty>(&bytes[..prefix]).is_err());
                }
            }
        }
    )*};
}

codec_props! {
    rgbd_frame: RgbdFrame;
    capture_request: CaptureRequest;
    model_library: ModelLibrary;
    perceived_objects: PerceivedObjects;
    labelled_frame: LabelledFrame;
    voxel_map: VoxelMap;
    plan_request: PlanRequest;
    plan_reply: PlanReply;
    joint_state: JointState;
    execute_request: ExecuteRequest;
    execute_reply: ExecuteReply;
    driver_stats: DriverStats;
    task_request: TaskRequest;
    task_reply: TaskReply;
    task_event: TaskEvent;
    planner_state: PlannerState;
    dependency_graph: DependencyGraph;
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        decode_as_every_type(&bytes);
    }

    #[test]
    fn random_bytes_behind_magic_never_panic(kind in 0u16..20, body in prop::collection::vec(any::<u8>(), 0..256)) {
        let mut bytes = header(kind, body.len() as u32);
        bytes.extend_from_slice(&body);
        decode_as_every_type(&bytes);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn a_sequence_round_trips_and_a_sequence_of_one_is_one_message(
        msgs in prop::collection::vec(any::<PlanRequest>(), 1..6),
    ) {
        let refs: Vec<&PlanRequest> = msgs.iter().collect();
        let bytes = encode_all(&refs).unwrap();
        let back: Vec<PlanRequest> = decode_all(&bytes).unwrap();
        prop_assert_eq!(back.len(), msgs.len());
        let again: Vec<&PlanRequest> = back.iter().collect();
        prop_assert_eq!(encode_all(&again).unwrap(), bytes);
        let one = encode_all(&refs[..1]).unwrap();
        prop_assert_eq!(&one, &encode(refs[0]).unwrap());
        prop_assert!(decode::<PlanRequest>(&one).is_ok());
    }

    #[test]
    fn a_cut_or_padded_sequence_is_an_error(
        msgs in prop::collection::vec(any::<PlanRequest>(), 1..6),
        cut in any::<prop::sample::Index>(),
        extra in 1usize..16,
    ) {
        let refs: Vec<&PlanRequest> = msgs.iter().collect();
        let bytes = encode_all(&refs).unwrap();
        // A cut between two envelopes leaves a shorter sequence, which
        // decodes to the messages before it; a cut anywhere else (or
        // before the first envelope ends) is an error.
        let mut ends = Vec::new();
        for m in &refs {
            ends.push(ends.last().copied().unwrap_or(0) + encode(*m).unwrap().len());
        }
        let n = cut.index(bytes.len());
        match ends.iter().position(|&e| e == n) {
            Some(k) => {
                let back = decode_all::<PlanRequest>(&bytes[..n]).unwrap();
                let back: Vec<&PlanRequest> = back.iter().collect();
                prop_assert_eq!(encode_all(&back).unwrap(), encode_all(&refs[..=k]).unwrap());
            }
            None => prop_assert!(decode_all::<PlanRequest>(&bytes[..n]).is_err()),
        }
        let mut padded = bytes.clone();
        padded.extend(std::iter::repeat_n(0u8, extra));
        prop_assert!(decode_all::<PlanRequest>(&padded).is_err());
        // Another kind anywhere in the sequence is an error.
        let mut mixed = bytes;
        mixed.extend_from_slice(&encode(&JointState::default()).unwrap());
        let wrong = matches!(decode_all::<PlanRequest>(&mixed), Err(CodecError::WrongKind { .. }));
        prop_assert!(wrong);
    }

    #[test]
    fn hostile_sequences_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode_all::<PlanRequest>(&bytes);
        let _ = decode_all::<JointState>(&bytes);
    }
}

#[test]
fn kinds_are_unique_and_complete() {
    let mut codes: Vec<u16> = MessageKind::ALL.iter().map(|k| *k as u16).collect();
    codes.sort_unstable();
    codes.dedup();
    assert_eq!(codes.len(), MessageKind::ALL.len());
    for k in MessageKind::ALL {
        assert_eq!(MessageKind::from_code(k as u16), Some(k));
    }
    assert_eq!(MessageKind::from_code(0), None);
}

#[test]
fn bad_magic_and_short_input() {
    assert_eq!(
        decode::<JointState>(b"short"),
        Err(CodecError::TooShort { len: 5 })
    );
    let mut bytes = encode(&JointState::default()).unwrap();
    bytes[0] = b'X';
    assert!(matches!(
        decode::<JointState>(&bytes),
        Err(CodecError::BadMagic { .. })
    ));
}

#[test]
fn json_round_trip_of_client_payloads() {
    let g = DependencyGraph::default();
    let back: DependencyGraph = from_json(&to_json(&g)).unwrap();
    assert_eq!(back, g);
    assert!(from_json::<DependencyGraph>(b"{not json").is_err());
}
