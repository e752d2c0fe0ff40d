//! What code made a bed: the versions of everything that decides its bytes
//! besides its [`BedSpec`](super::BedSpec).
//!
//! A settled bed is the end of thousands of DEM steps, so its bits follow
//! from the insertion and settling procedure *and* from the arithmetic of
//! every contact law, the neighbour search order and the integrator. Both
//! versions enter the cache key ([`BedSpec::key`](super::BedSpec::key)) and
//! every bed file records them, so a bed made by other code is never reused:
//! it is regenerated and the console says why. The test
//! `bed_bytes_match_the_fingerprint` (crates/dem/tests/bed_fingerprint.rs)
//! fails whenever a change moves a bed's bits and these versions were not
//! bumped in the same commit.

use std::fmt;

/// Version of the insertion and settling procedure, hashed into
/// [`BedSpec::key`](super::BedSpec::key); bump when a change gives
/// different beds.
pub const BED_GENERATOR_VERSION: u32 = 3;

/// Version of the DEM numerics: contact laws, force summation order,
/// neighbour lists and integration (`crate::contact`, `crate::world`,
/// `crate::integrate`, `crate::neighbour`). Bump it in the same commit as
/// any change that moves a bit of a stepped state, even by rounding.
pub const DEM_NUMERICS_VERSION: u32 = 1;

/// The versions a bed was made with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BedFingerprint {
    /// [`BED_GENERATOR_VERSION`] of the build that made it.
    pub generator: u32,
    /// [`DEM_NUMERICS_VERSION`] of the build that made it.
    pub numerics: u32,
}

impl BedFingerprint {
    /// This build's.
    pub const CURRENT: BedFingerprint = BedFingerprint {
        generator: BED_GENERATOR_VERSION,
        numerics: DEM_NUMERICS_VERSION,
    };

    /// Bytes in a file: generator, then numerics version, u32 little endian.
    pub const BYTES: usize = 8;

    /// The fingerprint's bytes, as files record it and the key hashes it.
    pub fn to_bytes(self) -> [u8; Self::BYTES] {
        let mut b = [0; Self::BYTES];
        b[..4].copy_from_slice(&self.generator.to_le_bytes());
        b[4..].copy_from_slice(&self.numerics.to_le_bytes());
        b
    }

    /// The inverse of [`BedFingerprint::to_bytes`].
    pub fn from_bytes(b: [u8; Self::BYTES]) -> Self {
        let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"));
        BedFingerprint {
            generator: word(0),
            numerics: word(4),
        }
    }
}

impl fmt::Display for BedFingerprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "bed generator version {}, DEM numerics version {}",
            self.generator, self.numerics
        )
    }
}
