//! Reading STL triangle soups, binary or ASCII.
//!
//! Binary layout (little-endian): an 80-byte header, a `u32` triangle count
//! n, then n records of 50 bytes (normal as 3 × `f32`, three vertices as
//! 3 × `f32` each, a `u16` attribute). A file whose length is exactly
//! 84 + 50 n is read as binary, even when its header happens to start with
//! `solid`. Otherwise a file that starts with `solid` and is plain text is
//! read as ASCII:
//!
//! ```text
//! solid name
//!   facet normal nx ny nz
//!     outer loop
//!       vertex x y z   (three times)
//!     endloop
//!   endfacet
//! endsolid name
//! ```
//!
//! Several `solid … endsolid` blocks may follow one another. Stored facet
//! normals are ignored: the mesh derives its normals from the vertex order.
//! Units are whatever the file used; scale them when building the mesh.

use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// Size of the binary header plus the triangle count \[bytes\].
const BINARY_PREAMBLE: u64 = 84;
/// Size of one binary triangle record \[bytes\].
const BINARY_RECORD: u64 = 50;

/// Why an STL file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StlError {
    /// The file could not be read at all.
    #[error("cannot read STL file {path}: {source}")]
    Io {
        /// File that was being read.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A binary file ends before the data its header announces.
    #[error("truncated binary STL file {path}: needs {needed} bytes, has {actual}")]
    Truncated {
        /// File that was being read.
        path: PathBuf,
        /// Bytes the header (or the header itself) requires.
        needed: u64,
        /// Bytes present.
        actual: u64,
    },
    /// A binary file is longer than its triangle count allows.
    #[error(
        "bad triangle count in binary STL file {path}: header declares {declared} \
         triangles ({expected} bytes) but the file has {actual} bytes"
    )]
    BadCount {
        /// File that was being read.
        path: PathBuf,
        /// Triangle count in the header.
        declared: u32,
        /// File length that count implies.
        expected: u64,
        /// Actual file length.
        actual: u64,
    },
    /// An ASCII file does not follow the STL grammar.
    #[error("malformed ASCII STL file {path}, line {line}: {message}")]
    Parse {
        /// File that was being read.
        path: PathBuf,
        /// 1-based line number of the offending token (or the last line).
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error(
        "non-finite vertex in STL file {path}: triangle {triangle}, vertex {vertex}: {value:?}"
    )]
    NonFinite {
        /// File that was being read.
        path: PathBuf,
        /// 0-based triangle index.
        triangle: usize,
        /// 0-based vertex index within the triangle.
        vertex: usize,
        /// The offending coordinates.
        value: [f64; 3],
    },
    /// The file holds no triangle.
    #[error("STL file {path} contains no triangles")]
    Empty {
        /// File that was being read.
        path: PathBuf,
    },
    /// An STL file could not be written.
    #[error("cannot write STL file {path}: {source}")]
    Write {
        /// File that was being written.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
}

/// Reads the triangles of an STL file, detecting binary or ASCII.
pub fn read_stl(path: impl AsRef<Path>) -> Result<Vec<[Vector3<f64>; 3]>, StlError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| StlError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_stl(&bytes, path)
}

