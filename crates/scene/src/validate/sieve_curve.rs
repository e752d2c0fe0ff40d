//! The checks of a grading curve (`particles.size = { kind = "sieve", ... }`)
//! and the moments of the sphere numbers it gives.
//!
//! The curve is sampled by mass into spheres (`cosim_dem::bed::SieveCurve`
//! documents the sampling): passing is log-linear between sieves, material
//! finer than `cutoff` is left out, the fines between `cutoff` and
//! `scale_fines` are modelled at `scale_fines`.

use super::Checker;
use crate::schema::SizeDistribution;

/// Largest ratio of the largest to the smallest modelled diameter. The
/// neighbour grid's cells are sized by the largest sphere (edge ≥ 2 r_max +
/// skin), so each cell holds about (d_max / d_min)³ of the smallest spheres
/// and the pair search grows with the cube of the ratio: at 5 a cell holds
/// some hundred fines. Use `cutoff` or `scale_fines` to narrow a wider curve.
pub const MAX_SIEVE_SIZE_RATIO: f64 = 5.0;

/// Refuses, by key, a curve the sampler cannot use.
pub(super) fn check_sieve_curve(
    c: &mut Checker,
    sizes: &[f64],
    passing: &[f64],
    cutoff: f64,
    scale_fines: Option<f64>,
) {
    if sizes.len() < 2 {
        c.push(
            "particles.size.sizes",
            format!("needs at least 2 sieves, got {}", sizes.len()),
        );
    }
    if sizes.len() != passing.len() {
        c.push(
            "particles.size.passing",
            format!(
                "needs one value per sieve size ({}), got {}",
                sizes.len(),
                passing.len()
            ),
        );
    }
    for (i, d) in sizes.iter().enumerate() {
        let key = format!("particles.size.sizes[{i}]");
        c.positive(&key, *d);
        if i > 0 && *d <= sizes[i - 1] {
            c.push(
                key,
                format!("sieve sizes must increase, got {d} after {}", sizes[i - 1]),
            );
        }
    }
    for (i, p) in passing.iter().enumerate() {
        let key = format!("particles.size.passing[{i}]");
        if !(0.0..=100.0).contains(p) {
            c.push(&key, format!("must be a percentage in [0, 100], got {p}"));
        }
        if i > 0 && *p < passing[i - 1] {
            c.push(
                key,
                format!(
                    "mass passing must not decrease with sieve size, got {p} after {}",
                    passing[i - 1]
                ),
            );
        }
    }
    if let Some(last) = passing.last() {
        if *last != 100.0 {
            c.push(
                format!("particles.size.passing[{}]", passing.len() - 1),
                format!("the largest sieve must pass 100 %, got {last}"),
            );
        }
    }
    let (Some(&first), Some(&largest)) = (sizes.first(), sizes.last()) else {
        return;
    };
    c.positive("particles.size.cutoff", cutoff);
    if cutoff >= largest {
        c.push(
            "particles.size.cutoff",
            format!("must be below the largest sieve size {largest} m, got {cutoff}"),
        );
    } else if cutoff < first {
        c.push(
            "particles.size.cutoff",
            format!(
                "must be at least the smallest sieve size {first} m (the curve says nothing finer), got {cutoff}"
            ),
        );
    }
    if let Some(s) = scale_fines {
        if !(s > cutoff && s < largest) {
            c.push(
                "particles.size.scale_fines",
                format!(
                    "must lie above cutoff {cutoff} m and below the largest sieve size {largest} m, got {s}"
                ),
            );
        }
    }
    if sizes.len() == passing.len()
        && cutoff < largest
        && passing_at(sizes, passing, cutoff) >= 100.0
    {
        c.push(
            "particles.size.cutoff",
            format!(
                "all the material passes the cutoff {cutoff} m: nothing coarser is left to model"
            ),
        );
    }
    let smallest = scale_fines.map_or(cutoff, |s| s.max(cutoff));
    if smallest > 0.0 && largest / smallest > MAX_SIEVE_SIZE_RATIO {
        c.push(
            if scale_fines.is_some() {
                "particles.size.scale_fines"
            } else {
                "particles.size.cutoff"
            },
            format!(
                "the modelled sizes span {smallest} m to {largest} m, a ratio of {:.2}; the neighbour \
                 grid (cells sized by the largest sphere) allows at most {MAX_SIEVE_SIZE_RATIO}: raise \
                 `cutoff`, or set `scale_fines` to at least {} m",
                largest / smallest,
                largest / MAX_SIEVE_SIZE_RATIO
            ),
        );
    }
}

