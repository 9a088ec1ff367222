//! Bounding-volume hierarchy over a mesh's faces for fast ray casting.
//!
//! Build: binned surface-area heuristic (SAH) over triangle-box centroids,
//! up to [`SAH_BINS`] bins on each axis, leaves of at most [`MAX_LEAF`]
//! triangles. From depth [`SAH_DEPTH_LIMIT`] on the builder uses
//! object-median splits, so every leaf is shallower than [`MAX_DEPTH`] for
//! any input, which bounds the fixed-size traversal stack.
//!
//! Layout: a binary tree whose interior nodes are flattened depth-first into
//! one `Vec`; an interior left child is the next node, the right child's
//! index is stored. Each node holds the boxes of *both* its children, plane
//! by plane as `[left, right]` pairs, so one slab test covers both children
//! with packed arithmetic, and a leaf is just a triangle range referenced
//! from its parent. Triangles are stored in leaf order as `(v0, e1, e2)`
//! next to the mesh's original face index, so [`Hit::face`] is always the
//! mesh's own face index, whichever side is hit.
//!
//! Traversal: iterative with a fixed-size stack. The slab test uses a
//! precomputed inverse direction and is robust to zero direction
//! components (see [`RayPre`]); the child on the near side of the split
//! axis (by the sign of the ray direction) is visited first, the far one is
//! stacked with its entry distance and skipped on pop if a closer hit has
//! been found meanwhile; all box tests are clipped to the best `t` so far.
//! [`Bvh::occluded`] returns at the first hit.
//!
//! The triangle test performs exactly the same floating-point operations as
//! [`crate::geometry::raycast::intersect_triangle`] (on the same `e1 = b - a`
//! and `e2 = c - a`), so a face the BVH reports has bit-identical `t`, `u`,
//! `v` and `front` to the brute-force reference.

use crate::geometry::mesh::Mesh;
use crate::geometry::raycast::BARY_EPS;
use crate::geometry::raycast::{Hit, Ray};
use crate::math::Vec3;
use std::mem::MaybeUninit;

/// Largest number of SAH bins per axis (small nodes use fewer).
pub const SAH_BINS: usize = 16;
/// Largest number of triangles in a leaf.
pub const MAX_LEAF: usize = 4;
/// Depth from which the builder uses object-median splits instead of SAH.
pub const SAH_DEPTH_LIMIT: usize = 32;
/// Every leaf's depth (root = 0) is below this: `SAH_DEPTH_LIMIT` plus the
/// 30 halvings that take at most 2^32 triangles down to `MAX_LEAF`.
pub const MAX_DEPTH: usize = 64;
/// Traversal stack size. Every stacked entry is the far child of an
/// ancestor of the current node, so `MAX_DEPTH` entries suffice.
const STACK: usize = MAX_DEPTH;

/// SAH cost of one traversal step, relative to one triangle test.
const COST_TRAVERSAL: f64 = 1.0;

/// Widening of a box's exit distances that makes the slab test conservative
/// under rounding. Ize 2013 ("Robust BVH Ray Traversal") shows that scaling
/// the exit distance by 1 + 2 gamma(3) suffices; here the widening is folded
/// into the inverse direction used for exit planes, which adds a rounding,
/// so twice that is used.
const EXIT_WIDEN: f64 = 1.0 + 4.0 * gamma(3);

const fn gamma(n: i32) -> f64 {
    let e = f64::EPSILON * 0.5;
    (n as f64 * e) / (1.0 - n as f64 * e)
}

/// `max` with the semantics of SSE `maxsd a, b`: `b` unless `a > b`, so a
/// NaN in `a` (or `b`) yields `b`.
#[inline(always)]
fn vmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `min` with the semantics of SSE `minsd a, b`.
#[inline(always)]
fn vmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// A child of an interior node (or the root): interior node `index` if
/// `count == 0`, else the leaf of triangles `index .. index + count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ChildRef {
    index: u32,
    count: u32,
}

impl ChildRef {
    #[inline(always)]
    fn pack(self) -> u64 {
        (u64::from(self.count) << 32) | u64::from(self.index)
    }
    #[inline(always)]
    fn unpack(v: u64) -> ChildRef {
        ChildRef {
            index: v as u32,
            count: (v >> 32) as u32,
        }
    }
}

/// An interior node: 128 bytes, two cache lines.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Node {
    /// The children's boxes by plane: min x, min y, min z, max x, max y,
    /// max z, each as `[left, right]`.
    b: [[f64; 2]; 6],
    /// The children (`[left, right]`) as packed [`ChildRef`]s.
    child: [u64; 2],
    /// Split axis (0, 1, 2): the left child holds the lower centroids.
    axis: u32,
}

impl Node {
    #[inline(always)]
    fn child(&self, k: usize) -> ChildRef {
        ChildRef::unpack(self.child[k])
    }
}

/// A triangle in leaf order: `v0`, `e1 = v1 - v0`, `e2 = v2 - v0`.
#[derive(Debug, Clone, Copy)]
struct Tri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
}

/// Ray caster over one mesh.
#[derive(Debug, Clone)]
pub struct Bvh {
    mesh: Mesh,
    nodes: Vec<Node>,
    root: ChildRef,
    /// Bounds of everything: min x, y, z then max x, y, z.
    root_bounds: [f64; 6],
    tris: Vec<Tri>,
    /// Original face index of each triangle in `tris`.
    faces: Vec<u32>,
    depth: usize,
}

/// Per-ray constants for the slab test.
///
/// A zero direction component gives an infinite inverse. With the origin
/// strictly inside that slab the plane distances are -inf and +inf and the
/// axis does not restrict; outside, the slab is missed. With the origin
/// exactly on a plane `0 * inf = NaN`; the bounds are combined with
/// [`vmax`] / [`vmin`] (SSE max/min semantics) in an order in which a NaN
/// can only drop an axis's bound, widening the interval: never a false miss.
struct RayPre {
    o: [f64; 3],
    /// `1 / dir`, for entry planes.
    inv: [f64; 3],
    /// `EXIT_WIDEN / dir`, for exit planes.
    inv_far: [f64; 3],
    /// Bit `k` set where direction component `k` is negative (sign bit set,
    /// so -0.0 counts as negative, matching its inverse -inf).
    neg_bits: u32,
    /// Plane index (into `Node::b` or a 6-array of bounds) of the entry and
    /// exit plane on each axis: the min plane is entered first unless the
    /// direction is negative.
    near: [usize; 3],
    far: [usize; 3],
}

