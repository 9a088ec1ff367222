//! The texture atlas: every mesh face laid out as a triangle in one texture
//! image at a fixed density of texels per square metre (paper, appendix A).
//!
//! Layout, in texel units (texel side `1 / sqrt(texels_per_m2)` metres):
//!
//! - each face is embedded isometrically (its true shape, scaled): the atlas
//!   preserves every face's edge lengths, angles and area up to the common
//!   scale;
//! - neighbouring faces that share an edge are paired greedily (longest
//!   shared edge first) and unfolded about that edge into one chart when the
//!   pair's bounding box is smaller than the two single boxes (a grid's two
//!   triangles per cell become one rectangle; the texture is continuous
//!   across the shared edge);
//! - each chart is rotated to its smallest bounding rectangle, padded by a
//!   gutter of `gutter_texels` on every side, rounded up to whole texels and
//!   packed into shelves of a square-ish image (any size, not necessarily a
//!   power of two);
//! - a texel belongs to the face whose UV triangle contains its centre (the
//!   first face of the chart on the shared edge); a face too small to contain
//!   any texel centre, when its whole chart has none, claims the texel under
//!   its centroid; every other texel of the chart box (the gutter) shows the
//!   value of the nearest owned texel of the same chart (breadth-first,
//!   8-connected), so bilinear sampling and the first mip level never bleed
//!   across charts.
//!
//! Coordinates: texel `(i, j)` (column, row; row 0 at the top of the image)
//! covers `[i, i + 1) x [j, j + 1)`, its centre is `(i + 0.5, j + 0.5)`.
//! Normalised OBJ texture coordinates are `u = x / width`, `v = 1 - y /
//! height` (OBJ's `v` runs up from the bottom row).

use std::collections::HashMap;
use std::collections::VecDeque;

use crate::geometry::Mesh;
use crate::math::Vec3;

/// Marks "no face" and "no texel" in the per-texel tables.
pub const NONE: u32 = u32::MAX;

/// What to do when the atlas at the requested density would exceed
/// [`AtlasOptions::max_side_texels`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverflowPolicy {
    /// Lower the density until the atlas fits (the density actually used is
    /// [`Atlas::texels_per_m2`], the requested one
    /// [`Atlas::requested_texels_per_m2`]).
    ReduceDensity,
    /// Fail with [`AtlasError::TooLarge`].
    Error,
}

/// How an atlas is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtlasOptions {
    /// Texel density R_min, texels per square metre of surface.
    pub texels_per_m2: f64,
    /// Padding around every chart, texels (at least 1: bilinear sampling
    /// reaches one texel beyond a triangle). Default 2.
    pub gutter_texels: u32,
    /// Largest allowed image side, texels. Default 4096.
    pub max_side_texels: u32,
    /// What to do when the image would be larger. Default
    /// [`OverflowPolicy::ReduceDensity`].
    pub overflow: OverflowPolicy,
    /// Pair neighbouring faces into charts (see the module docs). Default
    /// true.
    pub pair_faces: bool,
}

impl AtlasOptions {
    /// The defaults at the given density (texels per square metre).
    pub fn new(texels_per_m2: f64) -> Self {
        AtlasOptions {
            texels_per_m2,
            gutter_texels: 2,
            max_side_texels: 4096,
            overflow: OverflowPolicy::ReduceDensity,
            pair_faces: true,
        }
    }
}

/// Why an atlas could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AtlasError {
    #[error("atlas: texels_per_m2 must be a positive finite number, got {texels_per_m2}")]
    InvalidDensity { texels_per_m2: f64 },
    #[error("atlas: option {field}: {message}")]
    InvalidOption {
        field: &'static str,
        message: String,
    },
    #[error(
        "atlas: at {texels_per_m2:.4e} texels/m^2 the atlas would be {width} x {height} texels, \
         more than max_side_texels = {max_side}; lower the density or raise the limit"
    )]
    TooLarge {
        texels_per_m2: f64,
        width: u32,
        height: u32,
        max_side: u32,
    },
    #[error(
        "atlas: {faces} faces do not fit in {max_side} x {max_side} texels even at the smallest \
         density (each chart needs at least {min_chart_texels} texels with the gutter); \
         raise max_side_texels or simplify the mesh"
    )]
    TooManyFaces {
        faces: usize,
        max_side: u32,
        min_chart_texels: u64,
    },
}

