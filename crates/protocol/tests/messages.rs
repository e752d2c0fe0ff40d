//! Round trips, golden bytes and refusals of every message type.

use cosim_protocol::control::{check_hello, HandshakeError};
use cosim_protocol::wire::{check_sample, DataError};
use cosim_protocol::*;
use proptest::prelude::*;

/// The bytes of a wire value as they cross shared memory. Called only with
/// `BodyPose` and `StepHeader`, whose layouts this file pins.
fn as_bytes<T: Copy>(value: &T) -> &[u8] {
    // SAFETY: both types are `#[repr(C)]` plain data whose fields fill them
    // without padding (the size and offset asserts below), so every byte is
    // initialised; the slice borrows `value` and lives no longer.
    unsafe {
        std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>())
    }
}

fn le(parts: &[&[u8]]) -> Vec<u8> {
    parts.concat()
}

#[test]
fn advance_has_documented_bytes() {
    let bytes = ControlMessage::Advance {
        step: 7,
        t: 0.5,
        dt: 1e-3,
    }
    .encode();
    let expected = le(&[
        &2u32.to_le_bytes(),
        &7u64.to_le_bytes(),
        &0.5f64.to_le_bytes(),
        &1e-3f64.to_le_bytes(),
    ]);
    assert_eq!(bytes, expected);
}

#[test]
fn hello_has_documented_bytes() {
    let msg = ControlMessage::Hello {
        protocol_version: 1,
        role: Role::Multibody,
        run_id: "r1".into(),
        scene_digest: "ab".into(),
    };
    let expected = le(&[
        &0u32.to_le_bytes(),
        &1u32.to_le_bytes(),
        &1u32.to_le_bytes(),
        &2u64.to_le_bytes(),
        b"r1",
        &2u64.to_le_bytes(),
        b"ab",
    ]);
    assert_eq!(msg.encode(), expected);
}

#[test]
fn ready_with_a_bed_report_has_documented_bytes() {
    let bed = BedReport {
        particles: 7,
        height: 0.5,
        surface_height: 0.52,
        packing_fraction: 0.6,
        interior_packing_fraction: 0.61,
        impact_zone_packing_fraction: f64::NAN,
        residual_ke_per_particle_j: 1e-9,
        settle_friction: 0.3,
    };
    let msg = ControlMessage::Ready {
        protocol_version: PROTOCOL_VERSION,
        role: Role::Dem,
        scene_digest: "ab".into(),
        solver: "s".into(),
        bed: Some(bed),
    };
    let mut expected = le(&[
        &1u32.to_le_bytes(),
        &PROTOCOL_VERSION.to_le_bytes(),
        &0u32.to_le_bytes(),
        &2u64.to_le_bytes(),
        b"ab",
        &1u64.to_le_bytes(),
        b"s",
        &[1u8],
        &7u64.to_le_bytes(),
    ]);
    for (_, v) in bed.named() {
        expected.extend(v.to_le_bytes());
    }
    assert_eq!(msg.encode(), expected);
    let without = ControlMessage::Ready {
        protocol_version: PROTOCOL_VERSION,
        role: Role::Multibody,
        scene_digest: "ab".into(),
        solver: "s".into(),
        bed: None,
    };
    assert_eq!(without.encode().last(), Some(&0u8));
}

#[test]
fn checkpoint_messages_have_documented_bytes() {
    let path = le(&[&5u64.to_le_bytes(), b"c/x.s"]);
    let cases = [
        (
            ControlMessage::Checkpoint {
                step: 9,
                path: "c/x.s".into(),
            },
            le(&[&6u32.to_le_bytes(), &9u64.to_le_bytes(), &path]),
        ),
        (
            ControlMessage::CheckpointDone { step: 9 },
            le(&[&7u32.to_le_bytes(), &9u64.to_le_bytes()]),
        ),
        (
            ControlMessage::CheckpointUnsupported {
                reason: "no".into(),
            },
            le(&[&8u32.to_le_bytes(), &2u64.to_le_bytes(), b"no"]),
        ),
        (
            ControlMessage::Restore {
                step: 9,
                path: "c/x.s".into(),
            },
            le(&[&9u32.to_le_bytes(), &9u64.to_le_bytes(), &path]),
        ),
        (
            ControlMessage::Restored { step: 9 },
            le(&[&10u32.to_le_bytes(), &9u64.to_le_bytes()]),
        ),
    ];
    for (msg, expected) in cases {
        assert_eq!(msg.encode(), expected, "{}", msg.kind());
        assert_eq!(ControlMessage::decode(&expected).unwrap(), msg);
    }
}