impl RayPre {
    #[inline(always)]
    fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let inv = [1.0 / d.x, 1.0 / d.y, 1.0 / d.z];
        let neg = [
            d.x.is_sign_negative() as usize,
            d.y.is_sign_negative() as usize,
            d.z.is_sign_negative() as usize,
        ];
        RayPre {
            o: [ray.origin.x, ray.origin.y, ray.origin.z],
            inv,
            inv_far: inv.map(|i| i * EXIT_WIDEN),
            neg_bits: (neg[0] | neg[1] << 1 | neg[2] << 2) as u32,
            near: [3 * neg[0], 1 + 3 * neg[1], 2 + 3 * neg[2]],
            far: [3 - 3 * neg[0], 4 - 3 * neg[1], 5 - 3 * neg[2]],
        }
    }

    /// Entry distance into the box `b` (min xyz, max xyz) within
    /// `[t_min, t_max]`, or `None` if the ray misses it there.
    #[inline(always)]
    fn hit_box(&self, b: &[f64; 6], t_min: f64, t_max: f64) -> Option<f64> {
        let mut t0 = t_min;
        let mut t1 = t_max;
        for k in 0..3 {
            t0 = vmax((b[self.near[k]] - self.o[k]) * self.inv[k], t0);
            t1 = vmin((b[self.far[k]] - self.o[k]) * self.inv_far[k], t1);
        }
        (t0 <= t1).then_some(t0)
    }

    /// Slab test of both children of `node` within `[t_min, t_max]`: a hit
    /// mask (bit 0 left, bit 1 right) and the entry distances. Portable
    /// version, bit-identical to the SSE2 one.
    #[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse2"))))]
    #[inline(always)]
    fn hit_children_portable(&self, node: &Node, t_min: f64, t_max: f64) -> (u32, [f64; 2]) {
        let mut tn = [[0.0; 2]; 3];
        let mut tf = [[0.0; 2]; 3];
        for k in 0..3 {
            let (n, f) = (node.b[self.near[k]], node.b[self.far[k]]);
            for l in 0..2 {
                tn[k][l] = (n[l] - self.o[k]) * self.inv[k];
                tf[k][l] = (f[l] - self.o[k]) * self.inv_far[k];
            }
        }
        let mut mask = 0;
        let mut t = [0.0; 2];
        for l in 0..2 {
            // A NaN in the first operand of vmax/vmin is ignored, one in the
            // second is passed on and then ignored by the next step (the
            // t_min/t_max operand is never NaN for a valid range), which
            // can only widen the interval.
            let t0 = vmax(vmax(tn[0][l], tn[1][l]), vmax(tn[2][l], t_min));
            let t1 = vmin(vmin(tf[0][l], tf[1][l]), vmin(tf[2][l], t_max));
            mask |= u32::from(t0 <= t1) << l;
            t[l] = t0;
        }
        (mask, t)
    }

    /// [`RayPre::hit_children_portable`] with SSE2, which x86_64 always has.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[inline(always)]
    fn hit_children(&self, node: &Node, t_min: f64, t_max: f64) -> (u32, [f64; 2]) {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is enabled at compile time (the cfg above); the loads
        // and the store access `[f64; 2]` arrays through valid pointers
        // without alignment requirements.
        unsafe {
            let mut tn = [_mm_setzero_pd(); 3];
            let mut tf = [_mm_setzero_pd(); 3];
            for k in 0..3 {
                let o = _mm_set1_pd(self.o[k]);
                let n = _mm_loadu_pd(node.b[self.near[k]].as_ptr());
                let f = _mm_loadu_pd(node.b[self.far[k]].as_ptr());
                tn[k] = _mm_mul_pd(_mm_sub_pd(n, o), _mm_set1_pd(self.inv[k]));
                tf[k] = _mm_mul_pd(_mm_sub_pd(f, o), _mm_set1_pd(self.inv_far[k]));
            }
            // maxpd/minpd: the same semantics as vmax/vmin.
            let t0 = _mm_max_pd(
                _mm_max_pd(tn[0], tn[1]),
                _mm_max_pd(tn[2], _mm_set1_pd(t_min)),
            );
            let t1 = _mm_min_pd(
                _mm_min_pd(tf[0], tf[1]),
                _mm_min_pd(tf[2], _mm_set1_pd(t_max)),
            );
            let mask = _mm_movemask_pd(_mm_cmple_pd(t0, t1)) as u32;
            let mut t = [0.0; 2];
            _mm_storeu_pd(t.as_mut_ptr(), t0);
            (mask, t)
        }
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    #[inline(always)]
    fn hit_children(&self, node: &Node, t_min: f64, t_max: f64) -> (u32, [f64; 2]) {
        self.hit_children_portable(node, t_min, t_max)
    }
}

/// Möller–Trumbore on precomputed edges. Must stay operation-for-operation
/// identical to `raycast::intersect_triangle`.
#[inline(always)]
fn intersect(tri: &Tri, o: Vec3, d: Vec3, t_min: f64, t_max: f64) -> Option<(f64, f64, f64, bool)> {
    let p = d.cross(tri.e2);
    let det = tri.e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri.v0;
    let u = s.dot(p) * inv;
    if !(-BARY_EPS..=1.0 + BARY_EPS).contains(&u) {
        return None;
    }
    let q = s.cross(tri.e1);
    let v = d.dot(q) * inv;
    if v < -BARY_EPS || u + v > 1.0 + BARY_EPS {
        return None;
    }
    let t = tri.e2.dot(q) * inv;
    if t > t_min && t < t_max {
        Some((t, u, v, det > 0.0))
    } else {
        None
    }
}

impl Bvh {
    /// Build the hierarchy over all faces of `mesh` (which is cloned).
    pub fn new(mesh: &Mesh) -> Self {
        Self::build(mesh, SAH_DEPTH_LIMIT)
    }

