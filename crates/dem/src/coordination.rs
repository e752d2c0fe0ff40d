//! The coordination number of a packing: particle–particle contacts per
//! particle, each contact counted at both of its particles, where two
//! spheres touch when their centres are closer than the sum of their
//! radii. Counted from positions alone, so beds of two codes compare by the
//! same rule.

use crate::neighbour::{sort_by_cell, CellGrid, PairList};
use nalgebra::Vector3;

/// Contacts per particle (2 × touching pairs ÷ particles) of spheres at
/// `pos` \[m\] with radii `radius` \[m\]; 0 for no particle.
pub fn coordination_number(pos: &[Vector3<f64>], radius: &[f64]) -> f64 {
    assert_eq!(pos.len(), radius.len(), "one radius per position");
    if pos.is_empty() {
        return 0.0;
    }
    let r_max = radius.iter().cloned().fold(0.0, f64::max);
    let grid = CellGrid::covering(pos, 2.0 * r_max);
    let (mut order, mut cell_start, mut cell_of) = (Vec::new(), Vec::new(), Vec::new());
    sort_by_cell(&grid, pos, &mut order, &mut cell_start, &mut cell_of);
    let sorted_pos: Vec<_> = order.iter().map(|&i| pos[i as usize]).collect();
    let sorted_radius: Vec<_> = order.iter().map(|&i| radius[i as usize]).collect();
    let mut touching = PairList::default();
    touching.build(&grid, &cell_start, &sorted_pos, &sorted_radius, 0.0);
    2.0 * touching.len() as f64 / pos.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_in_a_row_and_one_apart_have_one_contact_per_particle() {
        let r = 0.01;
        let pos = [0.0, 0.0199, 0.0398, 0.0700].map(|x| Vector3::new(x, 0.0, 0.0));
        // Three overlapping in a row (two contacts), the fourth apart.
        assert_eq!(coordination_number(&pos, &[r; 4]), 1.0);
    }

    #[test]
    fn spheres_apart_have_none() {
        let pos = [Vector3::zeros(), Vector3::new(0.0, 0.0, 0.03)];
        assert_eq!(coordination_number(&pos, &[0.01, 0.01]), 0.0);
        assert_eq!(coordination_number(&[], &[]), 0.0);
    }
}
