//! The frame of every file cosim writes and later reads back (checkpoint
//! files, cached particle beds), written once for all of them.
//!
//! Layout, little endian:
//!
//! | offset | field | type |
//! |---|---|---|
//! | 0 | magic, naming the kind of file | 8 bytes |
//! | 8 | format version of that kind | u32 |
//! | 12 | body, the kind's own layout | n bytes |
//! | 12 + n | CRC-32 (IEEE) of bytes 0 .. 12 + n | u32 |
//!
//! A reader checks the magic, then the version (so a file of another
//! version is reported as such, whatever its layout), then the checksum,
//! and only then decodes the body: a flipped bit, a truncated or a padded
//! file is refused before any length in it is believed.
//!
//! Why CRC-32 ([`crc32fast`]): the threat is accidental corruption (a bad
//! disk sector, a bit flip in memory or transit, a torn or truncated
//! write), not an adversary. CRC-32 detects *every* single-bit flip, every
//! two-bit flip in files up to 2³² bits (512 MiB) and every burst of up to
//! 32 bits, and misses random damage with probability 2⁻³²; a cryptographic
//! hash would add nothing for this purpose. `crc32fast` computes it with
//! SIMD carry-less multiplication at several GB/s, so checking a bed of a
//! few MB costs milliseconds; it is small, dependency-free and
//! long-maintained (it is what `flate2` and `png` use), and it was already
//! in the build.

#![forbid(unsafe_code)]

/// Bytes of the frame around a body: magic, version and checksum.
pub const FRAME_BYTES: usize = 8 + 4 + 4;

/// Offset of the body in a framed file.
pub const BODY_OFFSET: usize = 12;

/// Why a file's frame is refused. Carries no path: the caller names the
/// file in its own error.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The file does not start with the expected magic.
    #[error("it does not start with the magic {}", String::from_utf8_lossy(.magic))]
    Foreign {
        /// The magic expected.
        magic: [u8; 8],
    },
    /// The file is of another format version.
    #[error("it has format version {file}, this build reads format version {ours} only")]
    Version {
        /// Version the file records.
        file: u32,
        /// Version this build reads.
        ours: u32,
    },
    /// The file is too short to hold its frame.
    #[error("it is truncated: {len} bytes cannot hold magic, version and checksum")]
    Truncated {
        /// The file's length \[bytes\].
        len: usize,
    },
    /// The bytes do not give the checksum the file records.
    #[error(
        "it is corrupt: it records CRC-32 {stored:08x}, its bytes give {computed:08x} \
         (a flipped bit, a truncated or an overwritten file)"
    )]
    Checksum {
        /// CRC-32 stored in the file.
        stored: u32,
        /// CRC-32 of the file's bytes before it.
        computed: u32,
    },
}

/// The start of a framed file: magic and version. Append the body, then
/// [`seal`] it.
pub fn begin(magic: &[u8; 8], version: u32) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(magic);
    out.extend_from_slice(&version.to_le_bytes());
    out
}

/// Appends the CRC-32 of every byte of `file` so far, completing its frame.
pub fn seal(file: &mut Vec<u8>) {
    let crc = crc32fast::hash(file);
    file.extend_from_slice(&crc.to_le_bytes());
}

/// Checks that `file` starts with `magic` and records format `version`
/// (the checksum is not looked at: see [`verify`]).
pub fn check_kind(magic: &[u8; 8], version: u32, file: &[u8]) -> Result<(), FrameError> {
    if file.len() < magic.len() || file[..magic.len()] != magic[..] {
        return Err(FrameError::Foreign { magic: *magic });
    }
    let Some(word) = file.get(8..BODY_OFFSET) else {
        return Err(FrameError::Truncated { len: file.len() });
    };
    let file_version = u32::from_le_bytes(word.try_into().expect("4 bytes"));
    if file_version != version {
        return Err(FrameError::Version {
            file: file_version,
            ours: version,
        });
    }
    Ok(())
}

/// Checks the trailing CRC-32 of `file` and returns its body (the bytes
/// between the version and the checksum).
pub fn verify(file: &[u8]) -> Result<&[u8], FrameError> {
    if file.len() < FRAME_BYTES {
        return Err(FrameError::Truncated { len: file.len() });
    }
    let (covered, trailer) = file.split_at(file.len() - 4);
    let stored = u32::from_le_bytes(trailer.try_into().expect("4 bytes"));
    let computed = crc32fast::hash(covered);
    if stored != computed {
        return Err(FrameError::Checksum { stored, computed });
    }
    Ok(&covered[BODY_OFFSET..])
}

/// [`check_kind`], then [`verify`]: the body of a sound file of this kind.
pub fn open<'a>(magic: &[u8; 8], version: u32, file: &'a [u8]) -> Result<&'a [u8], FrameError> {
    check_kind(magic, version, file)?;
    verify(file)
}

/// A framed file of `magic`, `version` and `body`, in one call.
pub fn frame(magic: &[u8; 8], version: u32, body: &[u8]) -> Vec<u8> {
    let mut out = begin(magic, version);
    out.extend_from_slice(body);
    seal(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAGIC: &[u8; 8] = b"TESTFILE";

    #[test]
    fn a_framed_body_comes_back() {
        let file = frame(MAGIC, 3, b"payload");
        assert_eq!(file.len(), FRAME_BYTES + 7);
        assert_eq!(open(MAGIC, 3, &file), Ok(&b"payload"[..]));
        assert_eq!(open(MAGIC, 3, &frame(MAGIC, 3, b"")), Ok(&b""[..]));
    }

    #[test]
    fn every_single_bit_flip_is_refused() {
        let file = frame(MAGIC, 3, b"some body bytes");
        for bit in 0..file.len() * 8 {
            let mut bad = file.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(open(MAGIC, 3, &bad).is_err(), "bit {bit} accepted");
        }
    }

    #[test]
    fn the_version_is_reported_before_the_checksum() {
        let mut file = frame(MAGIC, 3, b"body");
        file[8..12].copy_from_slice(&4u32.to_le_bytes());
        assert_eq!(
            open(MAGIC, 3, &file),
            Err(FrameError::Version { file: 4, ours: 3 })
        );
    }

    #[test]
    fn foreign_truncated_and_padded_files_are_refused() {
        let file = frame(MAGIC, 3, b"body");
        assert!(matches!(
            open(b"OTHERKND", 3, &file),
            Err(FrameError::Foreign { .. })
        ));
        assert!(matches!(
            open(MAGIC, 3, &file[..10]),
            Err(FrameError::Truncated { len: 10 })
        ));
        assert!(matches!(
            open(MAGIC, 3, &file[..file.len() - 1]),
            Err(FrameError::Checksum { .. })
        ));
        let mut padded = file.clone();
        padded.push(0);
        assert!(matches!(
            open(MAGIC, 3, &padded),
            Err(FrameError::Checksum { .. })
        ));
    }
}