#[test]
fn checkpoint_and_restore_without_a_path_are_refused() {
    for msg in [
        ControlMessage::Checkpoint {
            step: 1,
            path: String::new(),
        },
        ControlMessage::Restore {
            step: 1,
            path: String::new(),
        },
    ] {
        let err = ControlMessage::decode(&msg.encode()).unwrap_err();
        assert!(err.to_string().contains("empty path"), "{err}");
    }
}

#[test]
fn shutdown_is_its_variant_index_alone() {
    assert_eq!(
        ControlMessage::Shutdown.encode(),
        4u32.to_le_bytes().to_vec()
    );
}

#[test]
fn body_pose_layout_is_pinned() {
    assert_eq!(std::mem::size_of::<BodyPose>(), 112);
    assert_eq!(std::mem::offset_of!(BodyPose, position), 8);
    assert_eq!(std::mem::offset_of!(BodyPose, orientation), 32);
    assert_eq!(std::mem::offset_of!(BodyPose, velocity), 64);
    assert_eq!(std::mem::offset_of!(BodyPose, angular_velocity), 88);
    let p = BodyPose {
        body_id: 3,
        reserved: 0,
        position: [1.0, 2.0, 3.0],
        orientation: [1.0, 0.0, 0.0, 0.0],
        velocity: [0.0, 0.0, -1.0],
        angular_velocity: [0.0, 0.0, 0.5],
    };
    let mut expected = vec![3, 0, 0, 0, 0, 0, 0, 0];
    for x in [
        1.0f64, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.5,
    ] {
        expected.extend_from_slice(&x.to_le_bytes());
    }
    assert_eq!(as_bytes(&p), &expected[..]);
    assert_eq!(&as_bytes(&p)[8..16], &[0, 0, 0, 0, 0, 0, 0xf0, 0x3f]);
}

#[test]
fn body_wrench_and_header_layout_is_pinned() {
    assert_eq!(std::mem::size_of::<BodyWrench>(), 640);
    assert_eq!(std::mem::offset_of!(BodyWrench, force), 8);
    assert_eq!(std::mem::offset_of!(BodyWrench, torque), 32);
    assert_eq!(std::mem::offset_of!(BodyWrench, peak_force), 56);
    assert_eq!(std::mem::offset_of!(BodyWrench, stiffness), 64);
    assert_eq!(std::mem::offset_of!(BodyWrench, damping), 352);
    // Row-major: K[r][c] at 64 + 8 (6 r + c); serde writes the same bytes.
    let mut w = BodyWrench::default();
    w.stiffness[1][2] = -1.0;
    w.damping[5][5] = 2.0;
    let bytes = as_bytes(&w);
    assert_eq!(&bytes[64 + 8 * 8..64 + 8 * 9], &(-1.0f64).to_le_bytes());
    assert_eq!(&bytes[352 + 8 * 35..640], &2.0f64.to_le_bytes());
    let encoded = bincode::serde::encode_to_vec(w, cosim_protocol::control::BINCODE_CONFIG)
        .expect("a wrench encodes");
    assert_eq!(&encoded[..], bytes);
    assert_eq!(std::mem::size_of::<StepHeader>(), 24);
    assert_eq!(std::mem::offset_of!(StepHeader, time), 8);
    assert_eq!(std::mem::offset_of!(StepHeader, n_bodies), 16);
    let h = StepHeader {
        step: 0x0102,
        time: -2.0,
        n_bodies: 5,
        reserved: 0,
    };
    let expected = le(&[
        &0x0102u64.to_le_bytes(),
        &(-2.0f64).to_le_bytes(),
        &5u32.to_le_bytes(),
        &0u32.to_le_bytes(),
    ]);
    assert_eq!(as_bytes(&h), &expected[..]);
}

