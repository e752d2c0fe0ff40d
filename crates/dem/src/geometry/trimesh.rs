//! Triangle meshes with shared-edge topology and single-counted contacts.
//!
//! # Contact rule
//! The mesh is a two-sided surface. For a sphere centre **c** the distance to
//! the surface restricted to one feature (face interior, edge interior or
//! vertex) has a local minimum in that feature exactly when **c** lies in the
//! feature's Voronoi region, and a contact is reported for each such feature
//! that is within reach. The regions are decided by three kinds of scalar:
//!
//! * for face f and one of its edges e = (**a**, **b**), s = (**c** − **a**)·**t**,
//!   where **t** is the unit vector in the plane of f perpendicular to e and
//!   pointing into f, and **a** is the edge's lower-numbered vertex;
//! * for edge e and one of its end vertices **v**, λ = (**c** − **v**)·**u**,
//!   with **u** the unit edge direction pointing away from **v**.
//!
//! Then
//!
//! * vertex v is active iff λ ≤ τ for every edge at v, where τ is a few
//!   thousand units of rounding (see [`VERTEX_REGION_SLACK`]); point **v**;
//! * edge e is active iff s ≤ 0 for every face on e and λ > τ at both ends;
//!   point is the projection of **c** on the edge, normal (**c** − **p**)/|**c** − **p**|;
//! * face f is active iff s > 0 for its three edges (the projection of **c**
//!   lies strictly inside f) and none of its vertices is active; point
//!   **c** − h **n**, h = (**c** − **v₀**)·**n**, normal sign(h) **n**, overlap r − |h|.
//!
//! Face and edge tests evaluate s with the same stored **t** and the same
//! expression, edge and vertex tests λ likewise, so each pair of neighbouring
//! regions is split by one floating-point predicate and its negation. The
//! slack τ widens each vertex region by a sliver far larger than rounding
//! error, so at a vertex, where several predicates are all near zero, the
//! vertex alone claims the centre. Where
//! two faces are coplanar their **t** vectors are stored as exact negatives,
//! so on a flat triangulated patch exactly one feature is active for any
//! centre, giving the same point, normal and overlap as an analytic plane.
//! At a convex edge or vertex the edge (vertex) region is the wedge (cone)
//! between the faces and the contact normal points from the edge (vertex) to
//! the centre. In a concave crease a sphere can touch both faces, and both
//! face contacts are then reported, as they are for the walls of a box.
//!
//! # Nearly flat concave creases
//! Where two contacts of one sphere have normals within the crease angle
//! θ_c of each other ([`DEFAULT_CREASE_ANGLE`], [`TriMesh::with_crease_angle`]),
//! they are one contact patch seen from two faces: only the deeper is
//! reported, and the shallower is dropped (equal overlaps: the one first in
//! report order is kept). The deepest contact is the distance from the centre
//! to the mesh, so the overlap stays continuous. A box corner (normals 90°
//! apart) keeps both contacts. This matters for CAD exports: a cylinder
//! written as full-width slivers a few µm wide, with `f32` coordinates
//! (steps of some 10⁻⁸ m at 0.2 m), has creases tilted by up to a few 10⁻³
//! rad at random, half of them concave, and without the rule a sphere on it
//! touched two or more faces at nearly full overlap.
//!
//! Each edge and each vertex is evaluated only by one owner face, so nothing
//! is reported twice. Candidate faces come from a bounding-volume hierarchy
//! ([`FaceBvh`]), so a query touches only faces near the sphere, whatever the
//! mesh's size, and allocates nothing. Contacts are reported in the order a
//! uniform grid ([`FaceGrid`]) ranks their faces, so the order does not
//! depend on the tree.
//!
//! # Feature ids
//! With F faces, E edges and V vertices: face i is `i`, edge j is `F + j`,
//! vertex k is `F + E + k` (see [`TriMesh::feature`]).

use super::face_bvh::FaceBvh;
use super::face_grid::{CellRange, FaceGrid};
use super::stl::{read_stl, StlError};
use super::{Surface, SurfaceContact};
use nalgebra::Vector3;
use rustc_hash::FxHashMap as HashMap;
use std::path::Path;

