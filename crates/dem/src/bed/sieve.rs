//! Sphere sizes from a grading (sieve) curve: mass percent passing at each
//! sieve, sampled into a number of spheres.
//!
//! **The curve.** Sieve openings d₀ < … < dₙ₋₁ \[m\] (an opening is the
//! diameter of the largest sphere that passes) with mass percent passing
//! P₀ ≤ … ≤ Pₙ₋₁ = 100. Between sieves the passing is linear in ln d
//! (log-linear interpolation, as grading curves are drawn), so on segment
//! k = [a, b] the mass is spread uniformly in ln d.
//!
//! **What is modelled.** Material finer than the stated `cutoff` c is not
//! modelled (its mass fraction P(c) is reported). With `scale_fines` s, the
//! material between c and s is modelled as spheres of diameter s (the same
//! mass in fewer, larger spheres: coarse-graining of the fines), so the
//! smallest modelled sphere is max(c, s). The modelled mass is renormalised
//! to 100 %.
//!
//! **Mass to number.** A bed has a number of particles, so the mass
//! distribution is converted to a number distribution: a sphere of diameter
//! d has mass ρ π d³ / 6, so the number density is the mass density over d³.
//! On segment k with mass Mₖ (uniform in ln d) the number weight is
//!
//! Nₖ ∝ Mₖ / ln(b/a) · ∫ₐᵇ d⁻³ dd/d = Mₖ / ln(b/a) · (a⁻³ − b⁻³) / 3,
//!
//! and the lumped fines (mass M_s at diameter s) weigh M_s / s³. A sphere is
//! drawn by picking a piece with probability ∝ its number weight, then, on a
//! segment, by inverting its number CDF G(d) = (a⁻³ − d⁻³) / (a⁻³ − b⁻³):
//!
//! d = (a⁻³ − u (a⁻³ − b⁻³))^(−1/3), u uniform in [0, 1).
//!
//! Drawing d from the mass CDF itself would be number weighting: it puts far
//! too much mass in the coarse sizes (a sieve passing 50 % of the mass holds
//! most of the particles).

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// A grading curve and what of it is modelled (see the module
/// documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SieveCurve {
    /// Sieve openings (sphere diameters) \[m\], increasing.
    pub sizes: Vec<f64>,
    /// Mass percent passing each sieve, non-decreasing, the last 100.
    pub passing: Vec<f64>,
    /// Diameter below which material is not modelled \[m\].
    pub cutoff: f64,
    /// Diameter to which the modelled fines (cutoff to this) are scaled up
    /// \[m\]; None: every size is modelled at its own diameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_fines: Option<f64>,
}

/// One piece of the modelled mass distribution.
#[derive(Clone, Copy, Debug)]
enum Piece {
    /// Mass spread uniformly in ln d over [a, b] \[m\].
    Segment { a: f64, b: f64 },
    /// Mass at one diameter \[m\] (the scaled-up fines).
    Lumped { d: f64 },
}

impl Piece {
    /// Number weight per unit mass (up to the constant 6 / (ρ π)) \[m⁻³\].
    fn number_per_mass(self) -> f64 {
        match self {
            Piece::Segment { a, b } => (a.powi(-3) - b.powi(-3)) / (3.0 * (b / a).ln()),
            Piece::Lumped { d } => d.powi(-3),
        }
    }

    fn sample(self, u: f64) -> f64 {
        match self {
            Piece::Segment { a, b } => {
                let (ia, ib) = (a.powi(-3), b.powi(-3));
                (ia - u * (ia - ib)).powf(-1.0 / 3.0)
            }
            Piece::Lumped { d } => d,
        }
    }
}