/// One chart: one face, or two faces unfolded about their shared edge,
/// in an axis-aligned box of the atlas image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chart {
    /// Top-left texel of the box (column, row).
    pub x: u32,
    pub y: u32,
    /// Box size including the gutter, texels.
    pub width: u32,
    pub height: u32,
    /// The faces in the chart: `faces[1] == NONE` for a single face.
    pub faces: [u32; 2],
}

/// A texture atlas over a mesh. See the module docs for the layout and
/// coordinate conventions.
#[derive(Debug, Clone)]
pub struct Atlas {
    width: u32,
    height: u32,
    texels_per_m2: f64,
    requested_texels_per_m2: f64,
    gutter: u32,
    /// Per face: the 3D corners (metres), in the mesh's corner order.
    tris: Vec<[Vec3; 3]>,
    /// Per face: the UV corners in texel coordinates, same corner order.
    uv: Vec<[[f64; 2]; 3]>,
    face_chart: Vec<u32>,
    charts: Vec<Chart>,
    /// Per texel: the face owning it, or NONE.
    owner: Vec<u32>,
    /// Per texel: the owned texel whose value it shows, or NONE outside
    /// every chart.
    source: Vec<u32>,
    /// Owned texels of each face (CSR).
    face_start: Vec<u32>,
    face_texels: Vec<u32>,
}

/// A chart's layout before packing: texel-unit 2D corners relative to the
/// box's top-left corner, and the box size.
struct ChartShape {
    faces: [u32; 2],
    corners: [[[f64; 2]; 3]; 2],
    width: u32,
    height: u32,
}

fn sub2(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Twice the signed area of the 2D triangle.
fn signed_area2(t: &[[f64; 2]; 3]) -> f64 {
    cross2(sub2(t[1], t[0]), sub2(t[2], t[0]))
}

/// Barycentric coordinates of `p` in the 2D triangle `t`.
#[inline]
pub(crate) fn barycentric2(t: &[[f64; 2]; 3], p: [f64; 2]) -> [f64; 3] {
    let area = signed_area2(t);
    let b1 = cross2(sub2(p, t[0]), sub2(t[2], t[0])) / area;
    let b2 = cross2(sub2(t[1], t[0]), sub2(p, t[0])) / area;
    [1.0 - b1 - b2, b1, b2]
}

/// Lay out the points (texel units) rotated to their smallest bounding
/// rectangle (a side of that rectangle lies along a hull edge, so trying
/// every pairwise direction finds it), padded by `gutter` and centred in a
/// whole-texel box.
fn fit_box(points: &[[f64; 2]], gutter: u32) -> (Vec<[f64; 2]>, u32, u32) {
    let g = gutter as f64;
    let mut best: Option<(f64, f64, f64)> = None; // (box area, cos, sin)
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let d = sub2(points[j], points[i]);
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if len == 0.0 {
                continue;
            }
            let (c, s) = (d[0] / len, d[1] / len);
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in points {
                let r = [c * p[0] + s * p[1], -s * p[0] + c * p[1]];
                for k in 0..2 {
                    lo[k] = lo[k].min(r[k]);
                    hi[k] = hi[k].max(r[k]);
                }
            }
            let area = (hi[0] - lo[0] + 2.0 * g).ceil() * (hi[1] - lo[1] + 2.0 * g).ceil();
            if best.is_none_or(|b| area < b.0) {
                best = Some((area, c, s));
            }
        }
    }
    let (_, c, s) = best.unwrap_or((0.0, 1.0, 0.0));
    let rotated: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [c * p[0] + s * p[1], -s * p[0] + c * p[1]])
        .collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for r in &rotated {
        for k in 0..2 {
            lo[k] = lo[k].min(r[k]);
            hi[k] = hi[k].max(r[k]);
        }
    }
    let ext = [hi[0] - lo[0], hi[1] - lo[1]];
    let w = (ext[0] + 2.0 * g).ceil().max(1.0);
    let h = (ext[1] + 2.0 * g).ceil().max(1.0);
    let off = [0.5 * (w - ext[0]) - lo[0], 0.5 * (h - ext[1]) - lo[1]];
    let placed = rotated
        .iter()
        .map(|r| [r[0] + off[0], r[1] + off[1]])
        .collect();
    (placed, w as u32, h as u32)
}