/// Default weld tolerance for STL input, relative to the bounding-box
/// diagonal (STL stores `f32`, whose relative precision is about 6·10⁻⁸).
pub const DEFAULT_RELATIVE_WELD_TOLERANCE: f64 = 1e-7;

/// Faces whose area is below this fraction of the squared longest edge are
/// dropped as degenerate (their normal would be meaningless).
const DEGENERATE_AREA_RATIO: f64 = 1e-12;

/// Two faces sharing an edge are treated as coplanar when their in-plane
/// edge perpendiculars satisfy **t₁**·**t₂** ≤ −1 + this.
const COPLANAR_TOLERANCE: f64 = 1e-12;

/// A vertex region admits centres with λ ≤ τ on every edge at the vertex,
/// τ = this × (L + ‖**a**‖∞ + ‖**b**‖∞) for an edge of length L between **a**
/// and **b**: some 4500 units of rounding in the coordinates, so rounding
/// cannot open a gap between the regions that meet at a vertex, yet a sliver
/// so thin that the vertex normal there differs from the face normal by at
/// most τ / distance. Edges and faces yield that sliver to the vertex.
const VERTEX_REGION_SLACK: f64 = 1e-12;

/// Contacts of one sphere held for ordering before they are reported; a
/// sphere with more (deep in a concave fan) is served in several passes.
const ORDER_BATCH: usize = 4;

/// Default crease angle θ_c \[rad\] (see the module's "Nearly flat concave
/// creases"): ten times the largest tilt `f32` rounding gives a 5 µm wide
/// sliver 0.2 m from the origin, and well below the √(δ/r) ≈ 0.03–0.1 rad
/// at which two contact patches of a particle of radius r at overlap δ
/// stop overlapping.
pub const DEFAULT_CREASE_ANGLE: f64 = 0.02;

/// Where a contact comes in the report order: the grid rank of its face,
/// the face, and its place among that face's contacts.
type ReportKey = (usize, u32, u8);

/// Why a mesh could not be built.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The STL file could not be read.
    #[error(transparent)]
    Stl(#[from] StlError),
    /// No non-degenerate triangle is left.
    #[error("mesh has no non-degenerate triangle")]
    Empty,
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// Offending face.
        face: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices given.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {index} is not finite: {value:?}")]
    NonFinite {
        /// Offending vertex (input numbering).
        index: usize,
        /// Its coordinates.
        value: [f64; 3],
    },
    /// The scale factor is not finite and positive.
    #[error("mesh scale must be finite and positive, got {0}")]
    InvalidScale(f64),
    /// The weld tolerance is negative or not finite.
    #[error("weld tolerance must be finite and non-negative, got {0}")]
    InvalidTolerance(f64),
    /// The crease angle is outside [0, π/2).
    #[error("crease angle must lie in [0, π/2) rad, got {0}")]
    InvalidCreaseAngle(f64),
}

/// What a mesh feature id refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFeature {
    /// Interior of face i.
    Face(u32),
    /// Interior of edge j.
    Edge(u32),
    /// Vertex k.
    Vertex(u32),
}

#[derive(Clone, Debug)]
struct Edge {
    /// End vertices, `ends[0] < ends[1]`.
    ends: [u32; 2],
    /// Unit direction from `ends[0]` to `ends[1]`.
    dir: Vector3<f64>,
    /// Vertex-region slack τ \[m\] (see [`VERTEX_REGION_SLACK`]).
    slack: f64,
    /// Unit normal used when the centre lies on the edge.
    normal: Vector3<f64>,
    /// Range of this edge's entries in `side_t` / `side_face`.
    sides: (u32, u32),
}

/// A rigid triangle mesh in its body frame.
pub struct TriMesh {
    vertices: Vec<Vector3<f64>>,
    vertex_normals: Vec<Vector3<f64>>,
    vertex_owner: Vec<u32>,
    vertex_edge_start: Vec<u32>,
    vertex_edges: Vec<u32>,
    faces: Vec<[u32; 3]>,
    face_normals: Vec<Vector3<f64>>,
    /// Edge index of face edge k, from corner k to corner k + 1.
    face_edges: Vec<[u32; 3]>,
    /// Index into `side_t` of this face's entry for face edge k.
    face_sides: Vec<[u32; 3]>,
    edges: Vec<Edge>,
    side_t: Vec<Vector3<f64>>,
    side_face: Vec<u32>,
    grid: FaceGrid,
    bvh: FaceBvh,
    bounding_radius: f64,
    /// cos θ_c of the crease angle; `None` when θ_c = 0 (every contact kept).
    crease_cos: Option<f64>,
}

