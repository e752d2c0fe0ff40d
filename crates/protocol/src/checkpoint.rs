//! Checkpoint files: the state a party writes so a killed run can continue.
//!
//! Every file of a checkpoint (one per server, one for the orchestrator) is
//! framed by [`cosim_framing`] and starts with the same header, little
//! endian:
//!
//! | offset | field | type |
//! |---|---|---|
//! | 0 | magic `COSIMCKP` | 8 bytes |
//! | 8 | format version ([`CHECKPOINT_FORMAT_VERSION`]) | u32 |
//! | 12 | protocol version ([`crate::PROTOCOL_VERSION`]) | u32 |
//! | 16 | [`CheckpointHeader`] | bincode |
//!
//! then the owner's payload, bincode 2 in the control plane's configuration
//! (little endian, fixed-width integers), then the CRC-32 of every byte
//! before it (u32). A file written by another format or protocol version is
//! refused naming both versions; a file whose checksum does not match is
//! refused as corrupt; both before its payload is decoded. Files are
//! written atomically: to a temporary file in the same folder, flushed to
//! disk, then renamed over the final name.
//!
//! Lengths inside a file are bounded before anything is allocated:
//! sequences are read element by element from the file's bytes (serde
//! reserves at most 1 MiB ahead), and strings and byte buffers, which
//! bincode allocates whole before reading, may claim in all no more than
//! the bytes being decoded hold, rounded up to a power of two from 1 MiB
//! to [`STRING_BYTES_LIMIT`] (their share of a sound file can be no more).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// First bytes of every checkpoint file.
pub const CHECKPOINT_MAGIC: [u8; 8] = *b"COSIMCKP";

/// Layout version of the checkpoint files (header and every payload: the
/// orchestrator's, the DEM and the multibody server's). Bump it whenever any
/// of them changes. Version 2 added the CRC-32 trailer; version 3 keeps the
/// run's bed report in the orchestrator's state (not in the DEM server's).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 3;

/// Most bytes the strings and byte buffers of one decoded header or payload
/// may hold in all \[bytes\]: bincode allocates each of them whole from its
/// length field before reading it, so this bounds what a forged length can
/// allocate. A checkpoint's strings (owner, scene digest, file names) are a
/// few kB; sequences of numbers do not count (they are read element by
/// element).
pub const STRING_BYTES_LIMIT: usize = 64 << 20;

/// Encoding of headers and payloads: the control plane's, with
/// [`STRING_BYTES_LIMIT`] in place of its message size limit (a DEM state
/// holds every particle).
const FILE_CONFIG: FileConfig<STRING_BYTES_LIMIT> = file_config();

/// The files' encoding with strings and byte buffers limited to `N` bytes.
type FileConfig<const N: usize> = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Fixint,
    bincode::config::Limit<N>,
>;

const fn file_config<const N: usize>() -> FileConfig<N> {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<N>()
}

/// Decodes a `T` from the front of `bytes`, its strings and byte buffers
/// limited to what `bytes` can hold (the least power of two from 1 MiB up
/// that is at least `bytes.len()`, at most [`STRING_BYTES_LIMIT`]), so a
/// forged length allocates no more than some twice the file's size.
fn decode_bounded<T: DeserializeOwned>(bytes: &[u8]) -> Result<(T, usize), String> {
    macro_rules! within {
        ($($limit:expr),*) => {
            $(
                if bytes.len() <= $limit {
                    return bincode::serde::decode_from_slice(bytes, file_config::<{ $limit }>())
                        .map_err(|e| decode_detail(e, $limit));
                }
            )*
        };
    }
    within!(1 << 20, 2 << 20, 4 << 20, 8 << 20, 16 << 20, 32 << 20);
    bincode::serde::decode_from_slice(bytes, FILE_CONFIG)
        .map_err(|e| decode_detail(e, STRING_BYTES_LIMIT))
}