/// A single face: corner `e` at the origin, corner `e + 1` along +x at the
/// edge's length, the third corner at positive y.
fn single_shape(face: u32, tri: &[Vec3; 3], scale: f64, gutter: u32) -> ChartShape {
    let pts = planar_triangle(tri, 0, scale, 1.0);
    let (placed, w, h) = fit_box(&pts, gutter);
    ChartShape {
        faces: [face, NONE],
        corners: [[placed[0], placed[1], placed[2]], [[0.0; 2]; 3]],
        width: w,
        height: h,
    }
}

/// The triangle's corners in 2D (texel units, mesh corner order) with the
/// edge from corner `e` to corner `e + 1` on the x axis starting at the
/// origin and the opposite corner on the side `side` (+1 or -1) of it.
fn planar_triangle(tri: &[Vec3; 3], e: usize, scale: f64, side: f64) -> Vec<[f64; 2]> {
    let a = tri[e] * scale;
    let b = tri[(e + 1) % 3] * scale;
    let c = tri[(e + 2) % 3] * scale;
    let ab = b - a;
    let len = ab.norm();
    let dir = ab / len;
    let ac = c - a;
    let p = ac.dot(dir);
    let h = (ac - dir * p).norm();
    let mut out = vec![[0.0; 2]; 3];
    out[e] = [0.0, 0.0];
    out[(e + 1) % 3] = [len, 0.0];
    out[(e + 2) % 3] = [p, side * h];
    out
}

/// Two faces sharing the edge (corner `ea` to `ea + 1` of face `a`, which
/// is corners `eb + 1` to `eb` or `eb` to `eb + 1` of face `b`), unfolded
/// about it: `a`'s third corner above the edge, `b`'s below.
#[allow(clippy::too_many_arguments)]
fn pair_shape(
    fa: u32,
    ta: &[Vec3; 3],
    ea: usize,
    fb: u32,
    tb: &[Vec3; 3],
    scale: f64,
    gutter: u32,
    shared: (u32, u32),
    vb: [u32; 3],
) -> ChartShape {
    let pa = planar_triangle(ta, ea, scale, 1.0);
    // b's corners: the shared vertices take a's positions, the third is
    // placed below the edge at its true distances.
    let s = ta[ea] * scale;
    let e = ta[(ea + 1) % 3] * scale;
    let dir = (e - s) / (e - s).norm();
    let mut pb = [[0.0; 2]; 3];
    for k in 0..3 {
        if vb[k] == shared.0 {
            pb[k] = pa[ea];
        } else if vb[k] == shared.1 {
            pb[k] = pa[(ea + 1) % 3];
        } else {
            let d = tb[k] * scale - s;
            let p = d.dot(dir);
            let h = (d - dir * p).norm();
            pb[k] = [p, -h];
        }
    }
    let all = [pa[0], pa[1], pa[2], pb[0], pb[1], pb[2]];
    let (placed, w, h) = fit_box(&all, gutter);
    ChartShape {
        faces: [fa, fb],
        corners: [
            [placed[0], placed[1], placed[2]],
            [placed[3], placed[4], placed[5]],
        ],
        width: w,
        height: h,
    }
}

/// Shelf packing of boxes `(w, h)` (sorted by decreasing height in
/// `order`) into rows of width `width`. Returns the top-left corners and the
/// total height.
fn shelf_pack(sizes: &[(u32, u32)], order: &[usize], width: u32) -> (Vec<(u32, u32)>, u64) {
    let mut pos = vec![(0u32, 0u32); sizes.len()];
    let (mut x, mut y, mut row_h) = (0u64, 0u64, 0u64);
    for &i in order {
        let (w, h) = (sizes[i].0 as u64, sizes[i].1 as u64);
        if x + w > width as u64 && x > 0 {
            y += row_h;
            x = 0;
            row_h = 0;
        }
        pos[i] = (x.min(u32::MAX as u64) as u32, y.min(u32::MAX as u64) as u32);
        x += w;
        row_h = row_h.max(h);
    }
    (pos, y + row_h)
}

/// Top-left corners of the boxes, and the image width and height.
type Packing = (Vec<(u32, u32)>, u64, u64);

/// Chart shapes and their top-left corners.
type Layout = (Vec<ChartShape>, Vec<(u32, u32)>);