impl std::fmt::Debug for TriMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriMesh")
            .field("vertices", &self.vertices.len())
            .field("edges", &self.edges.len())
            .field("faces", &self.faces.len())
            .field("bounding_radius", &self.bounding_radius)
            .finish()
    }
}

impl TriMesh {
    /// Mesh from shared vertices \[m\] and counter-clockwise index triples.
    ///
    /// Faces with a repeated index or (near) zero area are dropped, and so are
    /// vertices no face uses; the remaining ones are renumbered in order.
    pub fn new(vertices: Vec<Vector3<f64>>, faces: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        for (index, v) in vertices.iter().enumerate() {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(MeshError::NonFinite {
                    index,
                    value: [v.x, v.y, v.z],
                });
            }
        }
        for (face, tri) in faces.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(MeshError::IndexOutOfRange {
                    face,
                    index,
                    vertices: vertices.len(),
                });
            }
        }
        Self::build(vertices, faces)
    }

    /// Mesh from a triangle soup \[m\], merging vertices closer than
    /// `weld_tolerance` \[m\] so that neighbouring triangles share edges.
    pub fn from_triangles(
        triangles: &[[Vector3<f64>; 3]],
        weld_tolerance: f64,
    ) -> Result<Self, MeshError> {
        if !(weld_tolerance.is_finite() && weld_tolerance >= 0.0) {
            return Err(MeshError::InvalidTolerance(weld_tolerance));
        }
        let points: Vec<Vector3<f64>> = triangles.iter().flatten().copied().collect();
        for (index, v) in points.iter().enumerate() {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(MeshError::NonFinite {
                    index,
                    value: [v.x, v.y, v.z],
                });
            }
        }
        let (vertices, map) = weld(&points, weld_tolerance);
        let faces = map.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        Self::build(vertices, faces)
    }

    /// Mesh from an STL file (binary or ASCII), every coordinate multiplied
    /// by `scale` (e.g. 0.001 for a file in millimetres), welded with
    /// [`DEFAULT_RELATIVE_WELD_TOLERANCE`] times the bounding-box diagonal.
    pub fn from_stl(path: impl AsRef<Path>, scale: f64) -> Result<Self, MeshError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(MeshError::InvalidScale(scale));
        }
        let mut tris = read_stl(path)?;
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in tris.iter_mut().flatten() {
            *p *= scale;
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        Self::from_triangles(&tris, DEFAULT_RELATIVE_WELD_TOLERANCE * (hi - lo).norm())
    }

    /// The same mesh with crease angle `angle` \[rad\] in [0, π/2): of two
    /// contacts of one sphere whose normals lie within it, only the deeper
    /// is reported; 0 reports every contact. Meshes start with
    /// [`DEFAULT_CREASE_ANGLE`].
    pub fn with_crease_angle(mut self, angle: f64) -> Result<Self, MeshError> {
        if !(angle.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&angle)) {
            return Err(MeshError::InvalidCreaseAngle(angle));
        }
        self.crease_cos = (angle > 0.0).then(|| angle.cos());
        Ok(self)
    }

    fn build(vertices: Vec<Vector3<f64>>, faces: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        let faces: Vec<[u32; 3]> = faces
            .into_iter()
            .filter(|f| !is_degenerate(&vertices, f))
            .collect();
        if faces.is_empty() {
            return Err(MeshError::Empty);
        }
        let mut used = vec![false; vertices.len()];
        for &i in faces.iter().flatten() {
            used[i as usize] = true;
        }
        let mut renumber = vec![u32::MAX; vertices.len()];
        let mut kept = Vec::new();
        for (i, v) in vertices.iter().enumerate() {
            if used[i] {
                renumber[i] = kept.len() as u32;
                kept.push(*v);
            }
        }
        let faces: Vec<[u32; 3]> = faces
            .iter()
            .map(|f| f.map(|i| renumber[i as usize]))
            .collect();
        let vertices = kept;

        let face_normals: Vec<Vector3<f64>> = faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| vertices[i as usize]);
                (b - a).cross(&(c - a)).normalize()
            })
            .collect();

        let mut edge_of: HashMap<(u32, u32), u32> = HashMap::default();
        edge_of.reserve(faces.len() * 3 / 2);
        let mut edge_ends: Vec<[u32; 2]> = Vec::new();
        let face_edges: Vec<[u32; 3]> = faces
            .iter()
            .map(|f| {
                std::array::from_fn(|k| {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    let key = (a.min(b), a.max(b));
                    *edge_of.entry(key).or_insert_with(|| {
                        edge_ends.push([key.0, key.1]);
                        (edge_ends.len() - 1) as u32
                    })
                })
            })
            .collect();

        let mut side_start = vec![0u32; edge_ends.len() + 1];
        for fe in &face_edges {
            for &e in fe {
                side_start[e as usize + 1] += 1;
            }
        }
        for e in 0..edge_ends.len() {
            side_start[e + 1] += side_start[e];
        }
        let n_sides = side_start[edge_ends.len()] as usize;
        let mut fill = side_start.clone();
        let mut side_t = vec![Vector3::zeros(); n_sides];
        let mut side_face = vec![0u32; n_sides];
        let mut face_sides = vec![[0u32; 3]; faces.len()];
        for (fi, f) in faces.iter().enumerate() {
            for k in 0..3 {
                let e = face_edges[fi][k] as usize;
                let (a, b) = (vertices[f[k] as usize], vertices[f[(k + 1) % 3] as usize]);
                let slot = fill[e] as usize;
                fill[e] += 1;
                side_t[slot] = face_normals[fi].cross(&(b - a)).normalize();
                side_face[slot] = fi as u32;
                face_sides[fi][k] = slot as u32;
            }
        }

        let edges: Vec<Edge> = edge_ends
            .iter()
            .enumerate()
            .map(|(e, &ends)| {
                let (s0, s1) = (side_start[e], side_start[e + 1]);
                if s1 - s0 == 2 {
                    let (t0, t1) = (side_t[s0 as usize], side_t[s0 as usize + 1]);
                    if t0.dot(&t1) <= -1.0 + COPLANAR_TOLERANCE {
                        side_t[s0 as usize + 1] = -t0;
                    }
                }
                let sum: Vector3<f64> = (s0..s1)
                    .map(|s| face_normals[side_face[s as usize] as usize])
                    .sum();
                let first = face_normals[side_face[s0 as usize] as usize];
                let (a, b) = (vertices[ends[0] as usize], vertices[ends[1] as usize]);
                Edge {
                    ends,
                    dir: (b - a).normalize(),
                    slack: VERTEX_REGION_SLACK * ((b - a).norm() + a.amax() + b.amax()),
                    normal: sum.try_normalize(1e-12).unwrap_or(first),
                    sides: (s0, s1),
                }
            })
            .collect();

        let mut vertex_edge_start = vec![0u32; vertices.len() + 1];
        for e in &edges {
            for &v in &e.ends {
                vertex_edge_start[v as usize + 1] += 1;
            }
        }
        for v in 0..vertices.len() {
            vertex_edge_start[v + 1] += vertex_edge_start[v];
        }
        let mut fill = vertex_edge_start.clone();
        let mut vertex_edges = vec![0u32; vertex_edge_start[vertices.len()] as usize];
        for (ei, e) in edges.iter().enumerate() {
            for &v in &e.ends {
                vertex_edges[fill[v as usize] as usize] = ei as u32;
                fill[v as usize] += 1;
            }
        }

        let mut vertex_owner = vec![u32::MAX; vertices.len()];
        let mut normal_sum = vec![Vector3::zeros(); vertices.len()];
        for (fi, f) in faces.iter().enumerate() {
            for &v in f {
                if vertex_owner[v as usize] == u32::MAX {
                    vertex_owner[v as usize] = fi as u32;
                }
                normal_sum[v as usize] += face_normals[fi];
            }
        }
        let vertex_normals = normal_sum
            .iter()
            .zip(&vertex_owner)
            .map(|(s, &o)| s.try_normalize(1e-12).unwrap_or(face_normals[o as usize]))
            .collect();

        let boxes: Vec<_> = faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| vertices[i as usize]);
                (a.inf(&b).inf(&c), a.sup(&b).sup(&c))
            })
            .collect();
        let grid = FaceGrid::build(&boxes);
        let bvh = FaceBvh::build(&boxes);
        let bounding_radius = vertices.iter().map(|v| v.norm()).fold(0.0, f64::max);

        Ok(Self {
            vertices,
            vertex_normals,
            vertex_owner,
            vertex_edge_start,
            vertex_edges,
            faces,
            face_normals,
            face_edges,
            face_sides,
            edges,
            side_t,
            side_face,
            grid,
            bvh,
            bounding_radius,
            crease_cos: Some(DEFAULT_CREASE_ANGLE.cos()),
        })
    }

    /// Heap memory held by the mesh and its face index \[B\].
    pub fn memory_bytes(&self) -> usize {
        fn bytes<T>(v: &[T]) -> usize {
            std::mem::size_of_val(v)
        }
        bytes(&self.vertices)
            + bytes(&self.vertex_normals)
            + bytes(&self.vertex_owner)
            + bytes(&self.vertex_edge_start)
            + bytes(&self.vertex_edges)
            + bytes(&self.faces)
            + bytes(&self.face_normals)
            + bytes(&self.face_edges)
            + bytes(&self.face_sides)
            + bytes(&self.edges)
            + bytes(&self.side_t)
            + bytes(&self.side_face)
            + self.grid.memory_bytes()
            + self.bvh.memory_bytes()
    }

    /// Vertex positions \[m\] after welding and scaling.
    pub fn vertices(&self) -> &[Vector3<f64>] {
        &self.vertices
    }

    /// Faces as counter-clockwise vertex index triples.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// Unit face normals, (**b** − **a**) × (**c** − **a**) normalised.
    pub fn face_normals(&self) -> &[Vector3<f64>] {
        &self.face_normals
    }

    /// Number of distinct edges.
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// End vertices of edge `edge`, lower index first.
    pub fn edge_vertices(&self, edge: u32) -> [u32; 2] {
        self.edges[edge as usize].ends
    }

    /// Number of faces on edge `edge` (1 on a boundary, 2 inside a manifold).
    pub fn edge_face_count(&self, edge: u32) -> usize {
        let (a, b) = self.edges[edge as usize].sides;
        (b - a) as usize
    }

    /// Decodes a contact feature id.
    ///
    /// # Panics
    /// If `id` is not a feature of this mesh.
    pub fn feature(&self, id: u32) -> MeshFeature {
        let (f, e) = (self.faces.len() as u32, self.edges.len() as u32);
        assert!(
            (id as usize) < self.faces.len() + self.edges.len() + self.vertices.len(),
            "feature {id} is not part of this mesh"
        );
        if id < f {
            MeshFeature::Face(id)
        } else if id < f + e {
            MeshFeature::Edge(id - f)
        } else {
            MeshFeature::Vertex(id - f - e)
        }
    }

    /// s = (**c** − **a**)·**t** for an edge side.
    fn side_value(&self, edge: &Edge, side: u32, c: &Vector3<f64>) -> f64 {
        (c - self.vertices[edge.ends[0] as usize]).dot(&self.side_t[side as usize])
    }

    /// λ = (**c** − **v**)·**u** at end `end` (0 or 1) of `edge`, **u** pointing
    /// from that end along the edge.
    fn end_value(&self, edge: &Edge, end: usize, c: &Vector3<f64>) -> f64 {
        let d = c - self.vertices[edge.ends[end] as usize];
        if end == 0 {
            d.dot(&edge.dir)
        } else {
            d.dot(&-edge.dir)
        }
    }

    /// The three s values of face `f`, in face-edge order.
    fn face_side_values(&self, f: usize, c: &Vector3<f64>) -> [f64; 3] {
        std::array::from_fn(|k| {
            let e = &self.edges[self.face_edges[f][k] as usize];
            self.side_value(e, self.face_sides[f][k], c)
        })
    }

    /// Whether **c** projects strictly inside face `f` and is not claimed
    /// by one of its vertices.
    fn face_active(&self, f: usize, c: &Vector3<f64>) -> bool {
        self.face_side_values(f, c).iter().all(|&s| s > 0.0)
            && (0..3).all(|k| !self.face_corner_claims(f, k, c))
    }

    /// Whether vertex k of face `f` claims **c**; tries the face's own two
    /// edges at that corner first, which rejects almost every centre cheaply.
    fn face_corner_claims(&self, f: usize, k: usize, c: &Vector3<f64>) -> bool {
        let v = self.faces[f][k];
        let near = [self.face_edges[f][k], self.face_edges[f][(k + 2) % 3]]
            .iter()
            .all(|&ei| self.near_end(&self.edges[ei as usize], v, c));
        near && self.vertex_active(v, c)
    }

    /// λ ≤ τ at the end of `e` that is vertex `v`.
    fn near_end(&self, e: &Edge, v: u32, c: &Vector3<f64>) -> bool {
        let end = usize::from(e.ends[1] == v);
        self.end_value(e, end, c) <= e.slack
    }

    /// Whether **c** lies in the Voronoi region of the interior of `e`.
    fn edge_active(&self, e: &Edge, c: &Vector3<f64>) -> bool {
        !self.near_end(e, e.ends[0], c)
            && !self.near_end(e, e.ends[1], c)
            && (e.sides.0..e.sides.1).all(|s| self.side_value(e, s, c) <= 0.0)
    }

    /// Whether **c** lies in the region of vertex `v`: λ ≤ τ on every edge
    /// at `v` (see [`VERTEX_REGION_SLACK`]).
    fn vertex_active(&self, v: u32, c: &Vector3<f64>) -> bool {
        self.vertex_edges[self.vertex_edge_start[v as usize] as usize
            ..self.vertex_edge_start[v as usize + 1] as usize]
            .iter()
            .all(|&ei| self.near_end(&self.edges[ei as usize], v, c))
    }

    fn face_contact(
        &self,
        f: usize,
        c: &Vector3<f64>,
        r: f64,
        reach: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    ) {
        let n = self.face_normals[f];
        let h = (c - self.vertices[self.faces[f][0] as usize]).dot(&n);
        if h.abs() >= reach {
            return;
        }
        if self.face_active(f, c) {
            emit(SurfaceContact {
                point: c - h * n,
                normal: if h < 0.0 { -n } else { n },
                overlap: r - h.abs(),
                feature: f as u32,
                curvature_radius: f64::INFINITY,
            });
            return;
        }
        let n_faces = self.faces.len() as u32;
        for &ei in &self.face_edges[f] {
            let e = &self.edges[ei as usize];
            if self.side_face[e.sides.0 as usize] != f as u32 || !self.edge_active(e, c) {
                continue;
            }
            // Projection onto the edge line, with a second pass removing the
            // rounding left along the edge so the normal is perpendicular to
            // it to working precision.
            let a = self.vertices[e.ends[0] as usize];
            let off = c - a - self.end_value(e, 0, c) * e.dir;
            let off = off - off.dot(&e.dir) * e.dir;
            self.point_contact(c - off, e.normal, n_faces + ei, c, r, reach, emit);
        }
        let base = n_faces + self.edges.len() as u32;
        for &v in &self.faces[f] {
            if self.vertex_owner[v as usize] == f as u32 && self.vertex_active(v, c) {
                let p = self.vertices[v as usize];
                self.point_contact(
                    p,
                    self.vertex_normals[v as usize],
                    base + v,
                    c,
                    r,
                    reach,
                    emit,
                );
            }
        }
    }

    /// Emits the contact with surface point `p` if within reach; `fallback`
    /// is the normal used when the centre lies exactly on `p`.
    #[allow(clippy::too_many_arguments)]
    fn point_contact(
        &self,
        p: Vector3<f64>,
        fallback: Vector3<f64>,
        feature: u32,
        c: &Vector3<f64>,
        r: f64,
        reach: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    ) {
        let d = c - p;
        let dist = d.norm();
        if dist < reach {
            emit(SurfaceContact {
                point: p,
                normal: if dist > 0.0 { d / dist } else { fallback },
                overlap: r - dist,
                feature,
                curvature_radius: f64::INFINITY,
            });
        }
    }
}