/// What a checkpoint file says about itself, after the versions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckpointHeader {
    /// Who wrote it: `"orchestrator"`, `"dem"` or `"multibody"`.
    pub owner: String,
    /// Coupling steps completed when it was written; a restored party goes
    /// on with step `step`.
    pub step: u64,
    /// Digest of the resolved scene of the run.
    pub scene_digest: String,
}

/// A checkpoint file that cannot be used. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write checkpoint {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a cosim checkpoint (no COSIMCKP magic)")]
    NotACheckpoint { path: PathBuf },
    #[error(
        "checkpoint {path} has format version {file}, this cosim reads format version {ours} only"
    )]
    FormatVersion { path: PathBuf, file: u32, ours: u32 },
    #[error("checkpoint {path} was written under protocol version {file}, this cosim speaks protocol version {ours} only")]
    ProtocolVersion { path: PathBuf, file: u32, ours: u32 },
    #[error("checkpoint {path} belongs to the {file}, expected the {expected}")]
    Owner {
        path: PathBuf,
        file: String,
        expected: String,
    },
    #[error("checkpoint {path} is of step {file}, expected step {expected}")]
    Step {
        path: PathBuf,
        file: u64,
        expected: u64,
    },
    #[error("checkpoint {path} is of scene digest {file}, this run's scene has digest {ours}")]
    Digest {
        path: PathBuf,
        file: String,
        ours: String,
    },
    #[error("checkpoint {path} is corrupt: it records CRC-32 {stored:08x}, its bytes give {computed:08x} (a flipped bit, a truncated or an overwritten file)")]
    Checksum {
        path: PathBuf,
        stored: u32,
        computed: u32,
    },
    #[error("checkpoint {path} is malformed: {detail}")]
    Malformed { path: PathBuf, detail: String },
}

/// The bytes of a checkpoint file: header, then `payload`, then the
/// checksum.
pub fn encode_file<T: Serialize>(header: &CheckpointHeader, payload: &T) -> Vec<u8> {
    let mut out = cosim_framing::begin(&CHECKPOINT_MAGIC, CHECKPOINT_FORMAT_VERSION);
    out.extend_from_slice(&crate::PROTOCOL_VERSION.to_le_bytes());
    bincode::serde::encode_into_std_write(header, &mut out, FILE_CONFIG)
        .expect("a header always encodes into a Vec");
    bincode::serde::encode_into_std_write(payload, &mut out, FILE_CONFIG)
        .expect("a payload always encodes into a Vec");
    cosim_framing::seal(&mut out);
    out
}

/// Checks a checkpoint file's frame (magic, versions, checksum) and
/// decodes its header; returns the header and the bytes of the payload.
fn open_file<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<(CheckpointHeader, &'a [u8]), CheckpointError> {
    use cosim_framing::FrameError;
    let path = || path.to_path_buf();
    cosim_framing::check_kind(&CHECKPOINT_MAGIC, CHECKPOINT_FORMAT_VERSION, bytes).map_err(
        |e| match e {
            FrameError::Version { file, ours } => CheckpointError::FormatVersion {
                path: path(),
                file,
                ours,
            },
            _ => CheckpointError::NotACheckpoint { path: path() },
        },
    )?;
    let Some(word) = bytes.get(12..16) else {
        return Err(CheckpointError::NotACheckpoint { path: path() });
    };
    let protocol = u32::from_le_bytes(word.try_into().expect("4 bytes"));
    if protocol != crate::PROTOCOL_VERSION {
        return Err(CheckpointError::ProtocolVersion {
            path: path(),
            file: protocol,
            ours: crate::PROTOCOL_VERSION,
        });
    }
    let body = cosim_framing::verify(bytes).map_err(|e| match e {
        FrameError::Checksum { stored, computed } => CheckpointError::Checksum {
            path: path(),
            stored,
            computed,
        },
        other => CheckpointError::Malformed {
            path: path(),
            detail: other.to_string(),
        },
    })?;
    let after_protocol = body.get(4..).ok_or_else(|| CheckpointError::Malformed {
        path: path(),
        detail: "no header".into(),
    })?;
    let (header, used): (CheckpointHeader, usize) =
        decode_bounded(after_protocol).map_err(|detail| CheckpointError::Malformed {
            path: path(),
            detail,
        })?;
    Ok((header, &after_protocol[used..]))
}

