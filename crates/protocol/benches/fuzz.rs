//! A long fuzz run of the wire readers (benchmark-style, not part of the test
//! suite): 1e6 control-plane inputs — random bytes, and valid messages with
//! bytes flipped, truncated or extended — and 1e6 data-plane samples with
//! random headers, lengths, body ids and values (poses, and wrenches with
//! an interface Jacobian). Every input must be decoded
//! or refused; a panic fails the run. Prints the counts.
//!
//! `cargo bench -p cosim-protocol --bench fuzz [-- N]`

use cosim_protocol::wire::check_sample;
use cosim_protocol::*;

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    fn f64(&mut self) -> f64 {
        match self.below(8) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -0.0,
            _ => f64::from_bits(self.next()),
        }
    }
}

fn seeds() -> Vec<Vec<u8>> {
    let d = Diagnostics {
        kinetic_energy: 1.0,
        contacts: 3,
        values: vec![("particles".into(), 600.0)],
        ..Default::default()
    };
    [
        ControlMessage::Hello {
            protocol_version: 1,
            role: Role::Dem,
            run_id: "abc".into(),
            scene_digest: "00ff".into(),
        },
        ControlMessage::Ready {
            protocol_version: 1,
            role: Role::Multibody,
            scene_digest: "00ff".into(),
            solver: "x".into(),
            bed: None,
        },
        ControlMessage::Ready {
            protocol_version: 4,
            role: Role::Dem,
            scene_digest: "00ff".into(),
            solver: "y".into(),
            bed: Some(BedReport {
                particles: 600,
                height: 0.077,
                surface_height: 0.072,
                packing_fraction: 0.4,
                interior_packing_fraction: 0.51,
                impact_zone_packing_fraction: f64::NAN,
                residual_ke_per_particle_j: 1e-9,
                settle_friction: 0.6,
            }),
        },
        ControlMessage::Advance {
            step: 5,
            t: 0.5,
            dt: 1e-4,
        },
        ControlMessage::Done {
            step: 5,
            diagnostics: d,
        },
        ControlMessage::Shutdown,
        ControlMessage::Error {
            reason: "boom".into(),
        },
        ControlMessage::Checkpoint {
            step: 5,
            path: "c/dem.state".into(),
        },
        ControlMessage::CheckpointDone { step: 5 },
        ControlMessage::CheckpointUnsupported {
            reason: "no".into(),
        },
        ControlMessage::Restore {
            step: 5,
            path: "c/dem.state".into(),
        },
        ControlMessage::Restored { step: 5 },
    ]
    .iter()
    .map(ControlMessage::encode)
    .collect()
}

fn main() {
    let n: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    let seeds = seeds();
    let (mut decoded, mut refused) = (0u64, 0u64);
    let mut buf = Vec::new();
    for i in 0..n {
        buf.clear();
        if i % 4 == 0 {
            let len = rng.below(96) as usize;
            buf.extend((0..len).map(|_| rng.next() as u8));
        } else {
            buf.extend_from_slice(&seeds[rng.below(seeds.len() as u64) as usize]);
            match rng.below(3) {
                0 => {
                    for _ in 0..=rng.below(4) {
                        let at = rng.below(buf.len() as u64) as usize;
                        buf[at] ^= 1 << rng.below(8);
                    }
                }
                1 => buf.truncate(rng.below(buf.len() as u64) as usize),
                _ => buf.extend((0..=rng.below(8)).map(|_| rng.next() as u8)),
            }
        }
        match ControlMessage::decode(&buf) {
            Ok(_) => decoded += 1,
            Err(_) => refused += 1,
        }
    }
    println!("control plane: {n} inputs, {decoded} decoded, {refused} refused, no panic");
    let (mut ok, mut bad) = (0u64, 0u64);
    let mut poses = vec![BodyPose::default(); 8];
    for _ in 0..n {
        let len = rng.below(9) as usize;
        for (j, p) in poses.iter_mut().enumerate().take(len) {
            p.body_id = if rng.below(16) == 0 {
                rng.next() as u32
            } else {
                j as u32
            };
            p.position = [rng.f64(), 1.0, 2.0];
            if rng.below(4) != 0 {
                p.position[0] = 0.5;
            }
        }
        let header = StepHeader {
            step: rng.below(4),
            time: 0.0,
            n_bodies: rng.below(9) as u32,
            reserved: 0,
        };
        match check_sample(&header, &poses[..len], rng.below(4), 4) {
            Ok(()) => ok += 1,
            Err(_) => bad += 1,
        }
    }
    println!("data plane: {n} pose samples, {ok} accepted, {bad} refused, no panic");
    // Wrench samples from a seed with an interface Jacobian, one random
    // entry of K or C (or a force) replaced per sample.
    let seed = BodyWrench {
        force: [0.0, 0.0, 120.0],
        peak_force: 150.0,
        stiffness: std::array::from_fn(|r| std::array::from_fn(|c| -1e5 * (r == c) as u8 as f64)),
        damping: std::array::from_fn(|r| std::array::from_fn(|c| -40.0 * (r == c) as u8 as f64)),
        ..Default::default()
    };
    let (mut ok, mut bad) = (0u64, 0u64);
    let mut wrenches = vec![seed; 8];
    for _ in 0..n {
        let len = rng.below(9) as usize;
        for (j, w) in wrenches.iter_mut().enumerate().take(len) {
            *w = seed;
            w.body_id = if rng.below(16) == 0 {
                rng.next() as u32
            } else {
                j as u32
            };
            let (r, c) = (rng.below(6) as usize, rng.below(6) as usize);
            match rng.below(3) {
                0 => w.stiffness[r][c] = rng.f64(),
                1 => w.damping[r][c] = rng.f64(),
                _ => w.force[r % 3] = rng.f64(),
            }
        }
        let header = StepHeader {
            step: rng.below(4),
            time: 0.0,
            n_bodies: rng.below(9) as u32,
            reserved: 0,
        };
        match check_sample(&header, &wrenches[..len], rng.below(4), 4) {
            Ok(()) => ok += 1,
            Err(_) => bad += 1,
        }
    }
    println!(
        "data plane: {n} wrench samples (with Jacobian), {ok} accepted, {bad} refused, no panic"
    );
}