impl TriMesh {
    /// The first [`ORDER_BATCH`] contacts of the sphere in report order that
    /// come after `after`.
    fn ordered_batch(
        &self,
        c: &Vector3<f64>,
        r: f64,
        reach: f64,
        cells: &CellRange,
        after: Option<ReportKey>,
    ) -> OrderedBatch {
        let mut batch = OrderedBatch::default();
        let far = (reach + self.bvh.pad()).powi(2);
        self.bvh.for_each_near(c, reach, |f| {
            // Every contact point of a face lies on it, so a face farther
            // than reach (plus a pad far above rounding) reports nothing;
            // this skips most boxes that come near without the face.
            if self.distance_squared_at_least(f as usize, c) > far {
                return;
            }
            let Some(rank) = self.grid.rank(f, cells) else {
                return;
            };
            let mut place = 0u8;
            self.face_contact(f as usize, c, r, reach, &mut |contact| {
                let key = (rank, f, place);
                place += 1;
                if after.is_none_or(|a| key > a) {
                    batch.insert(key, contact);
                }
            });
        });
        batch
    }

    /// Whether contact `a` (report key `ka`) is dropped for contact `b`:
    /// their normals lie within the crease angle and `b` is deeper, or as
    /// deep and first in report order.
    #[inline]
    fn drops(&self, a: &SurfaceContact, ka: ReportKey, b: &SurfaceContact, kb: ReportKey) -> bool {
        let Some(cos) = self.crease_cos else {
            return false;
        };
        kb != ka
            && a.normal.dot(&b.normal) >= cos
            && (b.overlap > a.overlap || (b.overlap == a.overlap && kb < ka))
    }

