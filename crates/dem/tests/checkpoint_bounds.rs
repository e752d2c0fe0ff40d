//! A saved world state whose particle id counter is forged is refused
//! before the id table is allocated for it.
mod common;
use common::*;
use cosim_dem::{ParticleInit, World};

fn world(n: usize) -> World {
    let mut w = World::new(config(1e-5, 9.81), soil(), props(0.5, 0.3, 0.0));
    floor(&mut w, soil(), props(0.5, 0.3, 0.0));
    for i in 0..n {
        let x = 0.05 * i as f64;
        w.add_particle(ParticleInit::at_rest(V3::new(x, 0.0, 0.02), 0.01));
    }
    if n > 0 {
        w.advance(3).unwrap();
    }
    w
}

#[test]
fn a_huge_next_particle_id_is_refused() {
    let saved = world(4).save_state();
    for next_id in [saved.next_id + 1, 1 << 30, u32::MAX] {
        let mut forged = saved.clone();
        forged.next_id = next_id;
        let err = world(4).restore_state(&forged).unwrap_err();
        assert!(err.contains("next particle id"), "{next_id}: {err}");
    }
    world(4).restore_state(&saved).unwrap();
    let mut empty = world(0);
    empty.restore_state(&saved).unwrap();
    empty.advance(1).unwrap();
}