/// Writes `triangles` \[file units\] as a binary STL file (coordinates
/// rounded to `f32`, facet normals from the vertex order).
pub fn write_stl(path: impl AsRef<Path>, triangles: &[[Vector3<f64>; 3]]) -> Result<(), StlError> {
    let path = path.as_ref();
    let mut bytes =
        Vec::with_capacity(BINARY_PREAMBLE as usize + BINARY_RECORD as usize * triangles.len());
    let mut header = [b' '; 80];
    header[..20].copy_from_slice(b"binary STL by cosim ");
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
    for [a, b, c] in triangles {
        let normal = (b - a)
            .cross(&(c - a))
            .try_normalize(0.0)
            .unwrap_or_default();
        for v in [&normal, a, b, c] {
            for x in v.iter() {
                bytes.extend_from_slice(&(*x as f32).to_le_bytes());
            }
        }
        bytes.extend_from_slice(&[0u8; 2]);
    }
    std::fs::write(path, bytes).map_err(|source| StlError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses STL bytes; `path` only labels errors.
pub(crate) fn parse_stl(bytes: &[u8], path: &Path) -> Result<Vec<[Vector3<f64>; 3]>, StlError> {
    let len = bytes.len() as u64;
    let declared = (len >= BINARY_PREAMBLE)
        .then(|| u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]));
    let binary_fits =
        declared.is_some_and(|n| BINARY_PREAMBLE + BINARY_RECORD * u64::from(n) == len);
    let triangles = if binary_fits {
        parse_binary(bytes)
    } else if let Some(text) = ascii_text(bytes) {
        parse_ascii(text, path)?
    } else {
        return Err(match declared {
            None => StlError::Truncated {
                path: path.to_path_buf(),
                needed: BINARY_PREAMBLE,
                actual: len,
            },
            Some(n) => {
                let expected = BINARY_PREAMBLE + BINARY_RECORD * u64::from(n);
                if len < expected {
                    StlError::Truncated {
                        path: path.to_path_buf(),
                        needed: expected,
                        actual: len,
                    }
                } else {
                    StlError::BadCount {
                        path: path.to_path_buf(),
                        declared: n,
                        expected,
                        actual: len,
                    }
                }
            }
        });
    };
    if triangles.is_empty() {
        return Err(StlError::Empty {
            path: path.to_path_buf(),
        });
    }
    for (t, tri) in triangles.iter().enumerate() {
        for (v, p) in tri.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(StlError::NonFinite {
                    path: path.to_path_buf(),
                    triangle: t,
                    vertex: v,
                    value: [p.x, p.y, p.z],
                });
            }
        }
    }
    Ok(triangles)
}

/// The file as text if it is UTF-8 without NUL bytes and starts with `solid`.
fn ascii_text(bytes: &[u8]) -> Option<&str> {
    let text = std::str::from_utf8(bytes).ok()?;
    (!text.contains('\0') && text.trim_start().starts_with("solid")).then_some(text)
}

fn parse_binary(bytes: &[u8]) -> Vec<[Vector3<f64>; 3]> {
    let read = |at: usize| {
        let v = |k: usize| {
            let o = at + 4 * k;
            f64::from(f32::from_le_bytes([
                bytes[o],
                bytes[o + 1],
                bytes[o + 2],
                bytes[o + 3],
            ]))
        };
        Vector3::new(v(0), v(1), v(2))
    };
    let body = &bytes[BINARY_PREAMBLE as usize..];
    (0..body.len() / BINARY_RECORD as usize)
        .map(|t| {
            let at = BINARY_PREAMBLE as usize + t * BINARY_RECORD as usize;
            [read(at + 12), read(at + 24), read(at + 36)]
        })
        .collect()
}

/// Whitespace-separated tokens with their 1-based line numbers.
struct Tokens<'a> {
    inner: std::iter::Peekable<Box<dyn Iterator<Item = (usize, &'a str)> + 'a>>,
    last_line: usize,
    path: &'a Path,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, path: &'a Path) -> Self {
        let it: Box<dyn Iterator<Item = (usize, &'a str)> + 'a> = Box::new(
            text.lines()
                .enumerate()
                .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t))),
        );
        Self {
            inner: it.peekable(),
            last_line: 1,
            path,
        }
    }

    fn error(&self, line: usize, message: String) -> StlError {
        StlError::Parse {
            path: self.path.to_path_buf(),
            line,
            message,
        }
    }

    fn next(&mut self, what: &str) -> Result<(usize, &'a str), StlError> {
        match self.inner.next() {
            Some((line, tok)) => {
                self.last_line = line;
                Ok((line, tok))
            }
            None => Err(self.error(
                self.last_line,
                format!("unexpected end of file, expected {what}"),
            )),
        }
    }

    fn keyword(&mut self, word: &str) -> Result<(), StlError> {
        let (line, tok) = self.next(&format!("'{word}'"))?;
        if tok.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            Err(self.error(line, format!("expected '{word}', found '{tok}'")))
        }
    }

    fn number(&mut self) -> Result<f64, StlError> {
        let (line, tok) = self.next("a number")?;
        tok.parse()
            .map_err(|_| self.error(line, format!("expected a number, found '{tok}'")))
    }

    fn vector(&mut self) -> Result<Vector3<f64>, StlError> {
        Ok(Vector3::new(self.number()?, self.number()?, self.number()?))
    }

    /// Drops the remaining tokens of `line` (a solid's free-form name).
    fn skip_line(&mut self, line: usize) {
        while self.inner.peek().is_some_and(|&(l, _)| l == line) {
            self.inner.next();
        }
    }
}