    fn build(mesh: &Mesh, sah_depth_limit: usize) -> Self {
        let n = mesh.face_count();
        let mut prims: Vec<PrimRef> = (0..n)
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                let lo = vmin3(vmin3(a, b), c);
                let hi = vmax3(vmax3(a, b), c);
                PrimRef {
                    lo,
                    hi,
                    c: (lo + hi) * 0.5,
                    face: f as u32,
                }
            })
            .collect();
        let mut builder = Builder {
            nodes: Vec::with_capacity(n / 2 + 1),
            sah_depth_limit: sah_depth_limit.min(SAH_DEPTH_LIMIT),
            depth: 0,
        };
        let (bounds, root) = builder.build(&mut prims, 0, 0);
        debug_assert!(builder.depth < MAX_DEPTH);
        let faces: Vec<u32> = prims.iter().map(|p| p.face).collect();
        let tris = faces
            .iter()
            .map(|&f| {
                let [a, b, c] = mesh.triangle(f as usize);
                Tri {
                    v0: a,
                    e1: b - a,
                    e2: c - a,
                }
            })
            .collect();
        Bvh {
            mesh: mesh.clone(),
            nodes: builder.nodes,
            root,
            root_bounds: bounds.to_planes(),
            tris,
            faces,
            depth: builder.depth,
        }
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// Number of interior nodes (leaves are stored in their parents).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Depth of the deepest leaf (a mesh that is one leaf has depth 0).
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Bounds (min, max) of the whole mesh, metres.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let b = &self.root_bounds;
        (Vec3::new(b[0], b[1], b[2]), Vec3::new(b[3], b[4], b[5]))
    }

    /// Nearest hit with `0 < t < t_max`, on either side of a face.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        self.cast_range(ray, 0.0, t_max)
    }

    /// Nearest hit with `t_min < t < t_max`, on either side of a face.
    pub fn cast_range(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        self.traverse::<false>(ray, t_min, t_max)
            .map(|(t, i, u, v, front)| Hit {
                t,
                face: self.faces[i],
                u,
                v,
                front,
            })
    }

    /// Whether anything is hit with `0 < t < t_max`; stops at the first hit.
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        self.occluded_range(ray, 0.0, t_max)
    }

    /// Whether anything is hit with `t_min < t < t_max`.
    pub fn occluded_range(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        self.traverse::<true>(ray, t_min, t_max).is_some()
    }

    /// The nearest (or with `ANY`, the first found) hit as
    /// `(t, leaf-order triangle index, u, v, front)`.
    #[inline(always)]
    fn traverse<const ANY: bool>(
        &self,
        ray: &Ray,
        t_min: f64,
        t_max: f64,
    ) -> Option<(f64, usize, f64, f64, bool)> {
        let pre = RayPre::new(ray);
        pre.hit_box(&self.root_bounds, t_min, t_max)?;
        let (o, d) = (ray.origin, ray.dir);

        // Not zeroed (1 KiB per ray, a measurable share of short shadow
        // rays): only entries below `sp` are read, and each was written.
        let mut stack: [MaybeUninit<(u64, f64)>; STACK] = [MaybeUninit::uninit(); STACK];
        let mut sp = 0usize;
        let mut cur = self.root;
        let mut best_t = t_max;
        let mut best: Option<(f64, usize, f64, f64, bool)> = None;

        loop {
            if cur.count == 0 {
                let node = &self.nodes[cur.index as usize];
                let (mask, t) = pre.hit_children(node, t_min, best_t);
                let near = ((pre.neg_bits >> (node.axis & 3)) & 1) as usize;
                let far = near ^ 1;
                let hit_near = mask & (1 << near) != 0;
                let hit_far = mask & (1 << far) != 0;
                if hit_near {
                    if hit_far {
                        stack[sp].write((node.child[far], t[far]));
                        sp += 1;
                    }
                    cur = node.child(near);
                    continue;
                }
                if hit_far {
                    cur = node.child(far);
                    continue;
                }
            } else {
                let first = cur.index as usize;
                let last = first + cur.count as usize;
                for (i, tri) in self.tris[first..last].iter().enumerate() {
                    if let Some((t, u, v, front)) = intersect(tri, o, d, t_min, best_t) {
                        best = Some((t, first + i, u, v, front));
                        if ANY {
                            return best;
                        }
                        best_t = t;
                    }
                }
            }
            // Pop the next subtree still in front of the best hit.
            loop {
                if sp == 0 {
                    return best;
                }
                sp -= 1;
                // SAFETY: entry `sp` < the count pushed was written above.
                let (r, t) = unsafe { stack[sp].assume_init() };
                if t <= best_t {
                    cur = ChildRef::unpack(r);
                    break;
                }
            }
        }
    }
}

#[inline(always)]
fn vmin3(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(vmin(a.x, b.x), vmin(a.y, b.y), vmin(a.z, b.z))
}

#[inline(always)]
fn vmax3(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(vmax(a.x, b.x), vmax(a.y, b.y), vmax(a.z, b.z))
}

/// A triangle's box and box centroid during the build.
#[derive(Debug, Clone, Copy)]
struct PrimRef {
    lo: Vec3,
    hi: Vec3,
    c: Vec3,
    face: u32,
}

/// An axis-aligned box. Built only from finite vertices, so the NaN-blind
/// `vmin`/`vmax` are exact here.
#[derive(Debug, Clone, Copy)]
struct Aabb {
    lo: Vec3,
    hi: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        lo: Vec3::splat(f64::INFINITY),
        hi: Vec3::splat(f64::NEG_INFINITY),
    };
    #[inline(always)]
    fn grow(&mut self, lo: Vec3, hi: Vec3) {
        self.lo = vmin3(lo, self.lo);
        self.hi = vmax3(hi, self.hi);
    }
    #[inline(always)]
    fn union(self, o: Aabb) -> Aabb {
        Aabb {
            lo: vmin3(o.lo, self.lo),
            hi: vmax3(o.hi, self.hi),
        }
    }
    /// Half the surface area (the SAH only needs ratios).
    #[inline(always)]
    fn half_area(&self) -> f64 {
        let d = self.hi - self.lo;
        d.x * d.y + d.y * d.z + d.z * d.x
    }
    fn to_planes(self) -> [f64; 6] {
        [
            self.lo.x, self.lo.y, self.lo.z, self.hi.x, self.hi.y, self.hi.z,
        ]
    }
}

