//! Unpacking an `.fmu` (a zip archive) into a private folder that is removed
//! when the adapter exits (and, when the adapter is killed, by the process
//! that started it: [`crate::SCRATCH_DIR_ENV`]).

use std::path::{Path, PathBuf};

use crate::error::LoadError;
use crate::model_description::{FmiVersion, ModelDescription};

/// The platform folder of `binaries/` (FMI 2.0, section 2.1: 64-bit Linux).
pub const PLATFORM: &str = "linux64";

/// The platform folder of `binaries/` for an FMU of `version`: FMI 3.0's
/// (section 2.5.1.1) names the architecture, then the operating system.
fn platform(version: FmiVersion) -> String {
    match version {
        FmiVersion::V2 => PLATFORM.to_string(),
        FmiVersion::V3 => format!("{}-linux", std::env::consts::ARCH),
    }
}

/// An FMU unpacked into a temporary folder.
pub struct Unpacked {
    pub description: ModelDescription,
    /// The shared library `binaries/<platform>/<modelIdentifier>.so`.
    pub library: PathBuf,
    /// `resources/` as a `file://` URI (it need not exist; FMI 2.0).
    pub resource_uri: String,
    /// `resources/` as a path with a trailing `/` (FMI 3.0).
    pub resource_path: String,
    /// The folder; removed on drop (after the library is unloaded, since
    /// the owner drops its instance first).
    pub folder: tempfile::TempDir,
}

/// Unpacks the FMU at `fmu` into a new folder under `parent`.
pub fn unpack(fmu: &Path, parent: &Path) -> Result<Unpacked, LoadError> {
    let file = std::fs::File::open(fmu).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => LoadError::NotFound {
            path: fmu.to_path_buf(),
        },
        _ => LoadError::Read {
            path: fmu.to_path_buf(),
            source,
        },
    })?;
    let mut zip = zip::ZipArchive::new(file).map_err(|source| LoadError::NotZip {
        path: fmu.to_path_buf(),
        source,
    })?;
    let folder = tempfile::Builder::new()
        .prefix("fmu-")
        .tempdir_in(parent)
        .map_err(|source| LoadError::TempDir {
            path: fmu.to_path_buf(),
            parent: parent.to_path_buf(),
            source,
        })?;
    // `extract` refuses entries that would leave the folder.
    zip.extract(folder.path())
        .map_err(|source| LoadError::Unpack {
            path: fmu.to_path_buf(),
            into: folder.path().to_path_buf(),
            source,
        })?;
    let xml =
        std::fs::read_to_string(folder.path().join("modelDescription.xml")).map_err(|e| match e
            .kind()
        {
            std::io::ErrorKind::NotFound => LoadError::NoModelDescription {
                path: fmu.to_path_buf(),
            },
            _ => LoadError::Read {
                path: fmu.to_path_buf(),
                source: e,
            },
        })?;
    let description = ModelDescription::parse(&xml).map_err(|source| LoadError::Description {
        path: fmu.to_path_buf(),
        source,
    })?;
    let relative = format!(
        "binaries/{}/{}.so",
        platform(description.version),
        description.model_identifier
    );
    let library = folder.path().join(&relative);
    if !library.is_file() {
        return Err(LoadError::NoBinary {
            path: fmu.to_path_buf(),
            expected: relative,
        });
    }
    let resources = folder.path().join("resources");
    let mut resource_path = resources.display().to_string();
    resource_path.push('/');
    Ok(Unpacked {
        description,
        library,
        resource_uri: file_uri(&resources),
        resource_path,
        folder,
    })
}

/// `path` as a `file://` URI (RFC 8089), bytes outside the unreserved set
/// and `/` percent-encoded.
fn file_uri(path: &Path) -> String {
    use std::os::unix::ffi::OsStrExt;
    let mut uri = String::from("file://");
    for &b in path.as_os_str().as_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uri_is_percent_encoded() {
        assert_eq!(file_uri(Path::new("/tmp/a b/res")), "file:///tmp/a%20b/res");
    }

    #[test]
    fn a_missing_file_and_a_non_zip_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.fmu");
        let e = unpack(&missing, dir.path()).err().unwrap().to_string();
        assert!(
            e.starts_with(&format!("FMU {}: no such file", missing.display())),
            "{e}"
        );
        let text = dir.path().join("text.fmu");
        std::fs::write(&text, "not a zip").unwrap();
        let e = unpack(&text, dir.path()).err().unwrap().to_string();
        assert!(e.contains("not a zip archive"), "{e}");
        // Nothing unpacked is left behind.
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1);
    }
}