impl SieveCurve {
    /// Mass percent passing diameter `d` \[m\] on the target curve,
    /// log-linear between sieves (the curve says nothing below its first
    /// sieve: that sieve's value is returned there).
    pub fn target_passing(&self, d: f64) -> f64 {
        let (s, p) = (&self.sizes, &self.passing);
        if d <= s[0] {
            return p[0];
        }
        for k in 1..s.len() {
            if d <= s[k] {
                let t = (d / s[k - 1]).ln() / (s[k] / s[k - 1]).ln();
                return p[k - 1] + t * (p[k] - p[k - 1]);
            }
        }
        100.0
    }

    /// Mass percent of the material finer than the cutoff (not modelled).
    pub fn unmodelled_percent(&self) -> f64 {
        self.target_passing(self.cutoff)
    }

    /// Smallest modelled diameter \[m\].
    pub fn min_diameter(&self) -> f64 {
        self.scale_fines.map_or(self.cutoff, |s| s.max(self.cutoff))
    }

    /// Largest diameter \[m\].
    pub fn max_diameter(&self) -> f64 {
        *self.sizes.last().expect("validated: sieve sizes not empty")
    }

    /// The modelled mass distribution as pieces with their masses (percent
    /// of the whole curve).
    fn pieces(&self) -> Vec<(Piece, f64)> {
        let lo = self.min_diameter();
        let mut out = Vec::new();
        let fines = self.target_passing(lo) - self.unmodelled_percent();
        if fines > 0.0 {
            out.push((Piece::Lumped { d: lo }, fines));
        }
        let mut a = lo;
        for &b in self.sizes.iter().filter(|&&b| b > lo) {
            let mass = self.target_passing(b) - self.target_passing(a);
            if mass > 0.0 {
                out.push((Piece::Segment { a, b }, mass));
            }
            a = b;
        }
        out
    }

    /// Draws one sphere diameter \[m\], number-weighted (see the module
    /// documentation).
    pub fn sample_diameter(&self, rng: &mut Rng) -> f64 {
        let pieces = self.pieces();
        let weights: Vec<f64> = pieces
            .iter()
            .map(|(p, m)| m * p.number_per_mass())
            .collect();
        let total: f64 = weights.iter().sum();
        let mut u = rng.uniform() * total;
        let v = rng.uniform();
        for ((piece, _), w) in pieces.iter().zip(&weights) {
            if u < *w {
                return piece.sample(v);
            }
            u -= w;
        }
        pieces
            .last()
            .expect("validated: mass above the cutoff")
            .0
            .sample(v)
    }

    /// Mass percent passing each sieve that the modelled material should
    /// give: the target curve less the unmodelled fines, with the scaled-up
    /// fines at `scale_fines`, renormalised to 100 %.
    pub fn modelled_target(&self) -> Vec<f64> {
        let cut = self.unmodelled_percent();
        let lo = self.min_diameter();
        self.sizes
            .iter()
            .map(|&d| {
                if d < lo {
                    0.0
                } else {
                    100.0 * (self.target_passing(d) - cut) / (100.0 - cut)
                }
            })
            .collect()
    }

    /// Mass percent of spheres with these diameters \[m\] passing each
    /// sieve (diameter ≤ opening, with a relative tolerance of 1e-9 so a
    /// sphere the size of a sieve passes it).
    pub fn realised_passing(&self, diameters: &[f64]) -> Vec<f64> {
        let total: f64 = diameters.iter().map(|d| d.powi(3)).sum();
        self.sizes
            .iter()
            .map(|&s| {
                let finer: f64 = diameters
                    .iter()
                    .filter(|&&d| d <= s * (1.0 + 1e-9))
                    .fold(0.0, |sum, d| sum + d.powi(3));
                100.0 * finer / total
            })
            .collect()
    }

    /// A CSV of the grading, one row a sieve: the target curve, the
    /// modelled target and what these sphere diameters \[m\] realise.
    pub fn grading_csv(&self, diameters: &[f64]) -> String {
        let mut text = String::from(
            "sieve_m,target_passing_percent,modelled_target_percent,realised_passing_percent\n",
        );
        let modelled = self.modelled_target();
        let realised = self.realised_passing(diameters);
        for (k, &s) in self.sizes.iter().enumerate() {
            text += &format!("{s},{},{},{}\n", self.passing[k], modelled[k], realised[k]);
        }
        text
    }

