//! Static-body culling: per particle, the static bodies it may touch
//! before the next rebuild.

use super::World;
use crate::body::BodyMotion;
use rayon::prelude::*;

impl World {
    /// Marks, per particle, the static bodies it may touch before the next
    /// rebuild: those within one skin (plus the cohesive gap) now, or with
    /// which it holds contact history. Other static bodies are skipped in
    /// pass 2 (a particle moves less than skin/2 between rebuilds).
    pub(super) fn update_body_culling(&mut self) {
        let n = self.particles.len();
        let mut cullable = 0u64;
        for (b, body) in self.bodies.iter().enumerate().take(64) {
            if matches!(body.motion, BodyMotion::Static) {
                cullable |= 1u64 << b;
            }
        }
        self.body_cullable = cullable;
        self.body_near.clear();
        self.body_near.resize(n, 0);
        if cullable == 0 {
            return;
        }
        let ps = &self.particles;
        let bodies = &self.bodies;
        let gaps = &self.body_gaps;
        let skin = self.skin;
        self.body_near
            .par_iter_mut()
            .with_min_len(256)
            .enumerate()
            .for_each(|(i, m)| {
                let (x, r) = (ps.pos[i], ps.radius[i]);
                let mut mask = 0u64;
                for s in ps.body_slots[i].iter().filter(|s| s.key != u64::MAX) {
                    let b = (s.key >> 32) as usize;
                    if b < 64 {
                        mask |= 1u64 << b;
                    }
                }
                for (b, body) in bodies.iter().enumerate().take(64) {
                    if (cullable >> b) & 1 == 0 || (mask >> b) & 1 != 0 {
                        continue;
                    }
                    let st = &body.state;
                    let rel = x - st.pose.position;
                    let margin = gaps[b] + skin;
                    if rel.norm() > body.surface.bounding_radius() + r + margin {
                        continue;
                    }
                    let local = st.pose.orientation.inverse_transform_vector(&rel);
                    let mut hit = false;
                    body.surface
                        .sphere_contacts(&local, r, margin, &mut |_| hit = true);
                    if hit {
                        mask |= 1u64 << b;
                    }
                }
                *m = mask;
            });
    }
}