#[derive(Clone, Copy)]
struct Bin {
    bounds: Aabb,
    count: u32,
}

struct Builder {
    nodes: Vec<Node>,
    sah_depth_limit: usize,
    depth: usize,
}

/// Bin of centroid coordinate `c` among `nb` bins on an axis starting at
/// `lo`, `scale = nb / extent`. The saturating float-to-int cast and the
/// clamp keep it in range for any input (NaN and negatives go to bin 0).
#[inline(always)]
fn bin_of(c: f64, lo: f64, scale: f64, nb: usize) -> usize {
    (((c - lo) * scale) as usize).min(nb - 1)
}

/// How a node's primitives are divided.
enum Split {
    Leaf,
    /// The first `mid` primitives go left; `axis` orders near-far.
    At {
        axis: usize,
        mid: usize,
    },
}

impl Builder {
    /// Build the subtree over `prims` (which it reorders) at `depth`;
    /// `start` is the index of `prims[0]` in the full primitive array.
    /// Returns the subtree's bounds and reference.
    fn build(&mut self, prims: &mut [PrimRef], start: usize, depth: usize) -> (Aabb, ChildRef) {
        self.depth = self.depth.max(depth);
        let n = prims.len();
        let mut bounds = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for p in prims.iter() {
            bounds.grow(p.lo, p.hi);
            cb.grow(p.c, p.c);
        }
        let leaf = ChildRef {
            index: start as u32,
            count: n as u32,
        };
        let (axis, mid) = match self.choose_split(prims, &bounds, &cb, depth) {
            Split::Leaf => return (bounds, leaf),
            Split::At { axis, mid } => (axis, mid),
        };

        let node_idx = self.nodes.len();
        self.nodes.push(Node {
            b: [[0.0; 2]; 6],
            child: [0; 2],
            axis: axis as u32,
        });
        let (l, r) = prims.split_at_mut(mid);
        let (lb, lref) = self.build(l, start, depth + 1);
        let (rb, rref) = self.build(r, start + mid, depth + 1);
        let (lp, rp) = (lb.to_planes(), rb.to_planes());
        let node = &mut self.nodes[node_idx];
        for k in 0..6 {
            node.b[k] = [lp[k], rp[k]];
        }
        node.child = [lref.pack(), rref.pack()];
        (
            bounds,
            ChildRef {
                index: node_idx as u32,
                count: 0,
            },
        )
    }

    /// Decide how to divide `prims`, reordering them for the split. Never
    /// returns an empty side, and never a leaf of more than `MAX_LEAF`.
    fn choose_split(&self, prims: &mut [PrimRef], bounds: &Aabb, cb: &Aabb, depth: usize) -> Split {
        let n = prims.len();
        if n == 1 {
            return Split::Leaf;
        }
        if depth >= self.sah_depth_limit {
            if n <= MAX_LEAF {
                return Split::Leaf;
            }
            let (axis, mid) = median_split(prims, cb);
            return Split::At { axis, mid };
        }
        let nb = n.min(SAH_BINS);
        match sah_split(prims, bounds, cb, nb) {
            Some((axis, pos, cost)) => {
                if n <= MAX_LEAF && n as f64 <= cost {
                    return Split::Leaf;
                }
                let lo = cb.lo.axis(axis);
                let scale = nb as f64 / (cb.hi.axis(axis) - lo);
                let mid = partition(prims, |p| bin_of(p.c.axis(axis), lo, scale, nb) < pos);
                if mid == 0 || mid == n {
                    // Cannot happen (the bins were counted with the same
                    // formula), but never build an empty child.
                    Split::At { axis, mid: n / 2 }
                } else {
                    Split::At { axis, mid }
                }
            }
            // All centroids coincide: any division is as good as another.
            None if n <= MAX_LEAF => Split::Leaf,
            None => Split::At {
                axis: 0,
                mid: n / 2,
            },
        }
    }
}

/// Best binned-SAH split with `nb` bins per axis as `(axis, first bin of
/// the right side, cost)`, the cost in units of one triangle test (a leaf
/// costs `n`). `None` if the centroids coincide on every axis.
fn sah_split(
    prims: &[PrimRef],
    bounds: &Aabb,
    cb: &Aabb,
    nb: usize,
) -> Option<(usize, usize, f64)> {
    let empty = Bin {
        bounds: Aabb::EMPTY,
        count: 0,
    };
    let mut bins = [[empty; SAH_BINS]; 3];
    let lo = cb.lo.to_array();
    let ext = (cb.hi - cb.lo).to_array();
    let scale = ext.map(|e| if e > 0.0 { nb as f64 / e } else { 0.0 });
    for p in prims {
        let c = p.c.to_array();
        for a in 0..3 {
            let b = &mut bins[a][bin_of(c[a], lo[a], scale[a], nb)];
            b.bounds.grow(p.lo, p.hi);
            b.count += 1;
        }
    }
    let n = prims.len() as u32;
    let inv_area = 1.0 / bounds.half_area();
    let mut best: Option<(usize, usize, f64)> = None;
    for (a, bins) in bins.iter().enumerate() {
        if ext[a].is_nan() || ext[a] <= 0.0 {
            continue;
        }
        // Right-to-left sweep: area * count of bins [i, nb).
        let mut right_cost = [0.0f64; SAH_BINS];
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0u32;
        for i in (1..nb).rev() {
            acc = acc.union(bins[i].bounds);
            cnt += bins[i].count;
            right_cost[i] = acc.half_area() * f64::from(cnt);
        }
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0u32;
        for i in 1..nb {
            acc = acc.union(bins[i - 1].bounds);
            cnt += bins[i - 1].count;
            if cnt == 0 || cnt == n {
                continue;
            }
            let cost =
                COST_TRAVERSAL + (acc.half_area() * f64::from(cnt) + right_cost[i]) * inv_area;
            if cost.is_finite() && best.is_none_or(|(_, _, c)| cost < c) {
                best = Some((a, i, cost));
            }
        }
    }
    best
}

/// Split at the median centroid along the centroid bounds' widest axis.
fn median_split(prims: &mut [PrimRef], cb: &Aabb) -> (usize, usize) {
    let e = cb.hi - cb.lo;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let mid = prims.len() / 2;
    prims.select_nth_unstable_by(mid, |a, b| a.c.axis(axis).total_cmp(&b.c.axis(axis)));
    (axis, mid)
}

