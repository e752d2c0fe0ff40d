use super::*;
use crate::geometry::stl::tests::{binary_stl, temp_dir};
use crate::geometry::test_support::{assert_close, assert_vec, contacts};
use crate::geometry::Plane;
use nalgebra::{Rotation3, Unit};

/// Square [−1, 1]² in z = 0, split along the diagonal (−1, −1)–(1, 1).
fn square() -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let v = vec![
        Vector3::new(-1.0, -1.0, 0.0),
        Vector3::new(1.0, -1.0, 0.0),
        Vector3::new(1.0, 1.0, 0.0),
        Vector3::new(-1.0, 1.0, 0.0),
    ];
    (v, vec![[0, 1, 2], [0, 2, 3]])
}

/// Regular hexagon of circumradius 1 in z = 0 as a fan of six triangles
/// around the origin. The hub is numbered last so that every spoke starts at
/// a rim vertex, the less convenient case for rounding.
fn fan() -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let mut v: Vec<Vector3<f64>> = (0..6)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::FRAC_PI_3;
            Vector3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    v.push(Vector3::zeros());
    let f = (0..6).map(|k| [6, k, (k + 1) % 6]).collect();
    (v, f)
}

/// Cube [−1, 1]³; vertex i has coordinates 2·bit − 1 of bits (x, y, z) of i,
/// faces counter-clockwise seen from outside.
fn cube_mesh() -> TriMesh {
    let v = (0..8)
        .map(|i| {
            Vector3::new(
                f64::from(2 * (i & 1) - 1),
                f64::from(2 * ((i >> 1) & 1) - 1),
                f64::from(2 * ((i >> 2) & 1) - 1),
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
    ];
    let f = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(v, f).unwrap()
}

/// A rigid motion that leaves no coordinate axis-aligned.
fn motion() -> (Rotation3<f64>, Vector3<f64>) {
    let axis = Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
    (
        Rotation3::from_axis_angle(&axis, 0.7),
        Vector3::new(0.4, -1.3, 2.1),
    )
}

fn moved(
    mesh: (Vec<Vector3<f64>>, Vec<[u32; 3]>),
) -> (TriMesh, Plane, Rotation3<f64>, Vector3<f64>) {
    let (rot, shift) = motion();
    let v = mesh.0.iter().map(|p| rot * p + shift).collect();
    let plane = Plane::new(shift, rot * Vector3::z());
    (TriMesh::new(v, mesh.1).unwrap(), plane, rot, shift)
}

/// Checks that `c` produces exactly one contact, equal to the plane's.
fn same_as_plane(mesh: &TriMesh, plane: &Plane, c: Vector3<f64>, r: f64, tol: f64) -> MeshFeature {
    same_as_plane_within(mesh, plane, c, r, tol, tol)
}

/// As [`same_as_plane`], with `tol` on the overlap and `tol_geom` on the
/// normal and the point.
fn same_as_plane_within(
    mesh: &TriMesh,
    plane: &Plane,
    c: Vector3<f64>,
    r: f64,
    tol: f64,
    tol_geom: f64,
) -> MeshFeature {
    let k = contacts(mesh, c, r, 0.0);
    let p = contacts(plane, c, r, 0.0);
    assert_eq!(k.len(), 1, "expected one contact at {c:?}, got {k:?}");
    assert_eq!(p.len(), 1);
    assert_close(k[0].overlap, p[0].overlap, tol);
    assert_vec(k[0].normal, p[0].normal, tol_geom);
    assert_vec(k[0].point, p[0].point, tol_geom);
    mesh.feature(k[0].feature)
}

/// Distance from `c` (outside) to the cube [−1, 1]³ and the closest point.
fn cube_distance(c: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let p = c.map(|x| x.clamp(-1.0, 1.0));
    ((c - p).norm(), p)
}

/// Deterministic uniform numbers in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn square_topology() {
    let (v, f) = square();
    let m = TriMesh::new(v, f).unwrap();
    assert_eq!(
        (m.vertices().len(), m.edge_count(), m.faces().len()),
        (4, 5, 2)
    );
    let diagonal = (0..5).find(|&e| m.edge_vertices(e) == [0, 2]).unwrap();
    assert_eq!(m.edge_face_count(diagonal), 2);
    assert_close(m.bounding_radius(), 2f64.sqrt(), 1e-15);
}

#[test]
fn square_face_edge_and_vertex_match_plane() {
    let (v, f) = square();
    let m = TriMesh::new(v, f).unwrap();
    let plane = Plane::new(Vector3::zeros(), Vector3::z());
    let r = 0.1;
    let at = |x: f64, y: f64| Vector3::new(x, y, 0.08);
    assert_eq!(
        same_as_plane(&m, &plane, at(0.5, -0.3), r, 0.0),
        MeshFeature::Face(0)
    );
    assert_eq!(
        same_as_plane(&m, &plane, at(-0.5, 0.3), r, 0.0),
        MeshFeature::Face(1)
    );
    let k = contacts(&m, at(0.3, 0.3), r, 0.0);
    assert!(matches!(m.feature(k[0].feature), MeshFeature::Edge(_)));
    same_as_plane(&m, &plane, at(0.3, 0.3), r, 1e-15);
    // The diagonal's end vertex is shared by both faces.
    assert_eq!(
        same_as_plane(&m, &plane, at(1.0, 1.0), r, 0.0),
        MeshFeature::Vertex(2)
    );
    assert_close(contacts(&m, at(0.3, 0.3), r, 0.0)[0].overlap, 0.02, 1e-16);
}

#[test]
fn square_below_is_two_sided() {
    let (v, f) = square();
    let m = TriMesh::new(v, f).unwrap();
    let k = contacts(&m, Vector3::new(0.2, 0.2, -0.07), 0.1, 0.0);
    assert_eq!(k.len(), 1);
    assert_close(k[0].overlap, 0.03, 1e-16);
    assert_vec(k[0].normal, -Vector3::z(), 0.0);
}

#[test]
fn fan_face_spoke_and_hub_match_plane() {
    let (v, f) = fan();
    let m = TriMesh::new(v, f).unwrap();
    let plane = Plane::new(Vector3::zeros(), Vector3::z());
    let r = 0.1;
    let h = Vector3::new(0.0, 0.0, 0.06);
    let hub = same_as_plane(&m, &plane, h, r, 1e-15);
    assert_eq!(hub, MeshFeature::Vertex(6));
    for k in 0..6 {
        // Spoke midpoints: the spoke along +x is exact in binary, so the
        // centre lies exactly over the edge; on the others rounding may put
        // it a few ulp into a face, and either way one contact is required.
        let spoke = 0.5 * m.vertices()[k];
        let feature = same_as_plane(&m, &plane, spoke + h, r, 1e-15);
        if k == 0 {
            assert!(matches!(feature, MeshFeature::Edge(_)), "{feature:?}");
        }
        let inside = (m.vertices()[k] + m.vertices()[(k + 1) % 6]) / 3.0;
        assert_eq!(
            same_as_plane(&m, &plane, inside + h, r, 1e-15),
            MeshFeature::Face(k as u32)
        );
    }
}

#[test]
fn moved_fan_and_square_match_plane_everywhere() {
    // Rotated off the axes, so rounding perturbs every predicate; edges,
    // the hub and points within 1e-13 of them must still give one contact.
    // A centre within the vertex slack τ (≈ 7e-12 here) of a vertex gets the
    // vertex contact, whose point and normal differ from the plane's by at
    // most τ and τ / 0.07, far below 1e-9; the overlap differs by O(τ²).
    for mesh in [fan(), square()] {
        let local = mesh.0.clone();
        let (m, plane, rot, shift) = moved(mesh);
        let n = rot * Vector3::z();
        let r = 0.1;
        let mut rng = Lcg(7);
        let mut targets: Vec<Vector3<f64>> = local.clone();
        for e in 0..m.edge_count() as u32 {
            let [a, b] = m.edge_vertices(e);
            targets.push((local[a as usize] + local[b as usize]) / 2.0);
        }
        for t in targets {
            for _ in 0..200 {
                let jitter = 1e-13 * Vector3::new(rng.next() - 0.5, rng.next() - 0.5, 0.0);
                let c = rot * (0.999 * t + jitter) + shift + 0.07 * n;
                same_as_plane_within(&m, &plane, c, r, 1e-14, 1e-9);
            }
        }
    }
}

#[test]
fn random_points_over_fan_give_one_contact() {
    let (v, f) = fan();
    let m = TriMesh::new(v, f).unwrap();
    let plane = Plane::new(Vector3::zeros(), Vector3::z());
    let mut rng = Lcg(42);
    let mut seen = [0usize; 3];
    for _ in 0..20_000 {
        let (x, y) = (1.6 * rng.next() - 0.8, 1.6 * rng.next() - 0.8);
        // Snap a third of the samples onto a spoke line or the hub.
        let (x, y) = match (rng.next() * 3.0) as u32 {
            0 => (x, 0.0),
            1 if rng.next() < 0.05 => (0.0, 0.0),
            _ => (x, y),
        };
        if x.hypot(y) > 0.85 {
            continue;
        }
        let c = Vector3::new(x, y, 0.05 + 0.04 * rng.next());
        match same_as_plane(&m, &plane, c, 0.1, 1e-15) {
            MeshFeature::Face(_) => seen[0] += 1,
            MeshFeature::Edge(_) => seen[1] += 1,
            MeshFeature::Vertex(_) => seen[2] += 1,
        }
    }
    assert!(
        seen.iter().all(|&n| n > 0),
        "not every feature kind hit: {seen:?}"
    );
}

#[test]
fn sliding_across_shared_edges_is_smooth() {
    // Lines across the fan: one along two spokes through the hub, one
    // crossing every face at an angle. The overlap must stay r − h.
    let (v, f) = fan();
    let m = TriMesh::new(v, f).unwrap();
    let (r, h) = (0.1, 0.07);
    let lines = [
        (Vector3::new(-0.8, 0.0, h), Vector3::new(0.8, 0.0, h)),
        (Vector3::new(-0.7, -0.35, h), Vector3::new(0.7, 0.3, h)),
        (Vector3::new(0.1, -0.8, h), Vector3::new(-0.05, 0.8, h)),
    ];
    for (a, b) in lines {
        let mut features = Vec::new();
        for i in 0..=2000 {
            let c = a + (b - a) * (f64::from(i) / 2000.0);
            let k = contacts(&m, c, r, 0.0);
            assert_eq!(k.len(), 1, "at {c:?}: {k:?}");
            assert_close(k[0].overlap, r - h, 1e-15);
            assert_vec(k[0].normal, Vector3::z(), 1e-15);
            if features.last() != Some(&k[0].feature) {
                features.push(k[0].feature);
            }
        }
        assert!(
            features.len() >= 3,
            "line crossed no shared edge: {features:?}"
        );
    }
}

#[test]
fn cube_edge_vertex_and_face_contacts() {
    let m = cube_mesh();
    assert_eq!(
        (m.vertices().len(), m.edge_count(), m.faces().len()),
        (8, 18, 12)
    );
    assert!((0..18).all(|e| m.edge_face_count(e) == 2));
    assert_close(m.bounding_radius(), 3f64.sqrt(), 1e-15);
    // Convex edge x = z = 1: 0.03 out along x, 0.04 along z.
    let k = contacts(&m, Vector3::new(1.03, 0.2, 1.04), 0.06, 0.0);
    assert_eq!(k.len(), 1, "{k:?}");
    let MeshFeature::Edge(e) = m.feature(k[0].feature) else {
        panic!("expected an edge, got {:?}", m.feature(k[0].feature));
    };
    assert_eq!(m.edge_vertices(e), [5, 7]);
    assert_close(k[0].overlap, 0.01, 1e-15);
    assert_vec(k[0].normal, Vector3::new(0.6, 0.0, 0.8), 1e-14);
    assert_vec(k[0].point, Vector3::new(1.0, 0.2, 1.0), 1e-15);
    // Convex vertex (1, 1, 1), centre 0.05 away along (1, 2, 2)/3.
    let dir = Vector3::new(1.0, 2.0, 2.0) / 3.0;
    let k = contacts(&m, Vector3::repeat(1.0) + 0.05 * dir, 0.06, 0.0);
    assert_eq!(k.len(), 1, "{k:?}");
    assert_eq!(m.feature(k[0].feature), MeshFeature::Vertex(7));
    assert_close(k[0].overlap, 0.01, 1e-15);
    assert_vec(k[0].normal, dir, 1e-14);
    assert_vec(k[0].point, Vector3::repeat(1.0), 0.0);
    // Top face interior, and on the diagonal splitting it.
    let k = contacts(&m, Vector3::new(0.3, -0.2, 1.05), 0.06, 0.0);
    assert_eq!(k.len(), 1);
    assert!(matches!(m.feature(k[0].feature), MeshFeature::Face(_)));
    assert_close(k[0].overlap, 0.01, 1e-15);
    assert_vec(k[0].normal, Vector3::z(), 0.0);
    let k = contacts(&m, Vector3::new(0.4, 0.4, 1.05), 0.06, 0.0);
    assert_eq!(k.len(), 1);
    assert!(matches!(m.feature(k[0].feature), MeshFeature::Edge(_)));
    assert_close(k[0].overlap, 0.01, 1e-15);
    assert_vec(k[0].normal, Vector3::z(), 0.0);
}

#[test]
fn around_cube_edge_overlap_is_continuous() {
    let m = cube_mesh();
    let r = 0.06;
    let edge_point = Vector3::new(1.0, 0.2, 1.0);
    let mut kinds = Vec::new();
    for i in 0..=400 {
        // From above the top face, over the edge, down beside the +x face,
        // at a varying distance.
        let theta = -0.4 + (std::f64::consts::FRAC_PI_2 + 0.8) * f64::from(i) / 400.0;
        let rho = 0.03 + 0.02 * (f64::from(i) / 400.0);
        let c = edge_point + Vector3::new(rho * theta.sin(), 0.0, rho * theta.cos());
        let (d, p) = cube_distance(&c);
        let k = contacts(&m, c, r, 0.0);
        assert_eq!(k.len(), 1, "at θ = {theta}: {k:?}");
        assert_close(k[0].overlap, r - d, 1e-15);
        assert_vec(k[0].point, p, 1e-15);
        assert_vec(k[0].normal, (c - p) / d, 1e-13);
        let kind = std::mem::discriminant(&m.feature(k[0].feature));
        if kinds.last() != Some(&kind) {
            kinds.push(kind);
        }
    }
    assert_eq!(kinds.len(), 3, "expected face → edge → face");
}

#[test]
fn random_points_around_cube_match_analytic_distance() {
    let m = cube_mesh();
    let mut rng = Lcg(3);
    let r = 0.25;
    let mut tested = 0;
    while tested < 20_000 {
        let c = Vector3::new(rng.next(), rng.next(), rng.next()).map(|x| 2.6 * x - 1.3);
        let (d, p) = cube_distance(&c);
        if d == 0.0 || d > 0.2 {
            continue;
        }
        tested += 1;
        let k = contacts(&m, c, r, 0.0);
        assert_eq!(k.len(), 1, "at {c:?}: {k:?}");
        assert_close(k[0].overlap, r - d, 1e-14);
        assert_vec(k[0].point, p, 1e-14);
        assert_vec(k[0].normal, (c - p) / d, 1e-12);
    }
}

#[test]
fn no_contact_beyond_margin() {
    let m = cube_mesh();
    let c = Vector3::new(1.03, 0.2, 1.04);
    assert!(contacts(&m, c, 0.04, 0.009).is_empty());
    let k = contacts(&m, c, 0.04, 0.011);
    assert_eq!(k.len(), 1);
    assert_close(k[0].overlap, -0.01, 1e-15);
    assert!(contacts(&m, Vector3::new(0.0, 0.0, 1.2), 0.1, 0.05).is_empty());
    assert!(contacts(&m, Vector3::new(5.0, 5.0, 5.0), 0.1, 0.05).is_empty());
}

#[test]
fn concave_crease_touches_both_faces() {
    // Two faces meeting at 90° along the x axis, open towards +y +z.
    let v = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(1.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 0.0, 1.0),
    ];
    let m = TriMesh::new(v, vec![[0, 1, 2], [0, 4, 1], [0, 3, 4]]).unwrap();
    let mut k = contacts(&m, Vector3::new(0.6, 0.04, 0.05), 0.06, 0.0);
    k.sort_by(|a, b| a.overlap.total_cmp(&b.overlap));
    assert_eq!(k.len(), 2, "{k:?}");
    assert_close(k[0].overlap, 0.01, 1e-15);
    assert_close(k[1].overlap, 0.02, 1e-15);
    assert_vec(k[0].normal, Vector3::z(), 1e-15);
    assert_vec(k[1].normal, Vector3::y(), 1e-15);
}

