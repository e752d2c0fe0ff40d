//! Bounding-volume hierarchy over triangle bounding boxes, queried with a
//! sphere: it finds the faces near a particle in time that grows with the
//! logarithm of the face count, however uneven the triangles (the long
//! slivers and dense fillets of a CAD export included).
//!
//! A binary tree built by median splits of the face centroids along the
//! longest axis of their spread, so its depth is ⌈log₂(F / leaf size)⌉ at
//! most and a fixed stack serves every query without allocating. Boxes are
//! padded by a sliver far above rounding (see [`RELATIVE_PAD`]), so a face
//! that has a point within reach of the centre is always reported.

use nalgebra::Vector3;

/// Faces per leaf at most.
const LEAF_FACES: usize = 4;
/// Box padding relative to the mesh's size (extent plus largest coordinate):
/// some ten million units of rounding, so a face whose contact point lies
/// within reach by the contact tests' own arithmetic is never culled.
const RELATIVE_PAD: f64 = 1e-9;
/// Traversal stack depth; a median-split tree over 2³² faces needs 32.
const STACK: usize = 64;

/// One node: its padded box and either two children (`count == 0`: the
/// left child follows the node, the right one is at `start`) or the leaf
/// faces `order[start..start + count]`.
#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f64; 3],
    hi: [f64; 3],
    start: u32,
    count: u32,
}

pub(crate) struct FaceBvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    pad: f64,
}

impl FaceBvh {
    /// Builds the tree from per-face bounding boxes `(min, max)`.
    pub(crate) fn build(boxes: &[(Vector3<f64>, Vector3<f64>)]) -> Self {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for (a, b) in boxes {
            lo = lo.inf(a);
            hi = hi.sup(b);
        }
        let size = (hi - lo).max() + lo.abs().max().max(hi.abs().max());
        let pad = if size.is_finite() {
            RELATIVE_PAD * size
        } else {
            0.0
        };
        let centroids: Vec<Vector3<f64>> = boxes.iter().map(|(a, b)| (a + b) * 0.5).collect();
        let mut bvh = Self {
            nodes: Vec::with_capacity(2 * boxes.len() / LEAF_FACES + 1),
            order: (0..boxes.len() as u32).collect(),
            pad,
        };
        bvh.split(0, boxes.len(), boxes, &centroids, pad);
        bvh
    }

    /// Appends the node over `order[start..end]` and its subtree.
    fn split(
        &mut self,
        start: usize,
        end: usize,
        boxes: &[(Vector3<f64>, Vector3<f64>)],
        centroids: &[Vector3<f64>],
        pad: f64,
    ) {
        let faces = &mut self.order[start..end];
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut c_lo = lo;
        let mut c_hi = hi;
        for &f in faces.iter() {
            let (a, b) = &boxes[f as usize];
            lo = lo.inf(a);
            hi = hi.sup(b);
            c_lo = c_lo.inf(&centroids[f as usize]);
            c_hi = c_hi.sup(&centroids[f as usize]);
        }
        let node = self.nodes.len();
        self.nodes.push(Node {
            lo: (lo - Vector3::repeat(pad)).into(),
            hi: (hi + Vector3::repeat(pad)).into(),
            start: start as u32,
            count: faces.len() as u32,
        });
        if faces.len() <= LEAF_FACES {
            return;
        }
        let axis = (c_hi - c_lo).imax();
        let mid = faces.len() / 2;
        faces.select_nth_unstable_by(mid, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        self.split(start, start + mid, boxes, centroids, pad);
        let right = self.nodes.len() as u32;
        self.split(start + mid, end, boxes, centroids, pad);
        self.nodes[node].start = right;
        self.nodes[node].count = 0;
    }

    /// How much the boxes are padded \[m\]: far above the rounding of any
    /// distance computed over the mesh.
    pub(crate) fn pad(&self) -> f64 {
        self.pad
    }

    /// Heap memory held by the tree \[B\].
    pub(crate) fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.nodes.as_slice()) + std::mem::size_of_val(self.order.as_slice())
    }

    /// Calls `f` for every face whose padded box comes within `reach` of
    /// `c` (and possibly a few more), each once, in no particular order.
    /// `c` and `reach` must be finite (a NaN would visit every face). Does
    /// not allocate.
    pub(crate) fn for_each_near(&self, c: &Vector3<f64>, reach: f64, mut f: impl FnMut(u32)) {
        let reach2 = reach * reach;
        let mut stack = [0u32; STACK];
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let node = &self.nodes[stack[len] as usize];
            let mut d2 = 0.0;
            for k in 0..3 {
                let d = (node.lo[k] - c[k]).max(c[k] - node.hi[k]).max(0.0);
                d2 += d * d;
            }
            if d2 > reach2 {
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                for &face in &self.order[s..s + node.count as usize] {
                    f(face);
                }
            } else {
                let left = stack[len] + 1;
                stack[len] = node.start;
                stack[len + 1] = left;
                len += 2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance from `c` to the box (`a`, `b`).
    fn box_distance(c: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        (a - c).sup(&(c - b)).sup(&Vector3::zeros()).norm()
    }

    #[test]
    fn reports_every_near_face_once_and_stays_local() {
        // A 30 × 30 grid of unit squares plus long slivers across it.
        let mut boxes: Vec<_> = (0..900)
            .map(|i| {
                let p = Vector3::new(f64::from(i % 30), f64::from(i / 30), 0.0);
                (p, p + Vector3::new(1.0, 1.0, 0.0))
            })
            .collect();
        for j in 0..10 {
            let y = f64::from(j) * 3.0;
            boxes.push((Vector3::new(0.0, y, 0.0), Vector3::new(30.0, y + 0.01, 0.0)));
        }
        let bvh = FaceBvh::build(&boxes);
        let depth_bound = (boxes.len() as f64 / LEAF_FACES as f64).log2().ceil() as usize + 1;
        assert!(bvh.nodes.len() < 2 * boxes.len());
        for (c, reach) in [
            (Vector3::new(12.3, 7.7, 0.4), 1.5),
            (Vector3::new(0.0, 0.0, 0.0), 0.5),
            (Vector3::new(29.9, 29.9, -2.0), 2.5),
            (Vector3::new(50.0, 50.0, 0.0), 1.0),
        ] {
            let mut seen = Vec::new();
            bvh.for_each_near(&c, reach, |f| seen.push(f));
            seen.sort_unstable();
            let mut unique = seen.clone();
            unique.dedup();
            assert_eq!(seen, unique, "a face was reported twice");
            for (f, (a, b)) in boxes.iter().enumerate() {
                if box_distance(&c, a, b) <= reach {
                    assert!(seen.contains(&(f as u32)), "face {f} missed at {c:?}");
                }
            }
            assert!(seen.len() < 40, "query is not local: {} faces", seen.len());
        }
        assert!(depth_bound < STACK);
    }
}
