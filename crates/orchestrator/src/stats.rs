//! Statistics of an ensemble's runs: the sample mean, the sample standard
//! deviation (n − 1) and the Student-t confidence interval of the mean,
//! mean ± t(1 − α/2, n − 1) · s / √n.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Confidence level of the intervals.
pub const CONFIDENCE: f64 = 0.95;

/// The mean of a sample and how well the sample pins it down.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Number of values.
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator); none for one value.
    pub sd: Option<f64>,
    /// The [`CONFIDENCE`] interval of the mean; none for one value.
    pub interval: Option<Interval>,
}

/// A two-sided confidence interval of a mean.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Interval {
    /// t(1 − α/2, n − 1), the Student-t quantile.
    pub t_quantile: f64,
    /// t · s / √n, in the unit of the values.
    pub half_width: f64,
    pub low: f64,
    pub high: f64,
    /// The half-width as a percentage of |mean|; none for a mean of zero.
    pub percent_of_mean: Option<f64>,
}

impl Estimate {
    /// The estimate of a sample's mean; none for an empty sample or one with
    /// a value that is not finite.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() || !values.iter().all(|v| v.is_finite()) {
            return None;
        }
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Some(Self {
                n,
                mean,
                sd: None,
                interval: None,
            });
        }
        let squares: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        let sd = (squares / (n - 1) as f64).sqrt();
        let t = t_quantile(0.5 + 0.5 * CONFIDENCE, n - 1);
        let half_width = t * sd / (n as f64).sqrt();
        Some(Self {
            n,
            mean,
            sd: Some(sd),
            interval: Some(Interval {
                t_quantile: t,
                half_width,
                low: mean - half_width,
                high: mean + half_width,
                percent_of_mean: (mean != 0.0).then(|| 100.0 * half_width / mean.abs()),
            }),
        })
    }
}

/// The quantile of Student's t distribution with `dof` (≥ 1) degrees of
/// freedom at probability `p` in (0, 1). Accurate to 1e-6 up to the
/// degrees of freedom of the largest ensemble ([`crate::seeds::MAX_SEEDS`]);
/// `statrs` loses digits far beyond (1e-4 at a million).
pub fn t_quantile(p: f64, dof: usize) -> f64 {
    StudentsT::new(0.0, 1.0, dof as f64)
        .expect("one degree of freedom or more")
        .inverse_cdf(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published two-sided 95 % values t(0.975, ν).
    #[test]
    fn t_quantiles_match_published_values() {
        for (dof, t) in [
            (1, 12.706205),
            (2, 4.302653),
            (3, 3.182446),
            (4, 2.776445),
            (9, 2.262157),
            (29, 2.045230),
            (30, 2.042272),
            (60, 2.000298),
            (120, 1.979930),
        ] {
            let got = t_quantile(0.975, dof);
            assert!((got - t).abs() < 2e-6, "t(0.975, {dof}) = {got}, not {t}");
        }
        // The largest ensemble (MAX_SEEDS runs): the Cornish–Fisher series
        // z + (z³ + z)/(4ν) + (5z⁵ + 16z³ + 3z)/(96ν²), z = 1.959964.
        assert!((t_quantile(0.975, crate::seeds::MAX_SEEDS as usize) - 1.960201).abs() < 1e-6);
    }

    /// Three flagship seeds: mean 3292/3, s² = 2373.886667/2, and a 95 %
    /// half-width of 4.302653 · s/√3 = ±7.80 % of the mean.
    #[test]
    fn three_values_give_the_hand_computed_interval() {
        let e = Estimate::of(&[1060.0, 1104.1, 1127.9]).unwrap();
        assert_eq!(e.n, 3);
        assert!((e.mean - 1_097.333_333_333).abs() < 1e-9);
        assert!((e.sd.unwrap() - 34.452_043_965).abs() < 1e-8);
        let i = e.interval.unwrap();
        assert!((i.t_quantile - 4.302_652_730).abs() < 1e-8);
        assert!((i.half_width - 85.583_621_662).abs() < 1e-6);
        assert!((i.low - (e.mean - i.half_width)).abs() < 1e-12);
        assert!((i.high - (e.mean + i.half_width)).abs() < 1e-12);
        assert!((i.percent_of_mean.unwrap() - 7.799_236_482).abs() < 1e-7);
    }

    /// Two values a, b: s = |a − b|/√2 and the half-width t(0.975, 1)·|a − b|/2.
    #[test]
    fn two_values_give_the_widest_interval() {
        let e = Estimate::of(&[10.0, 14.0]).unwrap();
        assert_eq!(e.mean, 12.0);
        assert!((e.sd.unwrap() - 8f64.sqrt()).abs() < 1e-12);
        let i = e.interval.unwrap();
        assert!((i.half_width - 12.706_204_736 * 2.0).abs() < 1e-7);
    }

    #[test]
    fn one_value_has_a_mean_and_no_interval() {
        let e = Estimate::of(&[1060.0]).unwrap();
        assert_eq!((e.n, e.mean, e.sd, e.interval), (1, 1060.0, None, None));
        assert_eq!(Estimate::of(&[]), None);
        assert_eq!(Estimate::of(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn equal_values_have_a_zero_width_interval_and_a_zero_mean_no_percentage() {
        let e = Estimate::of(&[5.0, 5.0, 5.0]).unwrap();
        assert_eq!(e.sd, Some(0.0));
        assert_eq!(e.interval.unwrap().half_width, 0.0);
        let z = Estimate::of(&[-1.0, 1.0]).unwrap();
        assert_eq!(z.interval.unwrap().percent_of_mean, None);
    }
}