#[test]
fn welding_builds_shared_topology() {
    let m = cube_mesh();
    let mut rng = Lcg(11);
    let soup: Vec<[Vector3<f64>; 3]> = m
        .faces()
        .iter()
        .map(|f| {
            f.map(|i| {
                let jitter = Vector3::new(rng.next(), rng.next(), rng.next()) * 1e-10;
                m.vertices()[i as usize] + jitter
            })
        })
        .collect();
    let welded = TriMesh::from_triangles(&soup, 1e-9).unwrap();
    assert_eq!(
        (
            welded.vertices().len(),
            welded.edge_count(),
            welded.faces().len()
        ),
        (8, 18, 12)
    );
    let loose = TriMesh::from_triangles(&soup, 0.0).unwrap();
    assert_eq!(loose.vertices().len(), 36);
    assert_eq!(loose.edge_count(), 36);
}

#[test]
fn degenerate_faces_dropped_and_bad_input_rejected() {
    let (mut v, mut f) = square();
    v.push(Vector3::new(0.0, -1.0, 0.0));
    f.push([0, 4, 1]);
    f.push([2, 2, 3]);
    let m = TriMesh::new(v.clone(), f).unwrap();
    assert_eq!((m.faces().len(), m.vertices().len()), (2, 4));
    assert!(matches!(
        TriMesh::new(v.clone(), vec![[0, 1, 9]]),
        Err(MeshError::IndexOutOfRange {
            face: 0,
            index: 9,
            ..
        })
    ));
    assert!(matches!(
        TriMesh::new(v.clone(), vec![[0, 4, 1]]),
        Err(MeshError::Empty)
    ));
    v[3].y = f64::NAN;
    assert!(matches!(
        TriMesh::new(v, vec![[0, 1, 2]]),
        Err(MeshError::NonFinite { index: 3, .. })
    ));
}