/// Pack the boxes into a square-ish image: tries widths from the square
/// root of the total box area up to 1.6 times it and keeps the one with the
/// smallest longer side.
fn pack(sizes: &[(u32, u32)]) -> Packing {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| {
        sizes[b]
            .1
            .cmp(&sizes[a].1)
            .then(sizes[b].0.cmp(&sizes[a].0))
            .then(a.cmp(&b))
    });
    let total: f64 = sizes.iter().map(|&(w, h)| w as f64 * h as f64).sum();
    let max_w = sizes.iter().map(|s| s.0).max().unwrap_or(1) as f64;
    let base = total.sqrt().max(max_w);
    let mut best: Option<Packing> = None;
    for step in 0..13 {
        let width = (base * (1.0 + 0.05 * step as f64)).ceil().max(max_w);
        let width = width.min(u32::MAX as f64) as u32;
        let (pos, height) = shelf_pack(sizes, &order, width);
        let used_w = sizes
            .iter()
            .zip(&pos)
            .map(|(s, p)| p.0 as u64 + s.0 as u64)
            .max()
            .unwrap_or(1);
        let side = used_w.max(height);
        if best.as_ref().is_none_or(|b| side < b.1.max(b.2)) {
            best = Some((pos, used_w, height));
        }
    }
    best.expect("at least one packing was tried")
}

impl Atlas {
    /// Build an atlas at `texels_per_m2` with the default options
    /// ([`AtlasOptions::new`]).
    pub fn build(mesh: &Mesh, texels_per_m2: f64) -> Result<Atlas, AtlasError> {
        Atlas::build_with(mesh, &AtlasOptions::new(texels_per_m2))
    }

    /// Build an atlas with the given options.
    pub fn build_with(mesh: &Mesh, options: &AtlasOptions) -> Result<Atlas, AtlasError> {
        let density = options.texels_per_m2;
        if !(density.is_finite() && density > 0.0) {
            return Err(AtlasError::InvalidDensity {
                texels_per_m2: density,
            });
        }
        if options.gutter_texels == 0 {
            return Err(AtlasError::InvalidOption {
                field: "gutter_texels",
                message: "must be at least 1 (bilinear sampling reaches one texel beyond a face)"
                    .into(),
            });
        }
        let max_side = options.max_side_texels;
        if max_side < 1 + 2 * options.gutter_texels {
            return Err(AtlasError::InvalidOption {
                field: "max_side_texels",
                message: format!(
                    "{max_side} cannot hold even one chart with a gutter of {}",
                    options.gutter_texels
                ),
            });
        }
        // Every chart is at least (1 + 2g)^2 texels and holds at most two
        // faces: if even that does not fit, no density helps.
        let min_chart = (1 + 2 * options.gutter_texels as u64).pow(2);
        let min_charts = if options.pair_faces {
            mesh.face_count().div_ceil(2)
        } else {
            mesh.face_count()
        } as u64;
        if min_charts * min_chart > (max_side as u64).pow(2) {
            return Err(AtlasError::TooManyFaces {
                faces: mesh.face_count(),
                max_side,
                min_chart_texels: min_chart,
            });
        }
        let mut current = density;
        for _attempt in 0..40 {
            let (atlas_w, atlas_h, layout) = Self::layout(mesh, current, options);
            let side = atlas_w.max(atlas_h);
            if side <= max_side as u64 {
                return Ok(Self::finish(
                    mesh, current, density, options, atlas_w, atlas_h, layout,
                ));
            }
            if options.overflow == OverflowPolicy::Error {
                return Err(AtlasError::TooLarge {
                    texels_per_m2: current,
                    width: atlas_w.min(u32::MAX as u64) as u32,
                    height: atlas_h.min(u32::MAX as u64) as u32,
                    max_side,
                });
            }
            // The area of the charts scales with the density, the gutters
            // do not: shrink a little more than the ratio says.
            let ratio = max_side as f64 / side as f64;
            current *= (ratio * ratio * 0.97).min(0.97);
        }
        Err(AtlasError::TooManyFaces {
            faces: mesh.face_count(),
            max_side,
            min_chart_texels: min_chart,
        })
    }

