//! ParaView PolyData (`.vtp`, ASCII) particle and body snapshots and the
//! `.pvd` time-series index.
//!
//! Particles, point data: `id` (Int32), `radius` \[m\], `velocity` [m/s],
//! `angular_velocity` [rad/s], `force` \[N\] (Float64).
//! Bodies ([`write_bodies_vtp`]): each body's display triangles in the
//! world; cell data `body` (Int32, the engine's body index), `velocity` of
//! its reference point [m/s] and its instantaneous contact `force` \[N\].

use crate::body::BodyId;
use crate::world::{Particles, World};
use std::fmt::Write as _;
use std::path::Path;

/// Writes `bytes` as the whole of `path`: into a hidden temporary file in the
/// same folder, renamed over `path` once complete, so a full disk leaves the
/// file (and the `.pvd` index rewritten at every snapshot) whole or absent,
/// never cut. Not fsynced: frames are large and this guards against a
/// failed write, not a power cut.
fn replace_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes the particles of `w` to `path` as an ASCII `.vtp` file.
pub fn write_vtp(w: &World, path: &Path) -> std::io::Result<()> {
    write_particles_vtp(&w.particles, path)
}

/// Writes `ps` to `path` as an ASCII `.vtp` file (the particles of a world
/// stepped by several ranks, gathered in the order of one process, give
/// the file of one process).
pub fn write_particles_vtp(ps: &Particles, path: &Path) -> std::io::Result<()> {
    let n = ps.len();
    let mut s = String::with_capacity(200 * n + 1024);
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">");
    s.push_str(
        "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n",
    );
    for p in &ps.pos {
        let _ = writeln!(s, "{:e} {:e} {:e}", p.x, p.y, p.z);
    }
    s.push_str("</DataArray>\n</Points>\n<Verts>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = writeln!(s, "{i}");
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = writeln!(s, "{}", i + 1);
    }
    s.push_str("</DataArray>\n</Verts>\n<PointData Scalars=\"radius\" Vectors=\"velocity\">\n");
    s.push_str("<DataArray type=\"Int32\" Name=\"id\" format=\"ascii\">\n");
    for id in &ps.id {
        let _ = writeln!(s, "{id}");
    }
    s.push_str("</DataArray>\n<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">\n");
    for r in &ps.radius {
        let _ = writeln!(s, "{r:e}");
    }
    s.push_str("</DataArray>\n");
    for (name, arr) in [
        ("velocity", &ps.vel),
        ("angular_velocity", &ps.omega),
        ("force", &ps.force),
    ] {
        let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">");
        for v in arr.iter() {
            let _ = writeln!(s, "{:e} {:e} {:e}", v.x, v.y, v.z);
        }
        s.push_str("</DataArray>\n");
    }
    s.push_str("</PointData>\n</Piece>\n</PolyData>\n</VTKFile>\n");
    replace_whole(path, s.as_bytes())
}

/// Writes a `.pvd` index of `(time [s], file name relative to the index)`.
pub fn write_pvd(path: &Path, entries: &[(f64, String)]) -> std::io::Result<()> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (t, f) in entries {
        let _ = writeln!(s, "<DataSet timestep=\"{t:e}\" part=\"0\" file=\"{f}\"/>");
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    replace_whole(path, s.as_bytes())
}

/// Writes the surfaces of the bodies of `w` (those with display triangles:
/// not the container) at their current poses to `path` as ASCII `.vtp`.
pub fn write_bodies_vtp(w: &World, path: &Path) -> std::io::Result<()> {
    let mut tris = Vec::new();
    let mut cells: Vec<(usize, usize)> = Vec::new();
    for b in 0..w.body_count() {
        let body = w.body(BodyId(b));
        let before = tris.len();
        body.surface.display_triangles(&mut tris);
        let pose = &body.state.pose;
        for t in &mut tris[before..] {
            for p in t.iter_mut() {
                *p = pose.position + pose.orientation * *p;
            }
        }
        cells.push((b, tris.len() - before));
    }
    let n = tris.len();
    let mut s = String::with_capacity(160 * n + 1024);
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{n}\">", 3 * n);
    s.push_str(
        "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n",
    );
    for p in tris.iter().flatten() {
        let _ = writeln!(s, "{:e} {:e} {:e}", p.x, p.y, p.z);
    }
    s.push_str("</DataArray>\n</Points>\n<Polys>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = writeln!(s, "{} {} {}", 3 * i, 3 * i + 1, 3 * i + 2);
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = writeln!(s, "{}", 3 * (i + 1));
    }
    s.push_str("</DataArray>\n</Polys>\n<CellData Scalars=\"body\" Vectors=\"velocity\">\n");
    s.push_str("<DataArray type=\"Int32\" Name=\"body\" format=\"ascii\">\n");
    for &(b, k) in &cells {
        for _ in 0..k {
            let _ = writeln!(s, "{b}");
        }
    }
    s.push_str("</DataArray>\n");
    for name in ["velocity", "force"] {
        let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">");
        for &(b, k) in &cells {
            let v = if name == "velocity" {
                w.body(BodyId(b)).state.linear_velocity
            } else {
                w.body_instant_wrench(BodyId(b)).0
            };
            for _ in 0..k {
                let _ = writeln!(s, "{:e} {:e} {:e}", v.x, v.y, v.z);
            }
        }
        s.push_str("</DataArray>\n");
    }
    s.push_str("</CellData>\n</Piece>\n</PolyData>\n</VTKFile>\n");
    replace_whole(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::replace_whole;

    #[test]
    fn a_file_is_replaced_whole_or_left_as_it_was() {
        let dir = std::env::temp_dir().join(format!("cosim-dem-replace-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("frame.vtp")).unwrap();
        let pvd = dir.join("run.pvd");
        replace_whole(&pvd, b"old").unwrap();
        replace_whole(&pvd, b"new").unwrap();
        assert_eq!(std::fs::read(&pvd).unwrap(), b"new");
        // A rename that fails (here: onto a folder) leaves the target and
        // no temporary file behind.
        assert!(replace_whole(&dir.join("frame.vtp"), b"frame").is_err());
        assert!(dir.join("frame.vtp").is_dir());
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["frame.vtp", "run.pvd"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
