//! The snapshot file: a [`Snapshot`] on disk, framed by [`cosim_framing`].
//!
//! Layout, little endian:
//!
//! | offset | field | type |
//! |---|---|---|
//! | 0 | magic `CSDEMBED` | 8 bytes |
//! | 8 | format version ([`SNAPSHOT_VERSION`]) | u32 |
//! | 12 | time \[s\] | f64 |
//! | 20 | counts: particles, pair records, body slots | 3 × u64 |
//! | 44 | the state ([`Snapshot::state_bytes`] from here on) | records |
//! | end − 12 | [`BedFingerprint`] of the build that wrote it | 2 × u32 |
//! | end − 4 | CRC-32 of every byte before | u32 |
//!
//! Records: per particle id u32, radius, position, velocity, angular
//! velocity, last force, last torque (f64); per pair record id_i, id_j
//! u32, ξ, rolling torque (f64), bonded u8; per body slot particle id u32,
//! key u64, ξ, rolling torque, bonded u8. Contact history is included so
//! restarts are exact. A bed of clumps follows the body slots with a
//! clump count (u64) and per clump: template, first component id (u32),
//! volume-equivalent radius, position, orientation (w, x, y, z), velocity,
//! angular velocity, angular momentum, last force, last torque (f64); its
//! particles are the clumps' components. A bed of spheres has no such
//! section, so its bytes are those of the layout without clumps. The first particle's radius and centre stay at
//! offsets 48 and 56 (the conformance kit reads them there).
//!
//! A file is refused, naming it, when its magic, version or checksum is
//! wrong, when its counts need more or fewer bytes than it holds (checked
//! before anything is allocated), when a bonded flag is neither 0 nor 1, or
//! when another build's fingerprint is recorded.

use super::fingerprint::BedFingerprint;
use super::{BedError, ClumpRecord, ParticleRecord, Snapshot, MAGIC, SNAPSHOT_VERSION};
use crate::contact::ContactHistory;
use crate::world::{BodySlot, PairRecord};
use nalgebra::Vector3;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

type V3 = Vector3<f64>;

/// Bytes of one particle record: id, radius, five vectors.
const PARTICLE_BYTES: usize = 4 + 8 + 5 * 24;
/// Bytes of a contact history: ξ, rolling torque, bonded.
const HISTORY_BYTES: usize = 2 * 24 + 1;
/// Bytes of one pair record: two ids and a history.
const PAIR_BYTES: usize = 2 * 4 + HISTORY_BYTES;
/// Bytes of one body slot: particle id, key and a history.
const SLOT_BYTES: usize = 4 + 8 + HISTORY_BYTES;