    /// [`Self::drops`] against every contact of the sphere, for a sphere
    /// with more contacts than one batch holds.
    fn deeper_alike_anywhere(
        &self,
        c: &Vector3<f64>,
        r: f64,
        reach: f64,
        cells: &CellRange,
        key: ReportKey,
        contact: &SurfaceContact,
    ) -> bool {
        if self.crease_cos.is_none() {
            return false;
        }
        let mut found = false;
        self.bvh.for_each_near(c, reach, |f| {
            if found {
                return;
            }
            let Some(rank) = self.grid.rank(f, cells) else {
                return;
            };
            let mut place = 0u8;
            self.face_contact(f as usize, c, r, reach, &mut |other| {
                found |= self.drops(contact, key, &other, (rank, f, place));
                place += 1;
            });
        });
        found
    }

    /// A lower bound on the squared distance \[m²\] from **c** to face `f`:
    /// its plane distance squared plus the square of how far the projection
    /// of **c** lies outside the farthest of the face's edge lines.
    #[inline]
    fn distance_squared_at_least(&self, f: usize, c: &Vector3<f64>) -> f64 {
        let [a, b, d] = self.faces[f].map(|i| self.vertices[i as usize]);
        let n = self.face_normals[f];
        let h = (c - a).dot(&n);
        let mut outside = 0.0f64;
        for (p, q) in [(a, b), (b, d), (d, a)] {
            // In-plane perpendicular of edge p → q, pointing into the face.
            let t = n.cross(&(q - p));
            outside = outside.max(-(c - p).dot(&t) / t.norm());
        }
        h * h + outside * outside
    }
}