/// Decodes a checkpoint file's bytes (`path` only names it in errors):
/// magic, versions, checksum, header, then the whole rest as `T`.
pub fn decode_file<T: DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
) -> Result<(CheckpointHeader, T), CheckpointError> {
    let (header, rest) = open_file(path, bytes)?;
    let payload = decode_payload(rest).map_err(|detail| CheckpointError::Malformed {
        path: path.to_path_buf(),
        detail,
    })?;
    Ok((header, payload))
}

/// Checks a checkpoint file without decoding its payload: readable, of
/// this format and protocol version, checksum sound, header decodable.
/// Cheap next to [`read_file`]: what a resume checks of every file of a
/// checkpoint before choosing it.
pub fn verify_file(path: &Path) -> Result<CheckpointHeader, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    open_file(path, &bytes).map(|(header, _)| header)
}

/// A solver's state as bytes, in the files' encoding (for
/// [`crate::server::Solver::save_state`]).
pub fn encode_payload<T: Serialize>(value: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(value, FILE_CONFIG).expect("a payload always encodes into a Vec")
}

/// What a decoding error means for a file.
fn decode_detail(e: bincode::error::DecodeError, limit: usize) -> String {
    use bincode::error::DecodeError;
    match e {
        DecodeError::LimitExceeded => format!(
            "a string length asks for more than the {} MiB its strings may hold",
            limit >> 20
        ),
        DecodeError::UnexpectedEnd { additional } => {
            format!("it ends {additional} bytes before what its lengths announce")
        }
        other => other.to_string(),
    }
}

/// The inverse of [`encode_payload`]; trailing bytes are refused.
pub fn decode_payload<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let (value, used): (T, usize) = decode_bounded(bytes)?;
    if used != bytes.len() {
        return Err(format!("{} trailing bytes", bytes.len() - used));
    }
    Ok(value)
}

/// Reads and decodes a checkpoint file.
pub fn read_file<T: DeserializeOwned>(
    path: &Path,
) -> Result<(CheckpointHeader, T), CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode_file(path, &bytes)
}