/// Why a snapshot file cannot be used.
#[derive(Debug, Error)]
pub enum SnapshotFileError {
    /// It cannot be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Its magic, version or checksum is wrong.
    #[error(transparent)]
    Frame(#[from] cosim_framing::FrameError),
    /// Its counts do not fit its size, or a record is cut.
    #[error("{0}")]
    Layout(String),
    /// Another build made it.
    #[error("it was made by {file}; this build has {ours}")]
    Fingerprint {
        /// What the file records.
        file: BedFingerprint,
        /// This build's.
        ours: BedFingerprint,
    },
}

impl Snapshot {
    /// The state in the file's layout: time, counts and records, without
    /// the frame and the fingerprint. Equal bytes mean bitwise equal beds.
    pub fn state_bytes(&self) -> Vec<u8> {
        let mut b: Vec<u8> = Vec::with_capacity(
            8 + 24
                + self.particles.len() * PARTICLE_BYTES
                + self.pairs.len() * PAIR_BYTES
                + self.body_slots.len() * SLOT_BYTES,
        );
        b.extend_from_slice(&self.time.to_le_bytes());
        for n in [
            self.particles.len(),
            self.pairs.len(),
            self.body_slots.len(),
        ] {
            b.extend_from_slice(&(n as u64).to_le_bytes());
        }
        let v3 = |b: &mut Vec<u8>, v: &V3| {
            for x in v.iter() {
                b.extend_from_slice(&x.to_le_bytes());
            }
        };
        let hist = |b: &mut Vec<u8>, h: &ContactHistory| {
            v3(b, &h.xi);
            v3(b, &h.roll);
            b.push(h.bonded as u8);
        };
        for p in &self.particles {
            b.extend_from_slice(&p.id.to_le_bytes());
            b.extend_from_slice(&p.radius.to_le_bytes());
            v3(&mut b, &p.position);
            v3(&mut b, &p.velocity);
            v3(&mut b, &p.angular_velocity);
            v3(&mut b, &p.force);
            v3(&mut b, &p.torque);
        }
        for r in &self.pairs {
            b.extend_from_slice(&r.id_i.to_le_bytes());
            b.extend_from_slice(&r.id_j.to_le_bytes());
            hist(&mut b, &r.hist);
        }
        for (id, s) in &self.body_slots {
            b.extend_from_slice(&id.to_le_bytes());
            b.extend_from_slice(&s.key.to_le_bytes());
            hist(&mut b, &s.hist);
        }
        if !self.clumps.is_empty() {
            b.extend_from_slice(&(self.clumps.len() as u64).to_le_bytes());
            for c in &self.clumps {
                b.extend_from_slice(&c.template.to_le_bytes());
                b.extend_from_slice(&c.first_id.to_le_bytes());
                b.extend_from_slice(&c.radius.to_le_bytes());
                v3(&mut b, &c.position);
                for x in c.orientation {
                    b.extend_from_slice(&x.to_le_bytes());
                }
                for v in [
                    &c.velocity,
                    &c.angular_velocity,
                    &c.angular_momentum,
                    &c.force,
                    &c.torque,
                ] {
                    v3(&mut b, v);
                }
            }
        }
        b
    }

    /// The whole file: frame around the state and this build's fingerprint.
    pub fn file_bytes(&self) -> Vec<u8> {
        let mut b = cosim_framing::begin(MAGIC, SNAPSHOT_VERSION);
        b.extend_from_slice(&self.state_bytes());
        b.extend_from_slice(&BedFingerprint::CURRENT.to_bytes());
        cosim_framing::seal(&mut b);
        b
    }

    /// Writes the snapshot file.
    pub fn write(&self, path: &Path) -> Result<(), BedError> {
        write_atomically(path, &self.file_bytes()).map_err(|e| file_error(path, e.into()))
    }

    /// Reads a snapshot file of this build's fingerprint.
    pub fn read(path: &Path) -> Result<Self, BedError> {
        let bytes = std::fs::read(path).map_err(|e| file_error(path, e.into()))?;
        Self::from_file_bytes(&bytes).map_err(|e| file_error(path, e))
    }