/// Up to [`ORDER_BATCH`] contacts with the smallest keys offered, sorted.
#[derive(Default)]
struct OrderedBatch {
    held: [Option<(ReportKey, SurfaceContact)>; ORDER_BATCH],
    len: usize,
    /// Whether a contact was offered that is not held.
    overflowed: bool,
}

impl OrderedBatch {
    fn insert(&mut self, key: ReportKey, contact: SurfaceContact) {
        let at = self.held[..self.len]
            .iter()
            .position(|h| h.is_some_and(|(k, _)| k > key))
            .unwrap_or(self.len);
        if self.len == ORDER_BATCH {
            self.overflowed = true;
            if at == ORDER_BATCH {
                return;
            }
        } else {
            self.len += 1;
        }
        self.held[at..self.len].rotate_right(1);
        self.held[at] = Some((key, contact));
    }

    fn held(&self) -> impl Iterator<Item = &(ReportKey, SurfaceContact)> {
        self.held[..self.len].iter().flatten()
    }
}

/// True if `f` repeats a vertex or has (near) zero area.
fn is_degenerate(vertices: &[Vector3<f64>], f: &[u32; 3]) -> bool {
    if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
        return true;
    }
    let [a, b, c] = f.map(|i| vertices[i as usize]);
    let longest = (b - a)
        .norm_squared()
        .max((c - b).norm_squared())
        .max((a - c).norm_squared());
    (b - a).cross(&(c - a)).norm() <= DEGENERATE_AREA_RATIO * longest
}