#[test]
fn version_mismatch_is_refused_naming_both_versions() {
    let hello = ControlMessage::Hello {
        protocol_version: PROTOCOL_VERSION + 1,
        role: Role::Dem,
        run_id: "x".into(),
        scene_digest: "d".into(),
    };
    let err = check_hello(&hello, Role::Dem, "d").unwrap_err();
    assert_eq!(
        err,
        HandshakeError::Version {
            ours: PROTOCOL_VERSION,
            theirs: PROTOCOL_VERSION + 1
        }
    );
    let text = err.to_string();
    assert!(
        text.contains(&PROTOCOL_VERSION.to_string())
            && text.contains(&(PROTOCOL_VERSION + 1).to_string()),
        "{text}"
    );
}

#[test]
fn digest_mismatch_is_refused_naming_both_digests() {
    let hello = ControlMessage::Hello {
        protocol_version: PROTOCOL_VERSION,
        role: Role::Dem,
        run_id: "x".into(),
        scene_digest: "aaaa".into(),
    };
    let text = check_hello(&hello, Role::Dem, "bbbb")
        .unwrap_err()
        .to_string();
    assert!(text.contains("aaaa") && text.contains("bbbb"), "{text}");
    assert!(check_hello(&hello, Role::Multibody, "aaaa").is_err());
    assert_eq!(check_hello(&hello, Role::Dem, "aaaa").unwrap(), "x");
}

#[test]
fn trailing_and_truncated_bytes_are_refused() {
    let mut bytes = ControlMessage::Advance {
        step: 1,
        t: 0.0,
        dt: 1e-3,
    }
    .encode();
    bytes.push(0);
    assert!(matches!(
        ControlMessage::decode(&bytes),
        Err(DecodeError::TrailingBytes { extra: 1, .. })
    ));
    bytes.truncate(10);
    assert!(matches!(
        ControlMessage::decode(&bytes),
        Err(DecodeError::Malformed { .. })
    ));
    assert!(ControlMessage::decode(&99u32.to_le_bytes()).is_err());
    let nan_dt = ControlMessage::Advance {
        step: 1,
        t: 0.0,
        dt: f64::NAN,
    }
    .encode();
    assert!(ControlMessage::decode(&nan_dt).is_err());
}

#[test]
fn data_samples_are_checked_for_step_length_order_and_finiteness() {
    let h = StepHeader {
        step: 4,
        time: 0.1,
        n_bodies: 2,
        reserved: 0,
    };
    let mut w = [
        BodyWrench::default(),
        BodyWrench {
            body_id: 1,
            ..Default::default()
        },
    ];
    assert_eq!(check_sample(&h, &w, 4, 2), Ok(()));
    assert!(matches!(
        check_sample(&h, &w, 5, 2),
        Err(DataError::WrongStep {
            expected: 5,
            got: 4,
            ..
        })
    ));
    assert!(matches!(
        check_sample(&h, &w[..1], 4, 2),
        Err(DataError::WrongLength { got: 1, .. })
    ));
    assert!(matches!(
        check_sample(&h, &w, 4, 3),
        Err(DataError::WrongLength { expected: 3, .. })
    ));
    w[1].torque[2] = f64::INFINITY;
    let err = check_sample(&h, &w, 4, 2).unwrap_err();
    assert!(matches!(
        err,
        DataError::NonFinite {
            body: 1,
            field: "torque",
            ..
        }
    ));
    assert_eq!(
        err.to_string(),
        "wrench sample for step 4: non-finite torque of body 1: [0.0, 0.0, inf]"
    );
    w[1].torque[2] = 0.0;
    w[1].stiffness[3][4] = f64::NAN;
    assert!(matches!(
        check_sample(&h, &w, 4, 2),
        Err(DataError::NonFinite {
            field: "stiffness",
            ..
        })
    ));
    w[1].stiffness[3][4] = 0.0;
    w[0].damping[0][0] = f64::NEG_INFINITY;
    assert!(matches!(
        check_sample(&h, &w, 4, 2),
        Err(DataError::NonFinite {
            body: 0,
            field: "damping",
            ..
        })
    ));
    w[0].damping[0][0] = 0.0;
    w[1].body_id = 7;
    assert!(matches!(
        check_sample(&h, &w, 4, 2),
        Err(DataError::WrongBody {
            index: 1,
            got: 7,
            ..
        })
    ));
}

