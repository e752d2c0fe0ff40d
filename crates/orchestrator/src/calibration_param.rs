//! A parameter `cosim calibrate` fits: `--param KEY=LO..HI`, a scene key
//! (any `--set` key or alias) and the closed range it is searched in.
//!
//! The optimiser searches an unbounded coordinate u and the scene gets
//! x = LO + (HI − LO) / (1 + e^(−u)), so every evaluated value lies inside
//! the range (the logistic transform; u = 0 is the middle of the range).

/// One fitted parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationParam {
    /// The scene key, as `--set` takes it.
    pub key: String,
    pub low: f64,
    pub high: f64,
}

/// Why a `--param` is refused; each names the argument.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("--param {text:?}: expected KEY=LO..HI (e.g. restitution=0.3..0.9)")]
    Syntax { text: String },
    #[error("--param {key}: {end} {value:?} is not a finite number")]
    NotANumber {
        key: String,
        end: &'static str,
        value: String,
    },
    #[error("--param {key}: the range {low}..{high} is empty: LO must be below HI")]
    EmptyRange { key: String, low: f64, high: f64 },
    #[error("--param {key}: given twice")]
    Repeated { key: String },
}

impl CalibrationParam {
    /// Parses `KEY=LO..HI`.
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        let syntax = || ParamError::Syntax {
            text: text.to_string(),
        };
        let (key, range) = cosim_scene::overrides::split_assignment(text).map_err(|_| syntax())?;
        let (lo, hi) = range.split_once("..").ok_or_else(syntax)?;
        let number = |end: &'static str, s: &str| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| ParamError::NotANumber {
                    key: key.clone(),
                    end,
                    value: s.trim().to_string(),
                })
        };
        let (low, high) = (number("LO", lo)?, number("HI", hi)?);
        if low >= high {
            return Err(ParamError::EmptyRange { key, low, high });
        }
        Ok(Self { key, low, high })
    }

    /// Parses every `--param`, refusing a key given twice.
    pub fn parse_all(texts: &[String]) -> Result<Vec<Self>, ParamError> {
        let mut params: Vec<Self> = Vec::new();
        for t in texts {
            let p = Self::parse(t)?;
            if params.iter().any(|q| q.key == p.key) {
                return Err(ParamError::Repeated { key: p.key });
            }
            params.push(p);
        }
        Ok(params)
    }

    /// The width of the range.
    pub fn width(&self) -> f64 {
        self.high - self.low
    }

    /// The scene value of search coordinate `u`.
    pub fn value(&self, u: f64) -> f64 {
        self.low + self.width() / (1.0 + (-u).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_and_map_inside() {
        let p = CalibrationParam::parse("interactions[1].friction=0.2..0.8").unwrap();
        assert_eq!(p.key, "interactions[1].friction");
        assert_eq!((p.low, p.high), (0.2, 0.8));
        assert!((p.value(0.0) - 0.5).abs() < 1e-15);
        for u in [-40.0, -3.0, 0.7, 40.0] {
            let x = p.value(u);
            assert!((0.2..=0.8).contains(&x), "{x}");
        }
        assert!(p.value(1.3) > p.value(1.2));
    }

    #[test]
    fn bad_ranges_are_named() {
        assert!(matches!(
            CalibrationParam::parse("restitution=0.9..0.3"),
            Err(ParamError::EmptyRange { .. })
        ));
        assert!(matches!(
            CalibrationParam::parse("restitution=0.5..0.5"),
            Err(ParamError::EmptyRange { .. })
        ));
        let e = CalibrationParam::parse("restitution=a..0.5").unwrap_err();
        assert!(e.to_string().contains("restitution") && e.to_string().contains("LO"));
        assert!(matches!(
            CalibrationParam::parse("restitution=0.5"),
            Err(ParamError::Syntax { .. })
        ));
        let twice = [
            "restitution=0.1..0.2".to_string(),
            "restitution=0.3..0.4".to_string(),
        ];
        assert!(matches!(
            CalibrationParam::parse_all(&twice),
            Err(ParamError::Repeated { .. })
        ));
    }
}