/// Merges points closer than `tol`; returns the merged points and, for every
/// input point, its index among them. A point merges with the first merged
/// point within `tol` found in the 27 cells of side `tol` around it (cells
/// in z, y, x order, each in the order its points were merged).
fn weld(points: &[Vector3<f64>], tol: f64) -> (Vec<Vector3<f64>>, Vec<u32>) {
    let mut merged: Vec<Vector3<f64>> = Vec::new();
    let mut map = Vec::with_capacity(points.len());
    let bits = |p: &Vector3<f64>| [p.x, p.y, p.z].map(|x| (x + 0.0).to_bits());
    // Merged points lie more than `tol` apart, so a point equal to one of
    // them is within `tol` of no other: the cell search would find it and
    // only it. That is the usual case (an STL file repeats a vertex for
    // every triangle around it), and one lookup settles it.
    let mut exact: HashMap<[u64; 3], u32> = HashMap::default();
    exact.reserve(points.len() / 4);
    if tol == 0.0 {
        for p in points {
            let id = *exact.entry(bits(p)).or_insert_with(|| {
                merged.push(*p);
                (merged.len() - 1) as u32
            });
            map.push(id);
        }
        return (merged, map);
    }
    let cell = |p: &Vector3<f64>| p.map(|x| (x / tol).floor() as i64);
    let mut buckets: HashMap<Vector3<i64>, Vec<u32>> = HashMap::default();
    for p in points {
        if let Some(&id) = exact.get(&bits(p)) {
            map.push(id);
            continue;
        }
        let key = cell(p);
        let mut found = None;
        'search: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let k = key + Vector3::new(dx, dy, dz);
                    if let Some(ids) = buckets.get(&k) {
                        if let Some(&id) = ids
                            .iter()
                            .find(|&&i| (merged[i as usize] - p).norm() <= tol)
                        {
                            found = Some(id);
                            break 'search;
                        }
                    }
                }
            }
        }
        let id = found.unwrap_or_else(|| {
            merged.push(*p);
            let id = (merged.len() - 1) as u32;
            buckets.entry(key).or_default().push(id);
            exact.insert(bits(p), id);
            id
        });
        map.push(id);
    }
    (merged, map)
}

