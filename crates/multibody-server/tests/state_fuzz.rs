//! The multibody server's own state payload ([`ServerState`]: the
//! `SystemState` and the bodies' interval-start states, what its
//! checkpoint file holds and `Restore` decodes), damaged in every way the
//! file readers are fuzzed with (cut short, a length field rewritten,
//! random bytes written over it, bytes appended; as a checkpoint file with
//! its checksum left stale or forged to match): it is restored or refused,
//! never a panic, never an allocation beyond what its size can justify,
//! and a restored state is sound and steps without a panic (issue 23: the
//! payload was fuzzed only through a representative stand-in).

use std::path::Path;
use std::sync::atomic::Ordering;

use cosim_multibody_server::{MultibodySolver, ServerState};
use cosim_protocol::checkpoint::{decode_file, encode_file, CheckpointHeader};
use cosim_protocol::solver::Solver;
use cosim_protocol::BodyWrench;
use proptest::prelude::*;

#[path = "../../../tests/support/file_damage.rs"]
mod file_damage;
use file_damage::{damage, damaged, LARGEST};

/// The lander (generalized-α, five bodies, joints and struts) a few steps
/// in, so every field of its state holds values.
fn lander() -> MultibodySolver {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/lander_legs.toml");
    let scene = cosim_scene::load(&path).unwrap();
    let mut solver = MultibodySolver::new(&scene).unwrap();
    let input = vec![BodyWrench::default(); solver.n_bodies()];
    let mut output = Vec::new();
    for step in 0..3 {
        solver
            .advance(step, step as f64 * 2e-4, 2e-4, &input, &mut output)
            .unwrap();
    }
    solver
}

/// What `bytes` allowed `solver` to do: refuse, or restore and step once.
fn restore_and_step(solver: &mut MultibodySolver, bytes: &[u8]) -> Result<(), String> {
    solver.restore_state(bytes).map_err(|e| e.to_string())?;
    let input = vec![BodyWrench::default(); solver.n_bodies()];
    let mut output = Vec::new();
    let _ = solver.advance(3, 6e-4, 2e-4, &input, &mut output);
    Ok(())
}

/// The largest allocation allowed while reading `len` bytes.
fn bound(len: usize) -> usize {
    2 * len + (1 << 20)
}

#[test]
fn the_sound_state_round_trips() {
    let mut solver = lander();
    let bytes = solver.save_state().unwrap();
    solver.restore_state(&bytes).unwrap();
    assert_eq!(solver.save_state().unwrap(), bytes);
}

#[test]
fn an_unsound_state_is_refused_naming_the_value() {
    let mut solver = lander();
    let good = solver.save_state().unwrap();
    let mut state: ServerState = cosim_protocol::checkpoint::decode_payload(&good).unwrap();
    state.system.x[2][1] = f64::NAN;
    let bytes = cosim_protocol::checkpoint::encode_payload(&state);
    let err = solver.restore_state(&bytes).unwrap_err().to_string();
    assert!(err.contains("x[2]") && err.contains("not finite"), "{err}");
    state.system.x[2][1] = 0.0;
    state.system.p[1] = [0.0; 4];
    let bytes = cosim_protocol::checkpoint::encode_payload(&state);
    let err = solver.restore_state(&bytes).unwrap_err().to_string();
    assert!(
        err.contains("p[1]") && err.contains("unit quaternion"),
        "{err}"
    );
    let mut state: ServerState = cosim_protocol::checkpoint::decode_payload(&good).unwrap();
    state.interval_start[0].velocity.x = f64::NAN;
    let bytes = cosim_protocol::checkpoint::encode_payload(&state);
    let err = solver.restore_state(&bytes).unwrap_err().to_string();
    assert!(err.contains("interval_start[0]"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn a_damaged_state_payload_is_restored_or_refused(d in damage()) {
        let mut solver = lander();
        let good = solver.save_state().unwrap();
        let bytes = damaged(&good, &d, false);
        LARGEST.store(0, Ordering::Relaxed);
        let restored = solver.restore_state(&bytes);
        let largest = LARGEST.load(Ordering::Relaxed);
        prop_assert!(largest <= bound(bytes.len()), "{d:?}: allocated {largest} bytes for {} bytes", bytes.len());
        if restored.is_ok() {
            prop_assert!(restore_and_step(&mut solver, &bytes).is_ok());
        }
    }

    #[test]
    fn a_damaged_multibody_checkpoint_is_restored_or_refused_naming_it(d in damage(), reseal in any::<bool>()) {
        let mut solver = lander();
        let state: ServerState =
            cosim_protocol::checkpoint::decode_payload(&solver.save_state().unwrap()).unwrap();
        let header = CheckpointHeader {
            owner: "multibody".into(),
            step: 3,
            scene_digest: "ab".repeat(32),
        };
        let bytes = damaged(&encode_file(&header, &state), &d, reseal);
        let path = Path::new("run/checkpoints/step-3/multibody.ckpt");
        LARGEST.store(0, Ordering::Relaxed);
        let read = decode_file::<ServerState>(path, &bytes);
        let largest = LARGEST.load(Ordering::Relaxed);
        prop_assert!(largest <= bound(bytes.len()), "{d:?}: allocated {largest} bytes for a {}-byte file", bytes.len());
        match read {
            Err(e) => prop_assert!(e.to_string().contains("run/checkpoints/step-3/multibody.ckpt"), "{d:?}: {e}"),
            Ok((_, state)) => {
                let payload = cosim_protocol::checkpoint::encode_payload(&state);
                let _ = restore_and_step(&mut solver, &payload);
            }
        }
    }
}