fn parse_ascii(text: &str, path: &Path) -> Result<Vec<[Vector3<f64>; 3]>, StlError> {
    let mut tokens = Tokens::new(text, path);
    let mut triangles = Vec::new();
    while let Some(&(line, _)) = tokens.inner.peek() {
        tokens.keyword("solid")?;
        tokens.skip_line(line);
        loop {
            let (line, tok) = tokens.next("'facet' or 'endsolid'")?;
            if tok.eq_ignore_ascii_case("endsolid") {
                tokens.skip_line(line);
                break;
            }
            if !tok.eq_ignore_ascii_case("facet") {
                return Err(tokens.error(
                    line,
                    format!("expected 'facet' or 'endsolid', found '{tok}'"),
                ));
            }
            tokens.keyword("normal")?;
            tokens.vector()?;
            tokens.keyword("outer")?;
            tokens.keyword("loop")?;
            let mut tri = [Vector3::zeros(); 3];
            for v in &mut tri {
                tokens.keyword("vertex")?;
                *v = tokens.vector()?;
            }
            tokens.keyword("endloop")?;
            tokens.keyword("endfacet")?;
            triangles.push(tri);
        }
    }
    Ok(triangles)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A fresh directory for this test process.
    pub fn temp_dir(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("cosim-dem-geometry-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Binary STL bytes for `tris`, with a header that starts with "solid"
    /// to exercise the length-based detection.
    pub fn binary_stl(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = Vec::new();
        let mut header = [b' '; 80];
        header[..12].copy_from_slice(b"solid binary");
        b.extend_from_slice(&header);
        b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend_from_slice(&[0u8; 12]);
            for v in t {
                for x in v {
                    b.extend_from_slice(&x.to_le_bytes());
                }
            }
            b.extend_from_slice(&[0u8; 2]);
        }
        b
    }

    const TWO_TRIANGLES: [[[f32; 3]; 3]; 2] = [
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
        [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]],
    ];

    const ASCII: &str = "solid square made by hand\n\
        facet normal 0 0 1\n  outer loop\n    vertex 0 0 0\n    vertex 1 0 0\n    vertex 1 1 0\n  endloop\nendfacet\n\
        facet normal 0 0 1\n  outer loop\n    vertex 0 0 0\n    vertex 1.0e0 1 0\n    vertex 0 1 0.5\n  endloop\nendfacet\n\
        endsolid square made by hand\n";

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn expect_two(t: &[[Vector3<f64>; 3]]) {
        assert_eq!(t.len(), 2);
        for (got, want) in t.iter().zip(TWO_TRIANGLES.iter()) {
            for (g, w) in got.iter().zip(want.iter()) {
                let w = Vector3::new(f64::from(w[0]), f64::from(w[1]), f64::from(w[2]));
                assert_eq!(*g, w);
            }
        }
    }

    #[test]
    fn reads_binary_and_ascii() {
        let dir = temp_dir("stl-read");
        let bin = write(&dir, "square.stl", &binary_stl(&TWO_TRIANGLES));
        expect_two(&read_stl(&bin).unwrap());
        let asc = write(&dir, "square_ascii.stl", ASCII.as_bytes());
        expect_two(&read_stl(&asc).unwrap());
    }

    #[test]
    fn written_binary_reads_back() {
        let dir = temp_dir("stl-write");
        let tris: Vec<[Vector3<f64>; 3]> = TWO_TRIANGLES
            .iter()
            .map(|t| t.map(|v| Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))))
            .collect();
        let p = dir.join("written.stl");
        write_stl(&p, &tris).unwrap();
        assert_eq!(std::fs::read(&p).unwrap().len(), 84 + 2 * 50);
        expect_two(&read_stl(&p).unwrap());
        let missing = dir.join("no_such_dir").join("x.stl");
        let err = write_stl(&missing, &tris).unwrap_err();
        assert!(matches!(err, StlError::Write { .. }), "{err}");
        assert!(err.to_string().contains("x.stl"), "{err}");
    }

    #[test]
    fn truncated_binary_is_named() {
        let dir = temp_dir("stl-trunc");
        let mut b = binary_stl(&TWO_TRIANGLES);
        b.truncate(b.len() - 7);
        let p = write(&dir, "cut.stl", &b);
        match read_stl(&p) {
            Err(StlError::Truncated {
                path,
                needed,
                actual,
            }) => {
                assert_eq!(path, p);
                assert_eq!((needed, actual), (184, 177));
            }
            other => panic!("expected Truncated, got {other:?}"),
        }
        let p = write(&dir, "tiny.stl", &[1, 2, 3]);
        assert!(matches!(
            read_stl(&p),
            Err(StlError::Truncated {
                needed: 84,
                actual: 3,
                ..
            })
        ));
        let msg = read_stl(&p).unwrap_err().to_string();
        assert!(
            msg.contains("tiny.stl") && msg.contains("truncated"),
            "{msg}"
        );
    }

    #[test]
    fn bad_count_is_named() {
        let dir = temp_dir("stl-count");
        let mut b = binary_stl(&TWO_TRIANGLES);
        b[80..84].copy_from_slice(&1u32.to_le_bytes());
        let p = write(&dir, "count.stl", &b);
        match read_stl(&p) {
            Err(StlError::BadCount {
                declared,
                expected,
                actual,
                ..
            }) => assert_eq!((declared, expected, actual), (1, 134, 184)),
            other => panic!("expected BadCount, got {other:?}"),
        }
    }

    #[test]
    fn non_finite_vertex_is_named() {
        let dir = temp_dir("stl-nan");
        let mut tris = TWO_TRIANGLES;
        tris[1][2][1] = f32::INFINITY;
        let p = write(&dir, "inf.stl", &binary_stl(&tris));
        assert!(matches!(
            read_stl(&p),
            Err(StlError::NonFinite {
                triangle: 1,
                vertex: 2,
                ..
            })
        ));
        let asc = ASCII.replacen("vertex 1 0 0", "vertex nan 0 0", 1);
        let p = write(&dir, "nan_ascii.stl", asc.as_bytes());
        assert!(matches!(
            read_stl(&p),
            Err(StlError::NonFinite {
                triangle: 0,
                vertex: 1,
                ..
            })
        ));
    }

    #[test]
    fn ascii_syntax_errors_name_the_line() {
        let dir = temp_dir("stl-syntax");
        let bad = ASCII.replacen("outer loop", "outer lop", 1);
        let p = write(&dir, "typo.stl", bad.as_bytes());
        match read_stl(&p) {
            Err(StlError::Parse {
                path,
                line,
                message,
            }) => {
                assert_eq!(path, p);
                assert_eq!(line, 3);
                assert!(
                    message.contains("'loop'") && message.contains("'lop'"),
                    "{message}"
                );
            }
            other => panic!("expected Parse, got {other:?}"),
        }
        let cut = &ASCII[..ASCII.find("endsolid").unwrap()];
        let p = write(&dir, "noend.stl", cut.as_bytes());
        assert!(matches!(read_stl(&p), Err(StlError::Parse { .. })));
        let p = write(
            &dir,
            "number.stl",
            ASCII
                .replacen("vertex 0 1 0.5", "vertex 0 x 0.5", 1)
                .as_bytes(),
        );
        assert!(matches!(
            read_stl(&p),
            Err(StlError::Parse { line: 13, .. })
        ));
    }

    #[test]
    fn empty_and_missing_files() {
        let dir = temp_dir("stl-empty");
        let p = write(&dir, "empty.stl", b"solid nothing\nendsolid nothing\n");
        assert!(matches!(read_stl(&p), Err(StlError::Empty { .. })));
        let p = write(&dir, "empty_bin.stl", &binary_stl(&[]));
        assert!(matches!(read_stl(&p), Err(StlError::Empty { .. })));
        let missing = dir.join("does_not_exist.stl");
        match read_stl(&missing) {
            Err(e @ StlError::Io { .. }) => assert!(e.to_string().contains("does_not_exist.stl")),
            other => panic!("expected Io, got {other:?}"),
        }
    }
}