impl Surface for TriMesh {
    /// Largest vertex distance from the body origin.
    fn bounding_radius(&self) -> f64 {
        self.bounding_radius
    }

    fn sphere_contacts(
        &self,
        c: &Vector3<f64>,
        r: f64,
        margin: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    ) {
        let reach = r + margin;
        // Also rejects a NaN reach.
        if reach.is_nan() || reach <= 0.0 {
            return;
        }
        // A centre that is not finite touches nothing (every region test
        // fails); the tree would visit every face to find that out.
        if !c.iter().all(|x| x.is_finite()) {
            return;
        }
        let ext = Vector3::repeat(reach);
        let Some(cells) = self.grid.query(&(c - ext), &(c + ext)) else {
            return;
        };
        let mut after = None;
        loop {
            let batch = self.ordered_batch(c, r, reach, &cells, after);
            for (key, contact) in batch.held() {
                let deeper_alike = if batch.overflowed || after.is_some() {
                    self.deeper_alike_anywhere(c, r, reach, &cells, *key, contact)
                } else {
                    batch
                        .held()
                        .any(|(k, other)| self.drops(contact, *key, other, *k))
                };
                if !deeper_alike {
                    emit(*contact);
                }
            }
            if !batch.overflowed {
                return;
            }
            after = batch.held().last().map(|(key, _)| *key);
        }
    }

    fn display_triangles(&self, out: &mut Vec<[Vector3<f64>; 3]>) {
        let v = &self.vertices;
        out.extend(
            self.faces
                .iter()
                .map(|f| [v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]]),
        );
    }
}

#[cfg(test)]
#[path = "trimesh_tests.rs"]
mod tests;