    /// Largest |realised − modelled target| over the sieves, in percentage
    /// points of mass passing.
    pub fn max_deviation(&self, diameters: &[f64]) -> f64 {
        self.modelled_target()
            .iter()
            .zip(self.realised_passing(diameters))
            .map(|(t, r)| (t - r).abs())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_sieves() -> SieveCurve {
        SieveCurve {
            sizes: vec![0.002, 0.004],
            passing: vec![0.0, 100.0],
            cutoff: 0.002,
            scale_fines: None,
        }
    }

    /// The mass fraction finer than the log-midpoint of a two-sieve curve
    /// is 50 % (the mass is uniform in ln d). The count finer than it is
    /// binomial with p = ∫ d⁻³ over the lower half / over the whole; a
    /// number-weighted sampler (drawing d from the mass CDF) gives p = 0.5
    /// and a mass fraction near 27 %, far outside these bounds.
    #[test]
    fn two_sieve_curve_is_sampled_by_mass() {
        let curve = two_sieves();
        let n = 20_000;
        let mut rng = Rng::new(11);
        let d: Vec<f64> = (0..n).map(|_| curve.sample_diameter(&mut rng)).collect();
        assert!(d.iter().all(|&x| (0.002..=0.004).contains(&x)));
        let mid = (0.002f64 * 0.004).sqrt();
        let (ia, im, ib) = (0.002f64.powi(-3), mid.powi(-3), 0.004f64.powi(-3));
        let p = (ia - im) / (ia - ib);
        let below = d.iter().filter(|&&x| x <= mid).count() as f64;
        let sigma = (p * (1.0 - p) / n as f64).sqrt();
        assert!(
            (below / n as f64 - p).abs() < 4.0 * sigma,
            "number fraction below the midpoint {} against {p} ± {sigma}",
            below / n as f64
        );
        // Mass fraction finer than the midpoint: a ratio of sums, its
        // standard error from the delta method on the same sample.
        let m: Vec<f64> = d.iter().map(|x| x.powi(3)).collect();
        let mean_m = m.iter().sum::<f64>() / n as f64;
        let f = d
            .iter()
            .zip(&m)
            .filter(|(x, _)| **x <= mid)
            .map(|(_, mi)| mi)
            .sum::<f64>()
            / (mean_m * n as f64);
        let var = d
            .iter()
            .zip(&m)
            .map(|(x, mi)| {
                let ind = if *x <= mid { 1.0 } else { 0.0 };
                (mi * (ind - f)).powi(2)
            })
            .sum::<f64>()
            / (n as f64 * mean_m * mean_m);
        let sigma_f = (var / n as f64).sqrt();
        assert!(
            (f - 0.5).abs() < 4.0 * sigma_f,
            "mass fraction below the midpoint {f} against 0.5 ± {sigma_f}"
        );
    }

    #[test]
    fn cutoff_and_scaled_fines_give_the_modelled_target() {
        let curve = SieveCurve {
            sizes: vec![0.001, 0.002, 0.004, 0.008],
            passing: vec![10.0, 30.0, 60.0, 100.0],
            cutoff: 0.001,
            scale_fines: Some(0.002),
        };
        assert_eq!(curve.unmodelled_percent(), 10.0);
        let target = curve.modelled_target();
        assert_eq!(target[0], 0.0);
        assert!((target[1] - 100.0 * 20.0 / 90.0).abs() < 1e-12);
        let mut rng = Rng::new(3);
        let d: Vec<f64> = (0..20_000)
            .map(|_| curve.sample_diameter(&mut rng))
            .collect();
        assert!(d.iter().all(|&x| x >= 0.002));
        assert!(curve.max_deviation(&d) < 2.0, "{}", curve.grading_csv(&d));
    }
}