    // long: the chart layout: one pass over the faces pairing each with its best neighbour across a shared edge, then the pack
    /// Chart shapes and their packing at `density`.
    fn layout(mesh: &Mesh, density: f64, options: &AtlasOptions) -> (u64, u64, Layout) {
        let scale = density.sqrt(); // texels per metre
        let g = options.gutter_texels;
        let n = mesh.face_count();
        let faces = mesh.faces();
        let mut singles: Vec<Option<ChartShape>> = (0..n)
            .map(|f| Some(single_shape(f as u32, &mesh.triangle(f), scale, g)))
            .collect();
        let mut shapes: Vec<ChartShape> = Vec::with_capacity(n);
        let mut paired = vec![false; n];
        let edge_faces: HashMap<(u32, u32), Vec<(u32, usize)>> = if options.pair_faces {
            let mut m: HashMap<(u32, u32), Vec<(u32, usize)>> = HashMap::with_capacity(2 * n);
            for (f, v) in faces.iter().enumerate() {
                for e in 0..3 {
                    let (a, b) = (v[e], v[(e + 1) % 3]);
                    m.entry((a.min(b), a.max(b)))
                        .or_default()
                        .push((f as u32, e));
                }
            }
            m
        } else {
            HashMap::new()
        };
        for f in 0..n {
            if paired[f] {
                continue;
            }
            let tri = mesh.triangle(f);
            let mut chosen: Option<ChartShape> = None;
            if options.pair_faces {
                let mut edges: Vec<usize> = (0..3).collect();
                let len = |e: usize| (tri[(e + 1) % 3] - tri[e]).norm();
                edges.sort_by(|&a, &b| len(b).total_cmp(&len(a)));
                for e in edges {
                    let v = faces[f];
                    let (a, b) = (v[e], v[(e + 1) % 3]);
                    let Some(list) = edge_faces.get(&(a.min(b), a.max(b))) else {
                        continue;
                    };
                    if list.len() != 2 {
                        continue; // boundary or non-manifold edge
                    }
                    let other = if list[0].0 as usize == f {
                        list[1].0
                    } else {
                        list[0].0
                    } as usize;
                    if other == f || paired[other] {
                        continue;
                    }
                    let shape = pair_shape(
                        f as u32,
                        &tri,
                        e,
                        other as u32,
                        &mesh.triangle(other),
                        scale,
                        g,
                        (a, b),
                        faces[other],
                    );
                    let area = |s: &ChartShape| s.width as u64 * s.height as u64;
                    let single_area = singles[f].as_ref().map_or(0, area)
                        + singles[other].as_ref().map_or(0, area);
                    if area(&shape) <= single_area && Self::pair_is_valid(&shape) {
                        paired[other] = true;
                        chosen = Some(shape);
                        break;
                    }
                }
            }
            paired[f] = true;
            let shape = match chosen {
                Some(s) => {
                    singles[s.faces[1] as usize] = None;
                    s
                }
                None => singles[f].take().expect("each face is laid out once"),
            };
            shapes.push(shape);
        }
        let sizes: Vec<(u32, u32)> = shapes.iter().map(|s| (s.width, s.height)).collect();
        let (pos, w, h) = pack(&sizes);
        (w, h, (shapes, pos))
    }

    /// The two unfolded triangles of a pair must lie on opposite sides of
    /// the shared edge (they always do when the edge is shared as laid out;
    /// this guards against degenerate input).
    fn pair_is_valid(shape: &ChartShape) -> bool {
        let a = signed_area2(&shape.corners[0]);
        let b = signed_area2(&shape.corners[1]);
        a.is_finite() && b.is_finite() && a != 0.0 && b != 0.0
    }

