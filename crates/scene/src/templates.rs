//! The spheres of a clump template (`[[particles.templates]]`), inline or
//! read from a file.

use crate::schema::ParticleTemplate;
use std::path::Path;

impl ParticleTemplate {
    /// The template's spheres `[x, y, z, r]`: the inline list, or the file
    /// (relative paths against `base`) parsed; the error names the file and
    /// line.
    pub fn resolved_spheres(&self, base: &Path) -> Result<Vec<[f64; 4]>, String> {
        let Some(file) = &self.file else {
            return Ok(self.spheres.clone());
        };
        let path = base.join(file);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        parse_spheres(&text).map_err(|(line, why)| format!("{} line {line}: {why}", path.display()))
    }
}

/// Parses lines of `x, y, z, r` (commas or blanks; `#` starts a comment);
/// the error gives the line (from 1) and why.
pub fn parse_spheres(text: &str) -> Result<Vec<[f64; 4]>, (usize, String)> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let fields: Vec<&str> = body
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|f| !f.is_empty())
            .collect();
        if fields.len() != 4 {
            return Err((
                k + 1,
                format!("needs 4 numbers x, y, z, r, got {}", fields.len()),
            ));
        }
        let mut v = [0.0; 4];
        for (x, f) in v.iter_mut().zip(&fields) {
            *x = f
                .parse()
                .map_err(|_| (k + 1, format!("{f:?} is not a number")))?;
        }
        out.push(v);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_files_parse_with_comments_commas_and_blanks() {
        let s = parse_spheres("# dimer\n0, 0, 0, 1\n1 0 0 1 # second\n\n").expect("parses");
        assert_eq!(s, vec![[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]);
        assert_eq!(parse_spheres("0 0 1").unwrap_err().0, 1);
        assert!(parse_spheres("0 0 0 x").unwrap_err().1.contains("\"x\""));
    }
}