/// Reorder `prims` so those satisfying `left` come first; returns their count.
fn partition(prims: &mut [PrimRef], left: impl Fn(&PrimRef) -> bool) -> usize {
    let mut i = 0;
    let mut j = prims.len();
    while i < j {
        if left(&prims[i]) {
            i += 1;
        } else {
            j -= 1;
            prims.swap(i, j);
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::raycast::{cast_brute_force, intersect_triangle};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn mesh(vertices: Vec<Vec3>, faces: Vec<[i64; 3]>, name: &str) -> Mesh {
        Mesh::new(vertices, faces, name).unwrap()
    }

    fn unit_dir(rng: &mut ChaCha8Rng) -> Vec3 {
        loop {
            let d = Vec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let n2 = d.norm2();
            if n2 > 1e-4 && n2 <= 1.0 {
                return d.normalized();
            }
        }
    }

    fn rand_in(rng: &mut ChaCha8Rng, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            rng.gen_range(lo.x..hi.x),
            rng.gen_range(lo.y..hi.y),
            rng.gen_range(lo.z..hi.z),
        )
    }

    /// `n` random triangles with corners near random points in [-1, 1]^3.
    fn soup(n: usize, seed: u64) -> Mesh {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..n {
            let c = rand_in(&mut rng, Vec3::splat(-1.0), Vec3::splat(1.0));
            let s = rng.gen_range(0.02..0.3);
            for _ in 0..3 {
                v.push(c + rand_in(&mut rng, Vec3::splat(-s), Vec3::splat(s)));
            }
            let b = 3 * i as i64;
            f.push([b, b + 1, b + 2]);
        }
        mesh(v, f, "soup")
    }

    /// `nx` x `ny` cells over [-0.3, 0.3] x [-0.2, 0.2], random heights in
    /// [0, relief], two counter-clockwise (seen from +z) triangles a cell.
    fn heightfield(nx: usize, ny: usize, relief: f64, seed: u64) -> Mesh {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = Vec::with_capacity((nx + 1) * (ny + 1));
        for j in 0..=ny {
            for i in 0..=nx {
                v.push(Vec3::new(
                    -0.3 + 0.6 * i as f64 / nx as f64,
                    -0.2 + 0.4 * j as f64 / ny as f64,
                    rng.gen_range(0.0..relief),
                ));
            }
        }
        let id = |i: usize, j: usize| (j * (nx + 1) + i) as i64;
        let mut f = Vec::with_capacity(2 * nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        mesh(v, f, "heightfield")
    }

    /// The closed cube [-0.5, 0.5]^3, each side a `k` x `k` grid of quads,
    /// fronts facing outwards.
    fn cube(k: usize) -> Mesh {
        let mut v = Vec::new();
        let mut f = Vec::new();
        for axis in 0..3 {
            for s in [-0.5, 0.5] {
                let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
                let point = |i: usize, j: usize| {
                    let mut p = [0.0; 3];
                    p[axis] = s;
                    p[ua] = -0.5 + i as f64 / k as f64;
                    p[va] = -0.5 + j as f64 / k as f64;
                    Vec3::from_array(p)
                };
                let mut outward = [0.0; 3];
                outward[axis] = s;
                let outward = Vec3::from_array(outward);
                for j in 0..k {
                    for i in 0..k {
                        let q = [
                            point(i, j),
                            point(i + 1, j),
                            point(i + 1, j + 1),
                            point(i, j + 1),
                        ];
                        for t in [[0, 1, 2], [0, 2, 3]] {
                            let (a, mut b, mut c) = (q[t[0]], q[t[1]], q[t[2]]);
                            if (b - a).cross(c - a).dot(outward) < 0.0 {
                                std::mem::swap(&mut b, &mut c);
                            }
                            let base = v.len() as i64;
                            v.extend([a, b, c]);
                            f.push([base, base + 1, base + 2]);
                        }
                    }
                }
            }
        }
        mesh(v, f, "cube")
    }

    /// Brute-force nearest hit with `t_min < t < t_max`.
    fn brute_range(m: &Mesh, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let mut best = None;
        let mut tb = t_max;
        for f in 0..m.face_count() {
            let [a, b, c] = m.triangle(f);
            if let Some((t, u, v, front)) = intersect_triangle(ray, a, b, c, t_min, tb) {
                tb = t;
                best = Some(Hit {
                    t,
                    face: f as u32,
                    u,
                    v,
                    front,
                });
            }
        }
        best
    }

    #[derive(Default, Debug)]
    struct Tally {
        rays: usize,
        hits: usize,
        back_hits: usize,
        other_face: usize,
        /// Accept a different `front` when a different face is hit at the
        /// same t (only for rays aimed exactly through a vertex, where faces
        /// seen from both sides meet).
        lax_front: bool,
        errors: Vec<String>,
    }

    impl Tally {
        /// Compare `cast` and `occluded` with the brute-force reference.
        fn check(&mut self, bvh: &Bvh, ray: &Ray, t_max: f64) {
            let want = cast_brute_force(bvh.mesh(), ray, t_max);
            let got = bvh.cast(ray, t_max);
            self.compare(bvh.mesh(), ray, t_max, want, got);
            if bvh.occluded(ray, t_max) != want.is_some() {
                self.errors.push(format!(
                    "occluded disagrees: {ray:?} t_max {t_max}: want {want:?}"
                ));
            }
        }

        fn compare(
            &mut self,
            m: &Mesh,
            ray: &Ray,
            t_max: f64,
            want: Option<Hit>,
            got: Option<Hit>,
        ) {
            self.rays += 1;
            match (want, got) {
                (None, None) => {}
                (Some(w), Some(g)) => {
                    self.hits += 1;
                    self.back_hits += usize::from(!w.front);
                    let t_ok = (w.t - g.t).abs() <= 1e-9;
                    let (face_ok, front_ok) = if w.face == g.face {
                        // Same face: the arithmetic is identical.
                        (w == g, true)
                    } else {
                        // Another face at the same t: it must really be hit
                        // there, as reported.
                        self.other_face += 1;
                        let [a, b, c] = m.triangle(g.face as usize);
                        let real = intersect_triangle(ray, a, b, c, 0.0, f64::INFINITY)
                            == Some((g.t, g.u, g.v, g.front));
                        (real, w.front == g.front || self.lax_front)
                    };
                    if !(t_ok && face_ok && front_ok) {
                        self.errors
                            .push(format!("{ray:?} t_max {t_max}: want {w:?}, got {g:?}"));
                    }
                }
                _ => self
                    .errors
                    .push(format!("{ray:?} t_max {t_max}: want {want:?}, got {got:?}")),
            }
        }

        fn assert_ok(&self, min_hits: usize) {
            self.assert_ok_shared(min_hits, 1);
        }

        /// As `assert_ok`, allowing a hit on a different face (at the same
        /// t) for up to `max_other_pct` percent of the hits.
        fn assert_ok_shared(&self, min_hits: usize, max_other_pct: usize) {
            assert!(
                self.errors.is_empty(),
                "{} of {} rays disagree, first: {:#?}",
                self.errors.len(),
                self.rays,
                &self.errors[..self.errors.len().min(5)]
            );
            assert!(
                self.hits >= min_hits,
                "only {} of {} rays hit (wanted {min_hits})",
                self.hits,
                self.rays
            );
            // Rays through a shared edge are rare in random sampling.
            assert!(
                self.other_face * 100 <= max_other_pct * self.hits.max(100),
                "{self:?}"
            );
        }
    }

    /// Structural invariants of the flattened tree: every face exactly
    /// once, leaves of at most `MAX_LEAF` triangles in depth-first order,
    /// nodes numbered depth-first (so an interior left child is the next
    /// node), every box containing its triangles and lying inside its
    /// parent's box, the recorded depth.
    fn check_structure(bvh: &Bvh) {
        let n = bvh.mesh().face_count();
        assert_eq!(bvh.tris.len(), n);
        let mut seen = vec![false; n];
        for &f in &bvh.faces {
            assert!(
                !std::mem::replace(&mut seen[f as usize], true),
                "face {f} twice"
            );
        }
        assert!(bvh.depth() < MAX_DEPTH);

        struct Walk<'a> {
            bvh: &'a Bvh,
            next_node: usize,
            next_tri: usize,
            max_depth: usize,
        }
        impl Walk<'_> {
            fn visit(&mut self, r: ChildRef, b: [f64; 6], depth: usize) {
                if r.count == 0 {
                    assert_eq!(r.index as usize, self.next_node, "depth-first numbering");
                    self.next_node += 1;
                    let node = self.bvh.nodes[r.index as usize];
                    assert!(node.axis < 3);
                    for k in 0..2 {
                        let cb: [f64; 6] = std::array::from_fn(|p| node.b[p][k]);
                        for a in 0..3 {
                            assert!(
                                b[a] <= cb[a] && cb[a + 3] <= b[a + 3],
                                "child box inside parent"
                            );
                        }
                        self.visit(node.child(k), cb, depth + 1);
                    }
                } else {
                    assert!(r.count as usize <= MAX_LEAF);
                    assert_eq!(
                        r.index as usize, self.next_tri,
                        "leaves in depth-first order"
                    );
                    self.next_tri += r.count as usize;
                    self.max_depth = self.max_depth.max(depth);
                    for k in r.index as usize..self.next_tri {
                        for p in self.bvh.mesh().triangle(self.bvh.faces[k] as usize) {
                            for a in 0..3 {
                                assert!(
                                    b[a] <= p.axis(a) && p.axis(a) <= b[a + 3],
                                    "box holds its triangles"
                                );
                            }
                        }
                    }
                }
            }
        }
        let mut w = Walk {
            bvh,
            next_node: 0,
            next_tri: 0,
            max_depth: 0,
        };
        w.visit(bvh.root, bvh.root_bounds, 0);
        assert_eq!(w.next_node, bvh.nodes.len());
        assert_eq!(w.next_tri, n);
        assert_eq!(w.max_depth, bvh.depth());
        let (lo, hi) = bvh.mesh().bounds();
        assert_eq!(bvh.bounds(), (lo, hi));
    }

    #[test]
    fn packed_slab_test_matches_portable() {
        // The SSE2 path (on x86_64) against the portable one, bit for bit,
        // including zero direction components, origins on box planes,
        // flat boxes and infinite or empty ranges.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let grid = |rng: &mut ChaCha8Rng| f64::from(rng.gen_range(-3i32..=3)) * 0.25;
        let mut hits = 0;
        for i in 0..20_000 {
            let boxes: [[f64; 6]; 2] = std::array::from_fn(|_| {
                let mut bx = [0.0; 6];
                for a in 0..3 {
                    let (p, q) = (grid(&mut rng), grid(&mut rng));
                    bx[a] = p.min(q);
                    bx[a + 3] = p.max(q);
                }
                bx
            });
            let b = std::array::from_fn(|p| [boxes[0][p], boxes[1][p]]);
            let node = Node {
                b,
                child: [0; 2],
                axis: 0,
            };
            let o = Vec3::new(grid(&mut rng), grid(&mut rng), grid(&mut rng));
            let mut d = unit_dir(&mut rng);
            for a in 0..3 {
                if rng.gen_bool(0.3) {
                    let z = if rng.gen_bool(0.5) { 0.0 } else { -0.0 };
                    d = Vec3::from_array(std::array::from_fn(
                        |k| if k == a { z } else { d.axis(k) },
                    ));
                }
            }
            let pre = RayPre::new(&Ray::new(o, d));
            let (t_min, t_max) = match i % 3 {
                0 => (0.0, f64::INFINITY),
                1 => (rng.gen_range(0.0..1.0), rng.gen_range(0.0..2.0)),
                _ => (0.0, 0.0),
            };
            let (m1, t1) = pre.hit_children(&node, t_min, t_max);
            let (m2, t2) = pre.hit_children_portable(&node, t_min, t_max);
            assert_eq!(
                (m1, t1.map(f64::to_bits)),
                (m2, t2.map(f64::to_bits)),
                "{node:?} {o:?} {d:?}"
            );
            hits += m1.count_ones();
        }
        assert!(hits > 3_000, "{hits}");
    }

    #[test]
    fn random_soup_agrees_with_brute_force() {
        let m = soup(3000, 1);
        let bvh = Bvh::new(&m);
        check_structure(&bvh);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut tally = Tally::default();
        for i in 0..4000 {
            let o = rand_in(&mut rng, Vec3::splat(-1.5), Vec3::splat(1.5));
            let d = unit_dir(&mut rng);
            let t_max = if i % 3 == 0 {
                rng.gen_range(0.0..2.0)
            } else {
                f64::INFINITY
            };
            tally.check(&bvh, &Ray::new(o, d), t_max);
        }
        tally.assert_ok(1200);
        assert!(tally.back_hits > 500, "{tally:?}");
    }

    #[test]
    fn heightfield_agrees_with_brute_force() {
        let m = heightfield(200, 120, 0.03, 3);
        assert_eq!(m.face_count(), 48_000);
        let bvh = Bvh::new(&m);
        check_structure(&bvh);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut tally = Tally::default();
        // From above, looking down with a tilt of up to ~45 degrees.
        for _ in 0..1500 {
            let o = rand_in(
                &mut rng,
                Vec3::new(-0.35, -0.25, 0.05),
                Vec3::new(0.35, 0.25, 0.3),
            );
            let d =
                Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), -1.0).normalized();
            tally.check(&bvh, &Ray::new(o, d), f64::INFINITY);
        }
        // Random origins and directions, some grazing the relief.
        for _ in 0..1500 {
            let o = rand_in(
                &mut rng,
                Vec3::new(-0.4, -0.3, -0.05),
                Vec3::new(0.4, 0.3, 0.08),
            );
            tally.check(&bvh, &Ray::new(o, unit_dir(&mut rng)), f64::INFINITY);
        }
        // From below: every hit is a back-face hit.
        let (hits_before, back_before) = (tally.hits, tally.back_hits);
        for _ in 0..500 {
            let o = rand_in(
                &mut rng,
                Vec3::new(-0.29, -0.19, -0.2),
                Vec3::new(0.29, 0.19, -0.1),
            );
            let d = Vec3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), 1.0).normalized();
            tally.check(&bvh, &Ray::new(o, d), f64::INFINITY);
        }
        let hits_below = tally.hits - hits_before;
        assert!(hits_below > 400, "{tally:?}");
        assert_eq!(tally.back_hits - back_before, hits_below);
        tally.assert_ok(1400);
    }

    #[test]
    fn vertical_rays_through_vertices_and_edges() {
        // Exactly vertical rays (two zero direction components) whose origins
        // lie exactly on node box planes: the 0 * inf = NaN case.
        let m = heightfield(40, 30, 0.03, 5);
        let bvh = Bvh::new(&m);
        let mut tally = Tally {
            lax_front: true,
            ..Tally::default()
        };
        let verts = m.vertices();
        for (i, p) in verts.iter().enumerate() {
            for dir in [-Vec3::Z, Vec3::new(0.0, -0.0, -1.0)] {
                tally.check(
                    &bvh,
                    &Ray::new(Vec3::new(p.x, p.y, 0.2), dir),
                    f64::INFINITY,
                );
            }
            let q = verts[(i + 1) % verts.len()];
            let mid = (*p + q) * 0.5;
            tally.check(&bvh, &Ray::new(Vec3::new(mid.x, mid.y, 0.2), -Vec3::Z), 1.0);
            tally.check(&bvh, &Ray::new(Vec3::new(p.x, p.y, -0.2), Vec3::Z), 1.0);
        }
        // Horizontal rays along grid lines, inside the relief, and at the
        // exact height of a vertex (a box plane, so the NaN is on z) aimed
        // through that vertex.
        for p in verts.iter().step_by(3) {
            for dir in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y] {
                tally.check(
                    &bvh,
                    &Ray::new(Vec3::new(p.x, p.y, 0.015), dir),
                    f64::INFINITY,
                );
                tally.check(&bvh, &Ray::new(*p - dir * 0.5, dir), f64::INFINITY);
            }
        }
        // Rays through vertices and edges hit several faces at one t.
        tally.assert_ok_shared(verts.len() * 3, 100);
        // Every vertical ray inside the field hits.
        assert!(tally.hits >= verts.len() * 4, "{tally:?}");
    }

    #[test]
    fn closed_cube_from_inside_hits_back_faces() {
        let m = cube(8);
        let bvh = Bvh::new(&m);
        check_structure(&bvh);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut tally = Tally::default();
        for _ in 0..3000 {
            let o = rand_in(&mut rng, Vec3::splat(-0.45), Vec3::splat(0.45));
            let ray = Ray::new(o, unit_dir(&mut rng));
            tally.check(&bvh, &ray, f64::INFINITY);
            let h = bvh
                .cast(&ray, f64::INFINITY)
                .expect("a closed cube is always hit from inside");
            assert!(!h.front);
            // The reported face is the one actually hit: the hit point lies on
            // it and the ray leaves through its front side.
            let [a, b, c] = m.triangle(h.face as usize);
            let p = a * (1.0 - h.u - h.v) + b * h.u + c * h.v;
            assert!((p - ray.at(h.t)).norm() < 1e-12);
            assert!(m.normals()[h.face as usize].dot(ray.dir) > 0.0);
        }
        for _ in 0..1000 {
            let o = rand_in(&mut rng, Vec3::splat(-2.0), Vec3::splat(2.0));
            let d = (rand_in(&mut rng, Vec3::splat(-0.6), Vec3::splat(0.6)) - o).normalized();
            tally.check(&bvh, &Ray::new(o, d), f64::INFINITY);
        }
        assert!(tally.back_hits >= 3000);
        tally.assert_ok(3500);
    }

    #[test]
    fn back_face_hit_reports_original_index() {
        // Many faces so the leaf order differs from the mesh order; hit one
        // specific face from behind and from the front.
        let m = soup(500, 7).merged(&mesh(
            vec![
                Vec3::new(5.0, -1.0, -1.0),
                Vec3::new(5.0, 1.0, -1.0),
                Vec3::new(5.0, 0.0, 1.0),
            ],
            vec![[0, 1, 2]],
            "wall",
        ));
        let wall = 500u32;
        assert!(m.normals()[wall as usize].x > 0.99);
        let bvh = Bvh::new(&m);
        assert!(
            bvh.faces.iter().enumerate().any(|(i, &f)| f as usize != i),
            "the leaf order is not the mesh order"
        );
        let from_behind = Ray::new(Vec3::new(3.0, 0.0, 0.0), Vec3::X);
        let h = bvh.cast(&from_behind, 10.0).unwrap();
        assert_eq!((h.face, h.front), (wall, false));
        assert!((h.t - 2.0).abs() < 1e-12);
        let from_front = Ray::new(Vec3::new(7.0, 0.0, 0.0), -Vec3::X);
        let h = bvh.cast(&from_front, 10.0).unwrap();
        assert_eq!((h.face, h.front), (wall, true));
        assert!(bvh.occluded(&from_behind, 2.5) && !bvh.occluded(&from_behind, 1.5));
    }

    // long: one test table of degenerate layouts (a single triangle, coplanar, shared centroids, duplicates), each checked the same way
    #[test]
    fn degenerate_layouts_never_panic_and_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut meshes = Vec::new();
        // A single triangle.
        meshes.push(mesh(
            vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
            "one",
        ));
        // All triangles coplanar (z = 0), zero-thickness boxes. They
        // overlap, so all face +z: where two are hit at the same t, `front`
        // must still agree.
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..400 {
            let c = rand_in(
                &mut rng,
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 1e-300),
            );
            let mut p = [Vec3::ZERO; 3];
            for q in &mut p {
                let d = rand_in(&mut rng, Vec3::splat(-0.1), Vec3::splat(0.1));
                *q = Vec3::new(c.x + d.x, c.y + d.y, 0.0);
            }
            if (p[1] - p[0]).cross(p[2] - p[0]).z < 0.0 {
                p.swap(1, 2);
            }
            v.extend(p);
            f.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        meshes.push(mesh(v, f, "coplanar"));
        // All centroids identical along x: triangles in x-symmetric pairs
        // around x = 0 ... and, below, identical in every axis.
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..300 {
            let (y, z) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            let w = rng.gen_range(0.05..0.5);
            v.extend([
                Vec3::new(-w, y, z),
                Vec3::new(w, y + 0.1, z),
                Vec3::new(0.0, y - 0.05, z + 0.2),
            ]);
            f.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        meshes.push(mesh(v, f, "same-x"));
        // 200 triangles sharing one centroid (rotated copies), plus 50 exact
        // duplicates of one triangle.
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..250i64 {
            let ang = if i < 200 { i as f64 * 0.0314 } else { 0.0 };
            let (s, c) = ang.sin_cos();
            let rot = |x: f64, y: f64| {
                Vec3::new(c * x - s * y, s * x + c * y, 0.01 * (i % 7) as f64 - 0.03)
            };
            let pts = [rot(1.0, 0.0), rot(-0.5, 0.8), rot(-0.5, -0.8)];
            let centroid = (pts[0] + pts[1] + pts[2]) / 3.0;
            v.extend(pts.map(|p| Vec3::new(p.x - centroid.x, p.y - centroid.y, p.z)));
            f.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        meshes.push(mesh(v, f, "same-centroid"));

        for m in &meshes {
            let bvh = Bvh::new(m);
            check_structure(&bvh);
            let (lo, hi) = m.bounds();
            let (lo, hi) = (lo - Vec3::splat(0.5), hi + Vec3::splat(0.5));
            let mut tally = Tally::default();
            for i in 0..1500 {
                let o = rand_in(&mut rng, lo, hi);
                let d = match i % 4 {
                    0 => unit_dir(&mut rng),
                    // Straight at a random point of the mesh.
                    1 | 2 => {
                        let f = rng.gen_range(0..m.face_count());
                        (m.centroid(f) - o).normalized()
                    }
                    // Axis-aligned.
                    _ => [Vec3::X, -Vec3::Y, Vec3::Z, -Vec3::Z][rng.gen_range(0..4)],
                };
                tally.check(&bvh, &Ray::new(o, d), f64::INFINITY);
            }
            // Overlapping coplanar and duplicated triangles are hit at the
            // same t by several faces.
            tally.assert_ok_shared(300, 100);
        }
    }

    #[test]
    fn median_fallback_and_ranges_agree() {
        // Force object-median splits from the root and from depth 3.
        let m = soup(1500, 9);
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        for limit in [0, 3] {
            let bvh = Bvh::build(&m, limit);
            check_structure(&bvh);
            let mut tally = Tally::default();
            for _ in 0..1500 {
                let o = rand_in(&mut rng, Vec3::splat(-1.5), Vec3::splat(1.5));
                tally.check(&bvh, &Ray::new(o, unit_dir(&mut rng)), f64::INFINITY);
            }
            tally.assert_ok(400);
        }
        // cast_range / occluded_range honour t_min.
        let bvh = Bvh::new(&m);
        let mut tally = Tally::default();
        for _ in 0..2000 {
            let o = rand_in(&mut rng, Vec3::splat(-1.5), Vec3::splat(1.5));
            let ray = Ray::new(o, unit_dir(&mut rng));
            let (t0, t1) = (rng.gen_range(0.0..1.5), rng.gen_range(1.5..4.0));
            let want = brute_range(&m, &ray, t0, t1);
            tally.compare(&m, &ray, t1, want, bvh.cast_range(&ray, t0, t1));
            assert_eq!(bvh.occluded_range(&ray, t0, t1), want.is_some());
        }
        tally.assert_ok(300);
    }

    #[test]
    fn odd_rays_do_not_panic() {
        let m = cube(2);
        let bvh = Bvh::new(&m);
        let o = Vec3::splat(0.1);
        for d in [
            Vec3::ZERO,
            Vec3::splat(f64::NAN),
            Vec3::new(f64::INFINITY, 0.0, 0.0),
        ] {
            assert!(bvh.cast(&Ray::new(o, d), f64::INFINITY).is_none());
            assert!(!bvh.occluded(&Ray::new(o, d), f64::INFINITY));
        }
        let r = Ray::new(o, Vec3::X);
        assert!(bvh.cast(&r, f64::NAN).is_none() && bvh.cast(&r, -1.0).is_none());
        assert!(bvh.cast(&r, 0.0).is_none() && bvh.cast(&r, 0.41).is_some());
        let (lo, hi) = bvh.bounds();
        assert_eq!((lo, hi), m.bounds());
        assert!(bvh.node_count() > 1 && bvh.depth() > 0);
    }
}