/// Writes a checkpoint file atomically; returns its size \[bytes\].
pub fn write_file<T: Serialize>(
    path: &Path,
    header: &CheckpointHeader,
    payload: &T,
) -> Result<u64, CheckpointError> {
    let bytes = encode_file(header, payload);
    write_atomically(path, &bytes).map_err(|source| CheckpointError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(bytes.len() as u64)
}

/// Suffix of the temporary file a checkpoint file is written to first.
pub const TEMPORARY_SUFFIX: &str = ".tmp";

/// Writes `bytes` to `path.tmp`, flushes it to disk, renames it to `path`
/// and flushes the folder, so `path` holds either its old content or all of
/// `bytes`, whenever the process is killed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(TEMPORARY_SUFFIX);
    let tmp = PathBuf::from(tmp);
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

impl CheckpointHeader {
    /// Refuses a header of another owner, step or scene.
    pub fn expect(
        &self,
        path: &Path,
        owner: &str,
        step: Option<u64>,
        scene_digest: &str,
    ) -> Result<(), CheckpointError> {
        let path = || path.to_path_buf();
        if self.owner != owner {
            return Err(CheckpointError::Owner {
                path: path(),
                file: self.owner.clone(),
                expected: owner.to_string(),
            });
        }
        if let Some(expected) = step.filter(|s| *s != self.step) {
            return Err(CheckpointError::Step {
                path: path(),
                file: self.step,
                expected,
            });
        }
        if self.scene_digest != scene_digest {
            return Err(CheckpointError::Digest {
                path: path(),
                file: self.scene_digest.clone(),
                ours: scene_digest.to_string(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> CheckpointHeader {
        CheckpointHeader {
            owner: "dem".into(),
            step: 12,
            scene_digest: "abcd".into(),
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cosim-ckpt-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_file_round_trips_and_leaves_no_temporary_file() {
        let path = temp("round-trip.state");
        let payload = (vec![1.5f64, -0.0, f64::MIN_POSITIVE], "x".to_string());
        let size = write_file(&path, &header(), &payload).unwrap();
        assert_eq!(size, std::fs::metadata(&path).unwrap().len());
        let (h, back): (CheckpointHeader, (Vec<f64>, String)) = read_file(&path).unwrap();
        assert_eq!(h, header());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.0), bits(&payload.0));
        assert_eq!(back.1, payload.1);
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(TEMPORARY_SUFFIX);
        assert!(!PathBuf::from(tmp).exists());
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn another_format_version_is_refused_naming_both_versions() {
        let mut bytes = encode_file(&header(), &7u64);
        bytes[8..12].copy_from_slice(&(CHECKPOINT_FORMAT_VERSION + 6).to_le_bytes());
        let err = decode_file::<u64>(Path::new("x/dem.state"), &bytes).unwrap_err();
        assert!(matches!(
            err,
            CheckpointError::FormatVersion { file, ours, .. }
                if file == CHECKPOINT_FORMAT_VERSION + 6 && ours == CHECKPOINT_FORMAT_VERSION
        ));
        assert_eq!(
            err.to_string(),
            format!(
                "checkpoint x/dem.state has format version {}, this cosim reads format version {} only",
                CHECKPOINT_FORMAT_VERSION + 6,
                CHECKPOINT_FORMAT_VERSION
            )
        );
    }

    #[test]
    fn another_protocol_version_is_refused_naming_both_versions() {
        let mut bytes = encode_file(&header(), &7u64);
        bytes[12..16].copy_from_slice(&(crate::PROTOCOL_VERSION + 3).to_le_bytes());
        let err = decode_file::<u64>(Path::new("x/dem.state"), &bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "checkpoint x/dem.state was written under protocol version {}, this cosim speaks protocol version {} only",
                crate::PROTOCOL_VERSION + 3,
                crate::PROTOCOL_VERSION
            )
        );
    }

    #[test]
    fn versions_are_checked_before_the_payload_is_decoded() {
        // A future format may change the payload entirely: its version must
        // still be reported, not a decoding error.
        let mut bytes = encode_file(&header(), &7u64);
        bytes[8..12].copy_from_slice(&(CHECKPOINT_FORMAT_VERSION + 1).to_le_bytes());
        bytes.truncate(17);
        assert!(matches!(
            decode_file::<u64>(Path::new("f"), &bytes),
            Err(CheckpointError::FormatVersion { .. })
        ));
    }

    #[test]
    fn foreign_truncated_and_padded_files_are_refused() {
        let bytes = encode_file(&header(), &7u64);
        assert!(matches!(
            decode_file::<u64>(Path::new("f"), b"not a checkpoint at all"),
            Err(CheckpointError::NotACheckpoint { .. })
        ));
        assert!(matches!(
            decode_file::<u64>(Path::new("f"), &bytes[..bytes.len() - 1]),
            Err(CheckpointError::Checksum { .. })
        ));
        let mut padded = bytes.clone();
        padded.push(0);
        assert!(matches!(
            decode_file::<u64>(Path::new("f"), &padded),
            Err(CheckpointError::Checksum { .. })
        ));
        assert!(matches!(
            decode_file::<u64>(Path::new("f"), &bytes[..14]),
            Err(CheckpointError::NotACheckpoint { .. })
        ));
    }

    type Payload = (Vec<f64>, String);

    fn payload() -> Payload {
        (vec![1.5, -0.0, 2.25], "snapshots/dem_000001.vtp".into())
    }

    #[test]
    fn every_single_bit_flip_is_refused_naming_the_file() {
        // Positions in the magic, the versions, the header, the payload and
        // the checksum: every bit of the file.
        let good = encode_file(&header(), &payload());
        let path = Path::new("run/checkpoints/step-000000000012/dem.state");
        assert!(decode_file::<Payload>(path, &good).is_ok());
        for bit in 0..good.len() * 8 {
            let mut bad = good.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            let err = decode_file::<Payload>(path, &bad)
                .err()
                .unwrap_or_else(|| panic!("bit {bit} of byte {} accepted", bit / 8));
            assert!(
                err.to_string().contains(&path.display().to_string()),
                "{err}"
            );
            if bit / 8 >= 16 {
                assert!(
                    matches!(err, CheckpointError::Checksum { .. }),
                    "bit {bit}: {err}"
                );
            }
        }
    }

    #[test]
    fn a_flipped_bit_on_disk_is_refused_by_read_and_verify() {
        let path = temp("flipped.state");
        write_file(&path, &header(), &payload()).unwrap();
        assert_eq!(verify_file(&path).unwrap(), header());
        let mut bytes = std::fs::read(&path).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let err = read_file::<Payload>(&path).unwrap_err();
        assert!(matches!(err, CheckpointError::Checksum { .. }), "{err}");
        assert!(err.to_string().contains("corrupt"), "{err}");
        assert!(matches!(
            verify_file(&path),
            Err(CheckpointError::Checksum { .. })
        ));
        std::fs::remove_file(&path).unwrap();
    }

    /// `file` with the u64 at `at` set to `len` and the checksum made to
    /// match: a length no bit flip explains (a forged or buggy file).
    fn with_length(file: &[u8], at: usize, len: u64) -> Vec<u8> {
        let mut bytes = file[..file.len() - 4].to_vec();
        bytes[at..at + 8].copy_from_slice(&len.to_le_bytes());
        cosim_framing::seal(&mut bytes);
        bytes
    }

    #[test]
    fn huge_length_fields_are_refused_without_allocating() {
        let good = encode_file(&header(), &payload());
        let owner_len = 16;
        let digest_len = 16 + 8 + header().owner.len() + 8;
        let payload_at = 16 + encode_payload(&header()).len();
        let string_len = payload_at + 8 + 3 * 8;
        let path = Path::new("x/multibody.state");
        for at in [owner_len, digest_len, payload_at, string_len] {
            for len in [u64::MAX, 1 << 62, 1 << 40, STRING_BYTES_LIMIT as u64 + 1] {
                let bad = with_length(&good, at, len);
                let err = decode_file::<Payload>(path, &bad).unwrap_err();
                assert!(
                    matches!(err, CheckpointError::Malformed { .. })
                        && err.to_string().contains("x/multibody.state"),
                    "length {len} at {at}: {err}"
                );
            }
        }
        let bytes = encode_payload(&vec![7u8; 16]);
        for len in [u64::MAX, 1 << 40] {
            let mut bad = bytes.clone();
            bad[..8].copy_from_slice(&len.to_le_bytes());
            assert!(decode_payload::<Vec<u8>>(&bad).is_err());
            assert!(decode_payload::<String>(&bad).is_err());
        }
    }

    #[test]
    fn header_of_another_owner_step_or_scene_is_refused() {
        let h = header();
        let p = Path::new("f");
        assert!(h.expect(p, "dem", Some(12), "abcd").is_ok());
        assert!(h.expect(p, "dem", None, "abcd").is_ok());
        assert!(matches!(
            h.expect(p, "multibody", Some(12), "abcd"),
            Err(CheckpointError::Owner { .. })
        ));
        assert!(matches!(
            h.expect(p, "dem", Some(13), "abcd"),
            Err(CheckpointError::Step {
                file: 12,
                expected: 13,
                ..
            })
        ));
        let e = h
            .expect(p, "dem", Some(12), "ffff")
            .unwrap_err()
            .to_string();
        assert!(e.contains("abcd") && e.contains("ffff"), "{e}");
    }
}