#[test]
fn loads_scaled_stl() {
    let m = cube_mesh();
    let tris: Vec<[[f32; 3]; 3]> = m
        .faces()
        .iter()
        .map(|f| f.map(|i| m.vertices()[i as usize].map(|x| x as f32).into()))
        .collect();
    let dir = temp_dir("mesh-stl");
    let bin = dir.join("cube_mm.stl");
    std::fs::write(&bin, binary_stl(&tris)).unwrap();
    let mut ascii = String::from("solid cube\n");
    for t in &tris {
        ascii.push_str("facet normal 0 0 0\nouter loop\n");
        for p in t {
            ascii.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        ascii.push_str("endloop\nendfacet\n");
    }
    ascii.push_str("endsolid cube\n");
    let asc = dir.join("cube_mm_ascii.stl");
    std::fs::write(&asc, ascii).unwrap();
    for path in [&bin, &asc] {
        // Millimetres to metres.
        let mesh = TriMesh::from_stl(path, 1e-3).unwrap();
        assert_eq!(
            (mesh.vertices().len(), mesh.edge_count(), mesh.faces().len()),
            (8, 18, 12)
        );
        assert_close(mesh.bounding_radius(), 1e-3 * 3f64.sqrt(), 1e-18);
        let k = contacts(
            &mesh,
            Vector3::new(1.0e-3, 0.2e-3, 1.0e-3) + 5e-5 * Vector3::new(0.6, 0.0, 0.8),
            6e-5,
            0.0,
        );
        assert_eq!(k.len(), 1);
        assert!(matches!(mesh.feature(k[0].feature), MeshFeature::Edge(_)));
        assert_close(k[0].overlap, 1e-5, 1e-17);
    }
    assert!(matches!(
        TriMesh::from_stl(&bin, 0.0),
        Err(MeshError::InvalidScale(_))
    ));
    let broken = dir.join("broken.stl");
    std::fs::write(&broken, &binary_stl(&tris)[..100]).unwrap();
    let err = TriMesh::from_stl(&broken, 1.0).unwrap_err();
    assert!(matches!(err, MeshError::Stl(StlError::Truncated { .. })));
    assert!(err.to_string().contains("broken.stl"), "{err}");
}

#[test]
fn grid_query_is_local() {
    // 60 × 60 squares, 7200 faces: a small sphere must see only a handful.
    let n = 60u32;
    let v = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| Vector3::new(f64::from(i), f64::from(j), 0.0) * 0.1))
        .collect();
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let f = (0..n)
        .flat_map(|j| {
            (0..n).flat_map(move |i| {
                [
                    [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                    [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
                ]
            })
        })
        .collect();
    let m = TriMesh::new(v, f).unwrap();
    let c = Vector3::new(3.03, 2.51, 0.02);
    let mut candidates = 0;
    m.bvh.for_each_near(&c, 0.05, |_| candidates += 1);
    assert!((1..=32).contains(&candidates), "{candidates} candidates");
    let plane = Plane::new(Vector3::zeros(), Vector3::z());
    same_as_plane(&m, &plane, c, 0.05, 1e-16);
    same_as_plane(&m, &plane, Vector3::new(3.0, 2.5, 0.02), 0.05, 1e-16);
}

#[test]
fn points_exactly_over_edges_and_vertices_of_tilted_meshes() {
    // Centres built from the mesh's own rounded vertex coordinates put the
    // predicates at ±1 ulp; coplanar sides must still split them exactly and
    // vertex regions must leave no gap.
    let mut rng = Lcg(99);
    for _ in 0..6 {
        let axis = Unit::new_normalize(
            Vector3::new(rng.next(), rng.next(), rng.next()) - Vector3::repeat(0.5),
        );
        let rot = Rotation3::from_axis_angle(&axis, 3.0 * rng.next());
        let shift = Vector3::new(rng.next(), rng.next(), rng.next());
        for (v, f) in [fan(), square()] {
            let v: Vec<Vector3<f64>> = v.iter().map(|p| rot * p + shift).collect();
            let m = TriMesh::new(v, f).unwrap();
            let n = m.face_normals()[0];
            let plane = Plane::new(m.vertices()[0], n);
            for e in 0..m.edge_count() as u32 {
                if m.edge_face_count(e) < 2 {
                    continue;
                }
                let [a, b] = m.edge_vertices(e).map(|i| m.vertices()[i as usize]);
                for i in 1..500 {
                    let c = a + (b - a) * (f64::from(i) / 500.0) + 0.07 * n;
                    same_as_plane(&m, &plane, c, 0.1, 1e-14);
                }
            }
            for (i, &p) in m.vertices().iter().enumerate() {
                let interior = (0..m.edge_count() as u32)
                    .filter(|&e| m.edge_vertices(e).contains(&(i as u32)))
                    .all(|e| m.edge_face_count(e) == 2);
                if !interior {
                    continue;
                }
                for j in 0..500 {
                    let c = p + (0.01 + 0.08 * f64::from(j) / 500.0) * n;
                    same_as_plane(&m, &plane, c, 0.1, 1e-14);
                }
            }
        }
    }
}

/// Contacts in the order of the grid walk: every face the grid makes a
/// candidate, taken cell by cell in index order, with no tree.
fn walked_contacts(m: &TriMesh, c: Vector3<f64>, r: f64, margin: f64) -> Vec<SurfaceContact> {
    let reach = r + margin;
    let ext = Vector3::repeat(reach);
    let mut out = Vec::new();
    if let Some(q) = m.grid.query(&(c - ext), &(c + ext)) {
        m.grid.walk_candidates(&q, |f| {
            m.face_contact(f as usize, &c, r, reach, &mut |k| out.push(k));
        });
    }
    out
}

#[test]
fn tree_query_reports_what_the_grid_walk_does_in_its_order() {
    // A concave fan (a sphere in its cone touches every face), the cube, a
    // coarse and a fine sphere, each moved off the axes: contacts, their
    // bits and their order must equal those of the plain grid walk.
    let around = 24u32;
    let cone_v: Vec<Vector3<f64>> = (0..around)
        .map(|k| {
            let phi = std::f64::consts::TAU * f64::from(k) / f64::from(around);
            Vector3::new(phi.cos(), phi.sin(), 0.6)
        })
        .chain([Vector3::zeros()])
        .collect();
    let cone_f = (0..around).map(|k| [around, k, (k + 1) % around]).collect();
    let mut fine = Vec::new();
    crate::geometry::tessellate::cube_sphere(0.4, 12, &mut fine);
    let mut coarse = Vec::new();
    crate::geometry::tessellate::cube_sphere(0.4, 2, &mut coarse);
    let (rot, shift) = motion();
    let meshes = [
        TriMesh::new(cone_v, cone_f).unwrap(),
        cube_mesh(),
        TriMesh::from_triangles(&coarse, 0.0).unwrap(),
        TriMesh::from_triangles(&fine, 0.0).unwrap(),
    ]
    .map(|m| m.with_crease_angle(0.0).unwrap());
    let mut rng = Lcg(7);
    let mut multiple = 0;
    for m in &meshes {
        let moved_v: Vec<Vector3<f64>> = m.vertices().iter().map(|p| rot * p + shift).collect();
        let m = TriMesh::new(moved_v, m.faces().to_vec())
            .unwrap()
            .with_crease_angle(0.0)
            .unwrap();
        for _ in 0..3000 {
            let c = shift
                + rot
                    * (Vector3::new(rng.next(), rng.next(), rng.next()) * 2.4
                        - Vector3::repeat(1.2));
            let (r, margin) = (0.05 + 0.3 * rng.next(), 0.02 * rng.next());
            let got = contacts(&m, c, r, margin);
            assert_eq!(got, walked_contacts(&m, c, r, margin), "at {c:?}, r {r}");
            multiple += usize::from(got.len() > ORDER_BATCH);
        }
    }
    assert!(multiple > 0, "no query needed more than one ordered batch");
}

/// Flat strip [−1, 1]² in z ≈ 0 made as CAD programs export a cylinder's
/// side: `n` slivers the full width in y, each two triangles, every vertex
/// height jittered uniformly in ±`jitter`, so the creases between slivers
/// are tilted at random, about half of them concave.
fn jittered_slivers(n: u32, jitter: f64) -> TriMesh {
    let mut rng = Lcg(23);
    let mut v = Vec::new();
    for k in 0..=n {
        let x = -1.0 + 2.0 * f64::from(k) / f64::from(n);
        for y in [-1.0, 1.0] {
            v.push(Vector3::new(x, y, jitter * (2.0 * rng.next() - 1.0)));
        }
    }
    let f = (0..n)
        .flat_map(|k| {
            let (a, b, c, d) = (2 * k, 2 * k + 2, 2 * k + 3, 2 * k + 1);
            [[a, b, c], [a, c, d]]
        })
        .collect();
    TriMesh::new(v, f).unwrap()
}

#[test]
fn cad_slivers_with_rounded_coordinates_count_one_contact() {
    // Regression: a 1e6-triangle CAD-style wheel pushed 36.6 N where the
    // analytic wheel pushed 24.8 N, as spheres touched two or more of its
    // concave sliver creases at nearly full overlap. Slivers 0.1 mm wide
    // with heights jittered by 0.2 µm tilt the creases by up to 4e-3 rad,
    // which moves their regions by some 2 sliver widths at a sphere's centre.
    let jitter = 2e-7;
    let (r, h) = (0.05, 0.049);
    let every = jittered_slivers(20_000, jitter)
        .with_crease_angle(0.0)
        .unwrap();
    let deduplicated = jittered_slivers(20_000, jitter);
    let mut rng = Lcg(5);
    let mut doubled = 0;
    for _ in 0..500 {
        let c = Vector3::new(rng.next() - 0.5, rng.next() - 0.5, h);
        doubled += usize::from(contacts(&every, c, r, 0.0).len() > 1);
        let k = contacts(&deduplicated, c, r, 0.0);
        assert_eq!(k.len(), 1, "at {c:?}: {k:?}");
        assert_close(k[0].overlap, r - h, 3.0 * jitter);
        let deepest = contacts(&every, c, r, 0.0)
            .iter()
            .map(|k| k.overlap)
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(k[0].overlap, deepest, "the kept contact is the deepest");
    }
    assert!(
        doubled > 100,
        "only {doubled} of 500 spheres touched two slivers without the rule"
    );
}

/// Two unit squares meeting along the y axis, the second folded up by
/// `fold` \[rad\] (a concave crease seen from +z).
fn folded(fold: f64) -> TriMesh {
    let (s, c) = fold.sin_cos();
    let v = vec![
        Vector3::new(-1.0, -1.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(-1.0, 1.0, 0.0),
        Vector3::new(c, -1.0, s),
        Vector3::new(c, 1.0, s),
    ];
    TriMesh::new(v, vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]).unwrap()
}

#[test]
fn folds_within_the_crease_angle_give_one_contact_and_sharper_ones_two() {
    // The centre projects inside both faces, so both are touched.
    let c = Vector3::new(-0.0005, 0.2, 0.09);
    for fold in [0.5 * DEFAULT_CREASE_ANGLE, 5.0 * DEFAULT_CREASE_ANGLE] {
        let every = contacts(&folded(fold).with_crease_angle(0.0).unwrap(), c, 0.1, 0.0);
        assert_eq!(every.len(), 2, "fold {fold}: {every:?}");
    }
    let fold = 0.5 * DEFAULT_CREASE_ANGLE;
    let shallow = contacts(&folded(fold), c, 0.1, 0.0);
    assert_eq!(shallow.len(), 1, "{shallow:?}");
    let to_folded = c.z * fold.cos() - c.x * fold.sin();
    assert_close(shallow[0].overlap, 0.1 - to_folded.min(c.z), 1e-15);
    let sharp = contacts(&folded(5.0 * DEFAULT_CREASE_ANGLE), c, 0.1, 0.0);
    assert_eq!(sharp.len(), 2, "{sharp:?}");
}

#[test]
fn a_shallow_cone_deep_in_a_concave_fan_gives_one_contact() {
    // 24 faces, more than one ordering batch holds, all touched by a sphere
    // on the apex of a cone opening upwards at 1e-3 rad.
    let n = 24;
    let mut v: Vec<Vector3<f64>> = (0..n)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / f64::from(n);
            Vector3::new(a.cos(), a.sin(), 1e-3)
        })
        .collect();
    v.push(Vector3::zeros());
    let f: Vec<[u32; 3]> = (0..n).map(|k| [n, k, (k + 1) % n]).collect();
    let every = TriMesh::new(v.clone(), f.clone())
        .unwrap()
        .with_crease_angle(0.0)
        .unwrap();
    let c = Vector3::new(0.0, 0.0, 0.05);
    let all = contacts(&every, c, 0.06, 0.0);
    assert!(all.len() > ORDER_BATCH, "{} contacts", all.len());
    let one = contacts(&TriMesh::new(v, f).unwrap(), c, 0.06, 0.0);
    assert_eq!(one.len(), 1, "{one:?}");
    let deepest = all
        .iter()
        .map(|k| k.overlap)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(one[0].overlap, deepest);
}

#[test]
fn crease_angle_outside_its_range_is_refused() {
    for bad in [-0.1, std::f64::consts::FRAC_PI_2, f64::NAN, f64::INFINITY] {
        let (v, f) = square();
        assert!(matches!(
            TriMesh::new(v, f).unwrap().with_crease_angle(bad),
            Err(MeshError::InvalidCreaseAngle(_))
        ));
    }
}