fn bed_report() -> impl Strategy<Value = BedReport> {
    (any::<u64>(), proptest::array::uniform7(any::<f64>())).prop_map(|(particles, f)| BedReport {
        particles,
        height: f[0],
        surface_height: f[1],
        packing_fraction: f[2],
        interior_packing_fraction: f[3],
        impact_zone_packing_fraction: f[4],
        residual_ke_per_particle_j: f[5],
        settle_friction: f[6],
    })
}

fn role() -> impl Strategy<Value = Role> {
    prop_oneof![Just(Role::Dem), Just(Role::Multibody)]
}

fn message() -> impl Strategy<Value = ControlMessage> {
    let diag = (
        any::<f64>(),
        any::<u64>(),
        proptest::collection::vec((".{0,8}", any::<f64>()), 0..4),
    )
        .prop_map(|(e, c, values)| Diagnostics {
            kinetic_energy: e,
            contacts: c,
            values,
            ..Default::default()
        });
    prop_oneof![
        (any::<u32>(), role(), "[a-z0-9]{0,12}", "[a-f0-9]{0,32}").prop_map(|(v, r, id, d)| {
            ControlMessage::Hello {
                protocol_version: v,
                role: r,
                run_id: id,
                scene_digest: d,
            }
        }),
        (
            any::<u32>(),
            role(),
            ".{0,16}",
            ".{0,16}",
            proptest::option::of(bed_report())
        )
            .prop_map(|(v, r, d, s, bed)| {
                ControlMessage::Ready {
                    protocol_version: v,
                    role: r,
                    scene_digest: d,
                    solver: s,
                    bed,
                }
            }),
        (any::<u64>(), -1e6..1e6f64, 1e-9..1.0f64)
            .prop_map(|(step, t, dt)| ControlMessage::Advance { step, t, dt }),
        (any::<u64>(), diag)
            .prop_map(|(step, diagnostics)| ControlMessage::Done { step, diagnostics }),
        Just(ControlMessage::Shutdown),
        ".{0,40}".prop_map(|reason| ControlMessage::Error { reason }),
        (any::<u64>(), ".{1,40}")
            .prop_map(|(step, path)| ControlMessage::Checkpoint { step, path }),
        any::<u64>().prop_map(|step| ControlMessage::CheckpointDone { step }),
        ".{0,40}".prop_map(|reason| ControlMessage::CheckpointUnsupported { reason }),
        (any::<u64>(), ".{1,40}").prop_map(|(step, path)| ControlMessage::Restore { step, path }),
        any::<u64>().prop_map(|step| ControlMessage::Restored { step }),
    ]
}

fn same(a: &ControlMessage, b: &ControlMessage) -> bool {
    // NaN payloads compare by bits.
    format!("{a:?}") == format!("{b:?}")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn every_message_round_trips(msg in message()) {
        let bytes = msg.encode();
        let back = ControlMessage::decode(&bytes).unwrap();
        prop_assert!(same(&msg, &back));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        let _ = ControlMessage::decode(&bytes);
    }

    #[test]
    fn every_truncation_is_refused(msg in message(), cut in 0usize..64) {
        let bytes = msg.encode();
        if cut < bytes.len() {
            prop_assert!(ControlMessage::decode(&bytes[..cut]).is_err());
        }
    }
}