    /// Decodes a snapshot file's bytes (see the module documentation).
    pub fn from_file_bytes(bytes: &[u8]) -> Result<Self, SnapshotFileError> {
        let body = cosim_framing::open(MAGIC, SNAPSHOT_VERSION, bytes)?;
        let Some(at) = body.len().checked_sub(BedFingerprint::BYTES) else {
            return Err(SnapshotFileError::Layout("no fingerprint".into()));
        };
        let (state, tail) = body.split_at(at);
        let file = BedFingerprint::from_bytes(tail.try_into().expect("fingerprint bytes"));
        if file != BedFingerprint::CURRENT {
            return Err(SnapshotFileError::Fingerprint {
                file,
                ours: BedFingerprint::CURRENT,
            });
        }
        decode_state(state)
    }
}

fn file_error(path: &Path, source: SnapshotFileError) -> BedError {
    BedError::File {
        path: path.to_path_buf(),
        source,
    }
}

/// Decodes [`Snapshot::state_bytes`], checking the counts against the bytes
/// left before allocating for them.
fn decode_state(d: &[u8]) -> Result<Snapshot, SnapshotFileError> {
    let mut c = Cursor { d, p: 0 };
    let time = c.f64()?;
    let counts = [c.u64()?, c.u64()?, c.u64()?];
    let needed = [PARTICLE_BYTES, PAIR_BYTES, SLOT_BYTES]
        .iter()
        .zip(counts)
        .try_fold(0u64, |sum, (&size, n)| {
            n.checked_mul(size as u64)?.checked_add(sum)
        });
    let left = (d.len() - c.p) as u64;
    // What follows the body slots: nothing, or the clump section.
    let clumps = match needed {
        Some(n) if left >= n + 8 => {
            let at = c.p + n as usize;
            let count = u64::from_le_bytes(d[at..at + 8].try_into().expect("8 bytes"));
            count
                .checked_mul(ClumpRecord::BYTES as u64)
                .filter(|&b| count > 0 && b == left - n - 8)
                .map(|_| count as usize)
        }
        _ => None,
    };
    let needed = needed.map(|n| if clumps.is_some() { left } else { n });
    if needed != Some(left) {
        return Err(SnapshotFileError::Layout(format!(
            "its counts ({} particles, {} pair records, {} body slots) need {} bytes of \
             records, it holds {left}",
            counts[0],
            counts[1],
            counts[2],
            needed.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string())
        )));
    }
    let [np, nr, ns] = counts.map(|n| n as usize);
    let mut s = Snapshot {
        time,
        particles: Vec::with_capacity(np),
        pairs: Vec::with_capacity(nr),
        body_slots: Vec::with_capacity(ns),
        clumps: Vec::with_capacity(clumps.unwrap_or(0)),
    };
    for _ in 0..np {
        s.particles.push(ParticleRecord {
            id: c.u32()?,
            radius: c.f64()?,
            position: c.v3()?,
            velocity: c.v3()?,
            angular_velocity: c.v3()?,
            force: c.v3()?,
            torque: c.v3()?,
        });
    }
    for _ in 0..nr {
        s.pairs.push(PairRecord {
            id_i: c.u32()?,
            id_j: c.u32()?,
            hist: c.hist()?,
        });
    }
    for _ in 0..ns {
        let id = c.u32()?;
        let key = c.u64()?;
        s.body_slots.push((
            id,
            BodySlot {
                key,
                hist: c.hist()?,
            },
        ));
    }
    if let Some(count) = clumps {
        c.u64()?;
        for _ in 0..count {
            s.clumps.push(ClumpRecord {
                template: c.u32()?,
                first_id: c.u32()?,
                radius: c.f64()?,
                position: c.v3()?,
                orientation: [c.f64()?, c.f64()?, c.f64()?, c.f64()?],
                velocity: c.v3()?,
                angular_velocity: c.v3()?,
                angular_momentum: c.v3()?,
                force: c.v3()?,
                torque: c.v3()?,
            });
        }
    }
    Ok(s)
}

/// Writes `bytes` to a temporary file with a name unique to this process
/// and call in the same folder, then renames it over `path`, so a
/// concurrent reader (or a second run generating the same bed) never sees a
/// half-written file.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let seq = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let name = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| "snapshot".into());
    let tmp: PathBuf =
        path.with_file_name(format!(".{name}.{}.{seq}.{nanos}.tmp", std::process::id()));
    let res = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

struct Cursor<'a> {
    d: &'a [u8],
    p: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], SnapshotFileError> {
        if self.p + n > self.d.len() {
            return Err(SnapshotFileError::Layout("truncated record".into()));
        }
        let s = &self.d[self.p..self.p + n];
        self.p += n;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, SnapshotFileError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn u64(&mut self) -> Result<u64, SnapshotFileError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64, SnapshotFileError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn v3(&mut self) -> Result<V3, SnapshotFileError> {
        Ok(V3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    fn hist(&mut self) -> Result<ContactHistory, SnapshotFileError> {
        Ok(ContactHistory {
            xi: self.v3()?,
            roll: self.v3()?,
            bonded: match self.take(1)?[0] {
                0 => false,
                1 => true,
                other => {
                    return Err(SnapshotFileError::Layout(format!(
                        "a contact's bonded flag is {other}, not 0 or 1"
                    )))
                }
            },
        })
    }
}