/// Mass percent passing diameter `d` \[m\], log-linear between sieves.
fn passing_at(sizes: &[f64], passing: &[f64], d: f64) -> f64 {
    if d <= sizes[0] {
        return passing[0];
    }
    for j in 1..sizes.len() {
        if d <= sizes[j] {
            let t = (d / sizes[j - 1]).ln() / (sizes[j] / sizes[j - 1]).ln();
            return passing[j - 1] + t * (passing[j] - passing[j - 1]);
        }
    }
    100.0
}

/// Number mean of dᵏ \[mᵏ\] of the spheres a sieve curve gives: with the
/// modelled mass split into pieces j of mass Mⱼ (uniform in ln d on [a, b],
/// or lumped at s), E\[dᵏ\] = Σ Mⱼ Iⱼ(k) / Σ Mⱼ Iⱼ(0), where Iⱼ(k) is the
/// mean of d^(k−3) over the piece's mass (number ∝ mass / d³). None when
/// `size` is not a valid sieve curve.
pub fn number_mean_diameter_power(size: &SizeDistribution, k: f64) -> Option<f64> {
    let SizeDistribution::Sieve {
        sizes,
        passing,
        cutoff,
        scale_fines,
    } = size
    else {
        return None;
    };
    if sizes.len() != passing.len() || sizes.len() < 2 {
        return None;
    }
    let passing_at = |d: f64| passing_at(sizes, passing, d);
    let mean_over_mass = |a: f64, b: f64, power: f64| -> f64 {
        if power == 0.0 {
            1.0
        } else {
            (b.powf(power) - a.powf(power)) / (power * (b / a).ln())
        }
    };
    let lo = scale_fines.map_or(*cutoff, |s| s.max(*cutoff));
    let fines = passing_at(lo) - passing_at(*cutoff);
    let (mut num, mut den) = (fines * lo.powf(k - 3.0), fines * lo.powi(-3));
    let mut a = lo;
    for &b in sizes.iter().filter(|&&b| b > lo) {
        let mass = passing_at(b) - passing_at(a);
        num += mass * mean_over_mass(a, b, k - 3.0);
        den += mass * mean_over_mass(a, b, -3.0);
        a = b;
    }
    let m = num / den;
    (m.is_finite() && m > 0.0).then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One log-linear stretch from a to b = 2a, all of it modelled: the mass
    /// is uniform in ln d, so the mass density is ∝ 1/d and the number
    /// density ∝ d⁻⁴, and E\[dᵏ\] = ∫ dᵏ⁻⁴ dd / ∫ d⁻⁴ dd over [a, 2a]:
    /// E\[d\] = 9a/7 and E\[d³\] = 24 ln 2 a³ / 7. Weighted by mass instead
    /// they would be a / ln 2 (12 % larger) and 7a³ / (3 ln 2).
    #[test]
    fn the_number_moments_of_one_stretch_have_their_closed_form() {
        let a = 0.002;
        let size = SizeDistribution::Sieve {
            sizes: vec![a, 2.0 * a],
            passing: vec![0.0, 100.0],
            cutoff: a,
            scale_fines: None,
        };
        let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * want;
        let mean = number_mean_diameter_power(&size, 1.0).unwrap();
        assert!(close(mean, 9.0 * a / 7.0), "E[d] = {mean} m");
        let third = number_mean_diameter_power(&size, 3.0).unwrap();
        let want = 24.0 * std::f64::consts::LN_2 * a.powi(3) / 7.0;
        assert!(close(third, want), "E[d³] = {third} m³, want {want}");
    }
}