    // long: the atlas fill: one pass over the charts (own texels, breadth-first gutter) then the face-to-texel index; on the scan path, a split waits for an A/B on an idle machine
    #[allow(clippy::too_many_arguments)]
    fn finish(
        mesh: &Mesh,
        density: f64,
        requested: f64,
        options: &AtlasOptions,
        width: u64,
        height: u64,
        (shapes, pos): Layout,
    ) -> Atlas {
        let (w, h) = (width as usize, height as usize);
        let n = mesh.face_count();
        let mut uv = vec![[[0.0; 2]; 3]; n];
        let mut face_chart = vec![NONE; n];
        let mut charts = Vec::with_capacity(shapes.len());
        let mut owner = vec![NONE; w * h];
        let mut source = vec![NONE; w * h];
        let mut queue: VecDeque<u32> = VecDeque::new();
        for (ci, (shape, &(x, y))) in shapes.iter().zip(&pos).enumerate() {
            let chart = Chart {
                x,
                y,
                width: shape.width,
                height: shape.height,
                faces: shape.faces,
            };
            let (bx0, by0) = (x as usize, y as usize);
            let (bx1, by1) = (bx0 + shape.width as usize, by0 + shape.height as usize);
            let mut owned_any = false;
            for (slot, &face) in shape.faces.iter().enumerate() {
                if face == NONE {
                    continue;
                }
                let t = shape.corners[slot].map(|c| [c[0] + x as f64, c[1] + y as f64]);
                uv[face as usize] = t;
                face_chart[face as usize] = ci as u32;
                let area2 = signed_area2(&t);
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for c in &t {
                    for k in 0..2 {
                        lo[k] = lo[k].min(c[k]);
                        hi[k] = hi[k].max(c[k]);
                    }
                }
                let i0 = ((lo[0] - 0.5).floor().max(bx0 as f64)) as usize;
                let i1 = ((hi[0] - 0.5).ceil().min(bx1 as f64 - 1.0)) as usize;
                let j0 = ((lo[1] - 0.5).floor().max(by0 as f64)) as usize;
                let j1 = ((hi[1] - 0.5).ceil().min(by1 as f64 - 1.0)) as usize;
                // relative tolerance on the edge functions: centres exactly
                // on an edge belong to the first face that claims them.
                let eps = -1e-12 * area2.abs();
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let p = [i as f64 + 0.5, j as f64 + 0.5];
                        let inside = (0..3).all(|k| {
                            let a = t[k];
                            let b = t[(k + 1) % 3];
                            cross2(sub2(b, a), sub2(p, a)) * area2.signum() >= eps
                        });
                        let idx = j * w + i;
                        if inside && owner[idx] == NONE {
                            owner[idx] = face;
                            source[idx] = idx as u32;
                            queue.push_back(idx as u32);
                            owned_any = true;
                        }
                    }
                }
            }
            if !owned_any {
                // too small to contain a texel centre: the texel under the
                // first face's centroid
                let t = &uv[shape.faces[0] as usize];
                let cx = (t[0][0] + t[1][0] + t[2][0]) / 3.0;
                let cy = (t[0][1] + t[1][1] + t[2][1]) / 3.0;
                let i = (cx.floor() as usize).clamp(bx0, bx1 - 1);
                let j = (cy.floor() as usize).clamp(by0, by1 - 1);
                let idx = j * w + i;
                owner[idx] = shape.faces[0];
                source[idx] = idx as u32;
                queue.push_back(idx as u32);
            }
            // breadth-first fill of the rest of the box from the owned texels
            while let Some(cur) = queue.pop_front() {
                let (ci_, cj) = (cur as usize % w, cur as usize / w);
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (ni, nj) = (ci_ as i64 + di, cj as i64 + dj);
                        if ni < bx0 as i64
                            || nj < by0 as i64
                            || ni >= bx1 as i64
                            || nj >= by1 as i64
                        {
                            continue;
                        }
                        let nidx = nj as usize * w + ni as usize;
                        if source[nidx] == NONE {
                            source[nidx] = source[cur as usize];
                            queue.push_back(nidx as u32);
                        }
                    }
                }
            }
            charts.push(chart);
        }
        let mut face_start = vec![0u32; n + 1];
        for &o in &owner {
            if o != NONE {
                face_start[o as usize + 1] += 1;
            }
        }
        for f in 0..n {
            face_start[f + 1] += face_start[f];
        }
        let mut fill = face_start.clone();
        let mut face_texels = vec![0u32; face_start[n] as usize];
        for (t, &o) in owner.iter().enumerate() {
            if o != NONE {
                face_texels[fill[o as usize] as usize] = t as u32;
                fill[o as usize] += 1;
            }
        }
        Atlas {
            width: width as u32,
            height: height as u32,
            texels_per_m2: density,
            requested_texels_per_m2: requested,
            gutter: options.gutter_texels,
            tris: (0..n).map(|f| mesh.triangle(f)).collect(),
            uv,
            face_chart,
            charts,
            owner,
            source,
            face_start,
            face_texels,
        }
    }

    /// Image width, texels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height, texels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// `width * height`.
    pub fn texel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
    /// Density actually used, texels per square metre.
    pub fn texels_per_m2(&self) -> f64 {
        self.texels_per_m2
    }
    /// Density asked for (larger than [`Atlas::texels_per_m2`] when the
    /// atlas was reduced to fit), texels per square metre.
    pub fn requested_texels_per_m2(&self) -> f64 {
        self.requested_texels_per_m2
    }
    /// Side of one texel on the surface, metres.
    pub fn texel_size_m(&self) -> f64 {
        1.0 / self.texels_per_m2.sqrt()
    }
    /// Gutter around every chart, texels.
    pub fn gutter_texels(&self) -> u32 {
        self.gutter
    }
    /// Number of mesh faces the atlas was built for.
    pub fn face_count(&self) -> usize {
        self.uv.len()
    }
    /// The 3D corners of face `f` as the atlas was built (metres).
    pub fn triangle(&self, f: usize) -> [Vec3; 3] {
        self.tris[f]
    }
    /// UV corners of face `f` in texel coordinates (x right, y down from
    /// the image's top-left corner), in the mesh's corner order.
    pub fn uv_texels(&self, f: usize) -> [[f64; 2]; 3] {
        self.uv[f]
    }
    /// UV corners of face `f` as OBJ texture coordinates in [0, 1]^2:
    /// `u = x / width`, `v = 1 - y / height`.
    pub fn uv_normalized(&self, f: usize) -> [[f64; 2]; 3] {
        let (w, h) = (self.width as f64, self.height as f64);
        self.uv[f].map(|[x, y]| [x / w, 1.0 - y / h])
    }
    /// All charts.
    pub fn charts(&self) -> &[Chart] {
        &self.charts
    }
    /// Index of the chart holding face `f`.
    pub fn face_chart(&self, f: usize) -> usize {
        self.face_chart[f] as usize
    }
    /// The face owning texel `t` (row-major index), if any.
    pub fn owner(&self, t: usize) -> Option<u32> {
        let o = self.owner[t];
        (o != NONE).then_some(o)
    }
    /// The owned texel whose value texel `t` shows: itself if owned, the
    /// nearest owned texel of its chart for a gutter texel, `None` outside
    /// every chart.
    pub fn source(&self, t: usize) -> Option<u32> {
        let s = self.source[t];
        (s != NONE).then_some(s)
    }
    /// The texels owned by face `f` (row-major indices, increasing).
    pub fn face_texels(&self, f: usize) -> &[u32] {
        &self.face_texels[self.face_start[f] as usize..self.face_start[f + 1] as usize]
    }
    /// The owned texel that represents the point of face `f` with
    /// barycentric coordinates `(b1, b2)` (p = (1-b1-b2) v0 + b1 v1 + b2
    /// v2): the texel under its UV point, or that texel's source when it is
    /// a gutter texel.
    pub fn texel_at(&self, f: usize, b1: f64, b2: f64) -> u32 {
        let t = &self.uv[f];
        let b0 = 1.0 - b1 - b2;
        let x = b0 * t[0][0] + b1 * t[1][0] + b2 * t[2][0];
        let y = b0 * t[0][1] + b1 * t[1][1] + b2 * t[2][1];
        let c = &self.charts[self.face_chart[f] as usize];
        let i = (x.floor().max(c.x as f64) as u32).min(c.x + c.width - 1);
        let j = (y.floor().max(c.y as f64) as u32).min(c.y + c.height - 1);
        self.source[j as usize * self.width as usize + i as usize]
    }
    /// The surface point (metres) at the centre of owned texel `t`, with its
    /// face; `None` if the texel is not owned.
    pub fn texel_point(&self, t: usize) -> Option<(u32, Vec3)> {
        let f = self.owner(t)?;
        let p = [
            (t % self.width as usize) as f64 + 0.5,
            (t / self.width as usize) as f64 + 0.5,
        ];
        let b = barycentric2(&self.uv[f as usize], p);
        let v = &self.tris[f as usize];
        Some((f, v[0] * b[0] + v[1] * b[1] + v[2] * b[2]))
    }
    /// Expand per-texel values to a whole image: owned texels keep their
    /// value, gutter texels take their source's, texels outside every chart
    /// get `background`.
    pub fn fill_gutters(&self, values: &[f32], background: f32) -> Vec<f32> {
        self.source
            .iter()
            .map(|&s| {
                if s == NONE {
                    background
                } else {
                    values[s as usize]
                }
            })
            .collect()
    }
    /// An image of per-face values: every texel of a face's chart shows the
    /// value of the face owning its source, texels outside every chart get
    /// `background`. `per_face.len()` must be [`Atlas::face_count`].
    pub fn face_image(&self, per_face: &[f64], background: f32) -> Vec<f32> {
        self.source
            .iter()
            .map(|&s| {
                if s == NONE {
                    background
                } else {
                    per_face[self.owner[s as usize] as usize] as f32
                }
            })
            .collect()
    }
}
