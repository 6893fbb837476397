//! The pose prior: library poses in a common frame, the body's bone lengths, and a fast
//! nearest-neighbour index over their 2D projections at several yaws.
//!
//! Every library frame is made root-relative and turned about the vertical so the body faces +Z
//! (its lateral axis, hips plus shoulders, along +X); each keeps its performer's proportions, so a
//! hypothesis brings a whole plausible body (the mean bone lengths are kept for splitting strokes
//! at joints). A greedy farthest-point
//! subset of these poses, each seen from [`YAW_STEPS`] directions under orthographic projection, is
//! indexed by a coarse distance field of its normalised drawing (centroid at 0, RMS radius 1): the
//! drawing's own distance field finds the poses whose projection best fits it, over yaw and scale,
//! without knowing which stroke is which part (the "rough pose from stored examples" of JP4812063).
//! A larger farthest-point subset, which begins with the indexed one, scores a pose's likelihood:
//! the joint distance to its nearest library pose, found by an exact pruned search (the projection
//! bound of Friedman, Baskett & Shustek 1975, on the library's principal axes): the poses'
//! coordinates along the first few axes are held in a k-d tree ([`KdTree`]), and a branch or a
//! pose is skipped once those coordinates already put it farther than the best so far, as
//! (u·a − u·b)² ≤ |a − b|² for a unit u. Limb chains are scored part-wise: every frame's upper
//! and lower bone directions of each arm and leg in its torso frame (the right side mirrored onto
//! the left) form a second, farthest-point-thinned set, and a chain's likelihood is its distance to
//! the nearest of them (found in its own k-d tree, [`PosePrior::chain_distance`]) and their density there: a
//! Parzen window (Parzen 1962) over a coarser farthest-point set of [`MAX_DENSITY_POINTS`] centres,
//! each weighted by the share of the library's chains nearest it ([`PosePrior::chain_density`]).

use ekonte_motion::{Joint, JointPositions, Skeleton, JOINT_COUNT};
use nalgebra::{Rotation3, Vector2, Vector3};
use rayon::prelude::*;

/// Yaws at which every indexed pose is projected.
pub const YAW_STEPS: usize = 12;
/// Side of the distance-field grid of a normalised drawing.
pub const GRID: usize = 12;
/// The grid spans ±this many RMS radii about the drawing's centroid.
const GRID_HALF: f64 = 2.4;
/// At most this many library poses are indexed: the starts are looked up among them. 1,200
/// (800 until session 28): over the bench's 20 runs labelled N-MPJPE 25.57 → 25.12 mm,
/// unlabelled 44.39 → 43.91 (every phase under 45), noisy 129.40 → 125.81, for about 2 % more
/// instructions; 1,600 read a little better still at about 5 % more.
pub const MAX_INDEXED_POSES: usize = 1200;

/// At most this many library poses score a reading's likelihood.
pub const MAX_LIBRARY_POSES: usize = 4000;
/// At most this many limb-chain configurations are kept per kind (arms, legs).
pub const MAX_CHAIN_POINTS: usize = 3000;
/// At most this many centres per kind carry the chains' density ([`PosePrior::chain_density`]).
pub const MAX_DENSITY_POINTS: usize = 400;
/// At most this many centres carry the legs' joint density ([`PosePrior::leg_pair_density`]).
pub const MAX_LEG_PAIR_POINTS: usize = 400;

/// The limb chains: (root, middle, end joint, side), left first; a right chain is mirrored onto the
/// left (x negated in its torso frame) so both sides share one set.
pub const CHAINS: [(Joint, Joint, Joint, f64); 4] = [
    (Joint::ShoulderL, Joint::ElbowL, Joint::WristL, 1.0),
    (Joint::ShoulderR, Joint::ElbowR, Joint::WristR, -1.0),
    (Joint::HipL, Joint::KneeL, Joint::AnkleL, 1.0),
    (Joint::HipR, Joint::KneeR, Joint::AnkleR, -1.0),
];

/// A limb chain's configuration: its upper and lower bone directions in its torso frame.
pub type ChainPoint = [f32; 6];

/// The torso frame a chain hangs from, as rows: x the body's own left (along the shoulders for
/// arms, the hips for legs, made perpendicular to y), y pelvis → neck, z = x × y forward.
fn torso_frame(p: &JointPositions, arms: bool) -> Option<[Vector3<f64>; 3]> {
    let y = p.get(Joint::Neck) - p.get(Joint::Pelvis);
    let y = y.try_normalize(1e-9)?;
    let lat = if arms {
        p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR)
    } else {
        p.get(Joint::HipL) - p.get(Joint::HipR)
    };
    let x = (lat - y * lat.dot(&y)).try_normalize(1e-9)?;
    Some([x, y, x.cross(&y)])
}

/// The configuration of chain `c` (an index into [`CHAINS`]) of a pose, in any frame.
pub fn chain_point(p: &JointPositions, c: usize) -> Option<ChainPoint> {
    let (root, mid, end, side) = CHAINS[c];
    let f = torso_frame(p, c < 2)?;
    let u = (p.get(mid) - p.get(root)).try_normalize(1e-9)?;
    let l = (p.get(end) - p.get(mid)).try_normalize(1e-9)?;
    let local = |v: Vector3<f64>| [side * f[0].dot(&v), f[1].dot(&v), f[2].dot(&v)];
    let (u, l) = (local(u), local(l));
    Some([
        u[0] as f32,
        u[1] as f32,
        u[2] as f32,
        l[0] as f32,
        l[1] as f32,
        l[2] as f32,
    ])
}

/// An exact nearest-neighbour index over points of `D` numbers: a k-d tree (Bentley 1975;
/// Friedman, Bentley & Finkel 1977), each node split at the median of its widest number, its
/// leaves holding at most [`KdTree::LEAF`] points, kept as the points' indices leaf by leaf.
#[derive(Clone, Debug)]
pub struct KdTree<T, const D: usize> {
    ids: Vec<u32>,
    nodes: Vec<TreeNode<T>>,
}

/// A number a [`KdTree`] can split on: `f32` or `f64` (`Default` is 0).
pub trait Coord:
    Copy
    + PartialOrd
    + Default
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::iter::Sum
{
}

impl Coord for f32 {}
impl Coord for f64 {}

#[derive(Clone, Copy, Debug)]
enum TreeNode<T> {
    /// `ids[start..end]`.
    Leaf { start: u32, end: u32 },
    /// Points whose number `dim` is below `at` go to `below`, the rest to `above`.
    Split {
        dim: u8,
        at: T,
        below: u32,
        above: u32,
    },
}

impl<T: Coord, const D: usize> KdTree<T, D> {
    pub const LEAF: usize = 8;

    fn of(points: &[[T; D]]) -> Self {
        let mut ids: Vec<u32> = (0..points.len() as u32).collect();
        let mut tree = KdTree {
            ids: Vec::new(),
            nodes: Vec::new(),
        };
        if !points.is_empty() {
            tree.build(points, &mut ids, 0);
        }
        tree.ids = ids;
        tree
    }

    /// Adds the subtree over `ids` (which start at `offset` in the stored order); its node's
    /// index.
    fn build(&mut self, points: &[[T; D]], ids: &mut [u32], offset: usize) -> u32 {
        let at = self.nodes.len() as u32;
        if ids.len() <= Self::LEAF {
            self.nodes.push(TreeNode::Leaf {
                start: offset as u32,
                end: (offset + ids.len()) as u32,
            });
            return at;
        }
        let order = |a: &T, b: &T| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal);
        let spread = |d: usize| {
            let first = points[ids[0] as usize][d];
            let (lo, hi) = ids
                .iter()
                .map(|&i| points[i as usize][d])
                .fold((first, first), |(lo, hi), x| {
                    (if x < lo { x } else { lo }, if x > hi { x } else { hi })
                });
            hi - lo
        };
        let dim = (0..D)
            .max_by(|&a, &b| order(&spread(a), &spread(b)))
            .unwrap_or(0);
        let mid = ids.len() / 2;
        ids.select_nth_unstable_by(mid, |&a, &b| {
            order(&points[a as usize][dim], &points[b as usize][dim])
        });
        let split = points[ids[mid] as usize][dim];
        // A placeholder, filled once both halves are built.
        self.nodes.push(TreeNode::Leaf { start: 0, end: 0 });
        let (lo, hi) = ids.split_at_mut(mid);
        let below = self.build(points, lo, offset);
        let above = self.build(points, hi, offset + mid);
        self.nodes[at as usize] = TreeNode::Split {
            dim: dim as u8,
            at: split,
            below,
            above,
        };
        at
    }

    /// Visits, nearest side first, every point of every leaf that may hold one within `best`
    /// (a squared distance, which `visit` lowers as it finds nearer points) of `q`: whatever the
    /// points' distance, so long as it is no less than the squared distance along these `D`
    /// numbers, the nearest is among those visited.
    fn search(&self, q: &[T; D], best: &mut T, mut visit: impl FnMut(usize, &mut T)) {
        self.search_slots(q, best, |slot, best| visit(self.ids[slot] as usize, best));
    }

    /// [`KdTree::search`] by slot: each point's place in the tree's leaf order, in which every
    /// leaf's points are consecutive (data kept in that order is read from memory in runs).
    fn search_slots(&self, q: &[T; D], best: &mut T, mut visit: impl FnMut(usize, &mut T)) {
        if self.nodes.is_empty() {
            return;
        }
        // (node, its squared distance from `q` as far as the splits above it tell, and how far
        // `q` is from it along each number). A node pops one entry and pushes two, so the stack
        // holds at most the tree's depth plus one (the median split keeps that under 64 for any
        // number of points). The distance adds the offsets along every number split on the way
        // down (Arya & Mount 1993), not only the last.
        let mut stack = [(0u32, T::default(), [T::default(); D]); 64];
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let (n, bound, offs) = stack[len];
            if bound >= *best {
                continue;
            }
            match self.nodes[n as usize] {
                TreeNode::Leaf { start, end } => {
                    for slot in start as usize..end as usize {
                        visit(slot, best);
                    }
                }
                TreeNode::Split {
                    dim,
                    at,
                    below,
                    above,
                } => {
                    let d = dim as usize;
                    let off = q[d] - at;
                    let (near, far) = if off < T::default() {
                        (below, above)
                    } else {
                        (above, below)
                    };
                    let mut far_offs = offs;
                    far_offs[d] = off * off;
                    // The far side first on the stack: the near one is searched first.
                    stack[len] = (far, far_offs.into_iter().sum(), far_offs);
                    stack[len + 1] = (near, bound, offs);
                    len += 2;
                }
            }
        }
    }
}

fn chain_sq<const D: usize>(a: &[f32; D], b: &[f32; D]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The root of [`chain_sq`], in double precision: a metric, ordering pairs exactly as the
/// single-precision square does (each distinct square keeps a distinct root).
fn chain_distance<const D: usize>(a: &[f32; D], b: &[f32; D]) -> f64 {
    f64::from(chain_sq(a, b)).sqrt()
}

/// The configuration of both legs together: the left leg's [`ChainPoint`] then the right's.
pub type LegPairPoint = [f32; 12];

/// The configuration of a pose's two legs together; `swapped` reads the right leg first (the
/// pose's mirror's legs). `None` when either leg is degenerate.
pub fn leg_pair_point(p: &JointPositions, swapped: bool) -> Option<LegPairPoint> {
    let (a, b) = if swapped { (3, 2) } else { (2, 3) };
    let (x, y) = (chain_point(p, a)?, chain_point(p, b)?);
    let mut v = [0f32; 12];
    v[..6].copy_from_slice(&x);
    v[6..].copy_from_slice(&y);
    Some(v)
}

/// Greedy farthest-point subset of chain configurations, with how many of `all` each one is the
/// nearest kept configuration of (its share of the library's frames: the density the subset
/// stands for).
fn farthest_chains<const D: usize>(all: &[[f32; D]], max: usize) -> (Vec<[f32; D]>, Vec<f32>) {
    if all.len() <= max {
        return (all.to_vec(), vec![1.0; all.len()]);
    }
    let (picks, owners) = farthest_first(all, max, chain_distance);
    let mut counts = vec![0f32; picks.len()];
    for o in owners {
        counts[o] += 1.0;
    }
    (picks.iter().map(|&i| all[i]).collect(), counts)
}

/// Greedy farthest-point sampling (Gonzalez 1985) of `all` under the metric `dist`, from its first
/// element: the first `max` picks' indices (each the element farthest from those picked before
/// it, the first of equals, so an element picked twice means nothing farther was left), and for
/// every element the pick nearest it (the first of equals), by its place among the picks.
///
/// The elements are kept in groups, one a pick, each the elements that pick is nearest, with the
/// farthest of them. A new pick is measured only against the groups it can take elements from,
/// in parallel: by the triangle inequality it takes nothing from a group whose pick is at least
/// twice the group's farthest distance from it, and every pick is at least the new pick's own
/// distance from it. Within a group it is measured only against the elements more than half its
/// distance from their pick. The margin on "twice" is far above rounding, so the answer is the
/// plain loop's to the last bit.
fn farthest_first<T: Sync>(
    all: &[T],
    max: usize,
    dist: impl Fn(&T, &T) -> f64 + Sync,
) -> (Vec<usize>, Vec<usize>) {
    const MARGIN: f64 = 2.0 * (1.0 + 1e-4);
    let Some(first) = all.first() else {
        return (Vec::new(), Vec::new());
    };
    // The farther of two (distance, index) pairs, the earlier of equals: the plain loop's choice.
    let farther = |a: (f64, usize), b: (f64, usize)| {
        if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
            b
        } else {
            a
        }
    };
    let farthest_of = |group: &[usize], near: &[f64]| {
        group.iter().map(|&i| (near[i], i)).fold((-1.0, 0), farther)
    };
    let mut near: Vec<f64> = all.par_iter().map(|p| dist(p, first)).collect();
    let mut picks = vec![0usize];
    let mut groups: Vec<Vec<usize>> = vec![(0..all.len()).collect()];
    let mut farthest: Vec<(f64, usize)> = vec![farthest_of(&groups[0], &near)];
    while picks.len() < max {
        let (reach, b) = farthest.iter().copied().fold((-1.0, 0), farther);
        let pick = &all[b];
        let taken: Vec<Vec<(usize, f64)>> = groups
            .par_iter_mut()
            .zip(farthest.par_iter_mut())
            .zip(picks.par_iter())
            .map(|((group, far), &c)| {
                if MARGIN * far.0 <= reach {
                    return Vec::new();
                }
                let apart = dist(&all[c], pick);
                if MARGIN * far.0 <= apart {
                    return Vec::new();
                }
                let mut out = Vec::new();
                group.retain(|&i| {
                    if apart < MARGIN * near[i] {
                        let e = dist(&all[i], pick);
                        if e < near[i] {
                            out.push((i, e));
                            return false;
                        }
                    }
                    true
                });
                if !out.is_empty() {
                    *far = farthest_of(group, &near);
                }
                out
            })
            .collect();
        picks.push(b);
        let mut group = Vec::new();
        for (i, e) in taken.into_iter().flatten() {
            near[i] = e;
            group.push(i);
        }
        farthest.push(farthest_of(&group, &near));
        groups.push(group);
    }
    // Each element's owner is the pick whose group holds it.
    let mut owners = vec![0usize; all.len()];
    for (k, group) in groups.iter().enumerate() {
        for &i in group {
            owners[i] = k;
        }
    }
    (picks, owners)
}

/// The centres of a kernel density over `D`-number configurations, a coordinate at a time,
/// with each centre's share of the library's frames (summing to 1): a greedy farthest-point
/// subset of the configurations, each standing for those it is the nearest kept one of.
#[derive(Clone, Debug)]
pub struct Centres<const D: usize> {
    pub coords: [Vec<f32>; D],
    pub shares: Vec<f32>,
}

impl<const D: usize> Centres<D> {
    /// At most `max` centres of `points`.
    fn of(points: &[[f32; D]], max: usize) -> Self {
        let (centres, counts) = farthest_chains(points, max);
        let total = counts.iter().sum::<f32>().max(1.0);
        Centres {
            coords: std::array::from_fn(|i| centres.iter().map(|c| c[i]).collect()),
            shares: counts.iter().map(|w| w / total).collect(),
        }
    }

    /// How many centres.
    pub fn len(&self) -> usize {
        self.shares.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shares.is_empty()
    }

    /// The density at `q` relative to the library spread evenly over the centres: ρ(q) =
    /// m Σᵢ wᵢ exp(−|q − qᵢ|² / 2h²) over the m centres qᵢ with their shares wᵢ (a Parzen
    /// window, Parzen 1962), centres beyond 3h left out. The squared distances are taken a
    /// coordinate at a time, a block of centres at once, and the kernel by `exp_neg`: the
    /// loops run several centres to a vector instruction.
    pub fn density(&self, q: &[f32; D], h: f64) -> f64 {
        const BLOCK: usize = 64;
        let inv = (1.0 / (2.0 * h * h)) as f32;
        let kernel = |di: f32, w: f32| {
            let x = di * inv;
            if x < 4.5 {
                w * exp_neg(x)
            } else {
                0.0
            }
        };
        // Eight running sums, so the additions need not wait on each other.
        let mut lanes = [0f32; 8];
        let mut d = [0f32; BLOCK];
        let n = self.len();
        for start in (0..n).step_by(BLOCK) {
            let end = (start + BLOCK).min(n);
            let d = &mut d[..end - start];
            d.fill(0.0);
            for (col, qi) in self.coords.iter().zip(q) {
                for (di, ci) in d.iter_mut().zip(&col[start..end]) {
                    *di += (ci - qi) * (ci - qi);
                }
            }
            let (dc, wc) = (d.chunks_exact(8), self.shares[start..end].chunks_exact(8));
            let (dr, wr) = (dc.remainder(), wc.remainder());
            for (dk, wk) in dc.zip(wc) {
                for l in 0..8 {
                    lanes[l] += kernel(dk[l], wk[l]);
                }
            }
            for (l, (&di, &w)) in dr.iter().zip(wr).enumerate() {
                lanes[l] += kernel(di, w);
            }
        }
        f64::from(lanes.iter().sum::<f32>()) * n as f64
    }
}

/// Why a prior could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PriorError {
    #[error("the pose prior needs at least one pose")]
    Empty,
    #[error("pose {0} of the prior has non-finite or degenerate joint positions")]
    BadPose(usize),
}

/// A 2D segment in "up" coordinates (x right, y up) for descriptors.
pub type Seg2 = (Vector2<f64>, Vector2<f64>);

/// The body segments drawn for a retrieval descriptor: the ten parts plus the clavicles and the
/// pelvis-to-hip pieces (so drawings with arms from the neck and legs from the pelvis look alike).
const DESCRIPTOR_BONES: [(Joint, Joint); 14] = [
    (Joint::Pelvis, Joint::Neck),
    (Joint::Neck, Joint::Head),
    (Joint::Neck, Joint::ShoulderL),
    (Joint::Neck, Joint::ShoulderR),
    (Joint::ShoulderL, Joint::ElbowL),
    (Joint::ElbowL, Joint::WristL),
    (Joint::ShoulderR, Joint::ElbowR),
    (Joint::ElbowR, Joint::WristR),
    (Joint::Pelvis, Joint::HipL),
    (Joint::Pelvis, Joint::HipR),
    (Joint::HipL, Joint::KneeL),
    (Joint::KneeL, Joint::AnkleL),
    (Joint::HipR, Joint::KneeR),
    (Joint::KneeR, Joint::AnkleR),
];

/// Length-weighted centroid and RMS radius of a set of 2D segments.
pub fn centroid_and_radius(segs: &[Seg2]) -> Option<(Vector2<f64>, f64)> {
    let total: f64 = segs.iter().map(|(a, b)| (b - a).norm()).sum();
    if total <= 1e-12 {
        return None;
    }
    let c = segs
        .iter()
        .map(|(a, b)| (a + b) / 2.0 * (b - a).norm())
        .sum::<Vector2<f64>>()
        / total;
    let m2: f64 = segs
        .iter()
        .map(|(a, b)| {
            let l = (b - a).norm();
            l * (((a + b) / 2.0 - c).norm_squared() + l * l / 12.0)
        })
        .sum();
    let r = (m2 / total).sqrt();
    (r > 1e-12).then_some((c, r))
}

/// The centre of the lattice's `g`-th cell along either axis, in normalised units.
fn lattice(g: usize) -> f64 {
    -GRID_HALF + (g as f64 + 0.5) * 2.0 * GRID_HALF / GRID as f64
}

/// The distance field of normalised segments on a GRID × GRID lattice.
///
/// Every indexed pose's views take one each (14,400 of the built-in prior's), so the lattice is
/// swept one segment at a time, each cell keeping its least squared distance and taking one
/// square root at the end: the same number to the bit as
/// [`crate::segments::point_segment_distance`]'s least over the segments (a square root is
/// monotonic and correctly rounded), in a loop the compiler runs in vector instructions.
pub fn distance_field(segs: &[Seg2], centre: &Vector2<f64>, radius: f64) -> [f32; GRID * GRID] {
    let (mut px, mut py) = ([0f64; GRID * GRID], [0f64; GRID * GRID]);
    for gy in 0..GRID {
        for gx in 0..GRID {
            px[gy * GRID + gx] = lattice(gx);
            py[gy * GRID + gx] = lattice(gy);
        }
    }
    let mut least = [f64::INFINITY; GRID * GRID];
    for (a, b) in segs {
        let (a, b) = ((a - centre) / radius, (b - centre) / radius);
        let d = b - a;
        let len2 = d.norm_squared();
        for ((best, &x), &y) in least.iter_mut().zip(&px).zip(&py) {
            let (ux, uy) = (x - a.x, y - a.y);
            let e2 = if len2 <= 0.0 {
                ux * ux + uy * uy
            } else {
                let t = ((ux * d.x + uy * d.y) / len2).clamp(0.0, 1.0);
                let (ex, ey) = (x - (a.x + d.x * t), y - (a.y + d.y * t));
                ex * ex + ey * ey
            };
            *best = best.min(e2);
        }
    }
    least.map(|e2| e2.sqrt().min(1.5) as f32)
}

/// One indexed view: a library pose turned by a yaw, projected orthographically.
#[derive(Clone, Debug)]
pub struct View {
    pub pose: usize,
    pub yaw: f64,
    /// Centroid and RMS radius of the view's descriptor segments, metres (x right, y up).
    pub centre: Vector2<f64>,
    pub radius: f64,
}

/// Views at once in a [`ViewFields`] block: one vector instruction's worth of single-precision
/// lanes, or two.
const VIEW_LANES: usize = 8;

/// The views' distance fields ([`distance_field`]) in blocks of `VIEW_LANES` (8) views, a cell at
/// a time: `blocks[b][cell][lane]` is view `VIEW_LANES · b + lane`'s. [`PosePrior::nearest_views`]
/// then sums every view of a block in its own lane, so the lanes' additions need not wait on each
/// other, and each view's sum is still taken cell by cell in order (the same number to the bit as
/// summing it alone). Lanes past the last view hold zeros.
#[derive(Clone, Debug, Default)]
pub struct ViewFields {
    blocks: Vec<[[f32; VIEW_LANES]; GRID * GRID]>,
    len: usize,
}

impl ViewFields {
    fn of(fields: &[[f32; GRID * GRID]]) -> Self {
        let blocks = fields
            .chunks(VIEW_LANES)
            .map(|chunk| {
                let mut block = [[0f32; VIEW_LANES]; GRID * GRID];
                for (lane, field) in chunk.iter().enumerate() {
                    for (cell, &x) in block.iter_mut().zip(field) {
                        cell[lane] = x;
                    }
                }
                block
            })
            .collect();
        ViewFields {
            blocks,
            len: fields.len(),
        }
    }

    /// View `i`'s distance field.
    pub fn field(&self, i: usize) -> [f32; GRID * GRID] {
        let block = &self.blocks[i / VIEW_LANES];
        std::array::from_fn(|cell| block[cell][i % VIEW_LANES])
    }

    /// Every view's squared distance from `field`, in the views' order.
    fn squared_distances(&self, field: &[f32; GRID * GRID]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.blocks.len() * VIEW_LANES);
        for block in &self.blocks {
            let mut sums = [0f32; VIEW_LANES];
            for (cell, &q) in block.iter().zip(field) {
                for (sum, &x) in sums.iter_mut().zip(cell) {
                    *sum += (x - q) * (x - q);
                }
            }
            out.extend_from_slice(&sums);
        }
        out.truncate(self.len);
        out
    }
}

/// Library poses as bone directions on one body, with a retrieval index.
#[derive(Clone, Debug)]
pub struct PosePrior {
    /// The one body every library pose is put on ([`TypicalBody::of`] the frames).
    pub body: TypicalBody,
    /// Indexed poses, canonical frame (pelvis at 0, facing +Z), with their own bone lengths.
    pub poses: Vec<JointPositions>,
    pub views: Vec<View>,
    /// The views' distance fields, in the views' order.
    pub view_fields: ViewFields,
    /// The poses a reading's likelihood is scored against ([`PosePrior::distance_to_library`]):
    /// a larger farthest-point subset than the index, which it starts with.
    pub library: Vec<JointPositions>,
    /// Arm and leg chain configurations of the library's frames ([`chain_point`]), both sides.
    pub arm_chains: Vec<ChainPoint>,
    pub leg_chains: Vec<ChainPoint>,
    /// The same configurations in a k-d tree, for [`PosePrior::chain_distance`].
    arm_chain_tree: KdTree<f32, 6>,
    leg_chain_tree: KdTree<f32, 6>,
    /// Each kept chain configuration's share of the library's chains (the frames it is the
    /// nearest kept configuration of; each set sums to 1): the density the thinned set stands for.
    pub arm_chain_weights: Vec<f32>,
    pub leg_chain_weights: Vec<f32>,
    /// Fewer, farther-apart arm and leg chain configurations with their shares of the library's
    /// chains (each set sums to 1): the centres of [`PosePrior::chain_density`].
    pub arm_density: Centres<6>,
    pub leg_density: Centres<6>,
    /// The same for both legs' configurations together (each frame counted as drawn and
    /// mirrored): the centres of [`PosePrior::leg_pair_density`].
    pub leg_pairs: Centres<12>,
    /// The library's principal axes ([`LIBRARY_AXES`] of them, unit vectors over the 45 joint
    /// coordinates), each library pose's coordinates along them (in the tree's leaf order), and
    /// those coordinates in a k-d tree: the bounds of [`PosePrior::nearest_in_library`]'s pruned
    /// search.
    library_axes: [[f64; 3 * JOINT_COUNT]; LIBRARY_AXES],
    library_coords: Vec<[f32; LIBRARY_AXES]>,
    library_tree: KdTree<f32, LIBRARY_AXES>,
    /// The library poses as that search reads them: single precision, joint by joint in
    /// [`LIBRARY_ORDER`], in the tree's leaf order (as `library_coords`), so that a leaf's poses
    /// are read from memory in one run (half the memory of the poses themselves; a search
    /// visits about a third of them, between look-ups that scan the index's views).
    library_points: Vec<[f32; 3 * JOINT_COUNT]>,
    /// Each library pose's slot in that order.
    library_slots: Vec<u32>,
    /// Each indexed pose's sums over all its joints of x, y, z, x², xz, z² and y²: the moments
    /// [`PosePrior::nearest_by_joints_among`] needs, less the joints a drawing lacks.
    pose_moments: Vec<Moments>,
    /// The indexed poses' coordinates a joint and an axis at a time (`[3 j + axis][pose]`), so the
    /// look-up's sums over the drawn joints run over many poses at once.
    pose_columns: Vec<Vec<f64>>,
}

/// A pose's sums of x, y, z, x², xz, z² and y² over some of its joints.
type Moments = [f64; 7];

/// The [`Moments`] of one joint position, counted `times` times (negative to take it out).
fn moments_of(p: &Vector3<f64>, times: f64) -> Moments {
    let (x, y, z) = (p.x, p.y, p.z);
    [x, y, z, x * x, x * z, z * z, y * y].map(|m| m * times)
}

fn add_moments(a: &mut Moments, b: &Moments) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

/// The turns [`PosePrior::nearest_by_joints_among`] tries: `steps` of them evenly over
/// `yaw` ± `spread`, or around the whole circle, none twice, when the spread is a half turn or
/// more.
fn look_up_yaws(yaw: f64, spread: f64, steps: usize) -> Vec<f64> {
    let full = spread >= std::f64::consts::PI;
    (0..steps.max(1))
        .map(|i| {
            if full {
                yaw + std::f64::consts::TAU * i as f64 / steps.max(1) as f64
            } else if steps <= 1 {
                yaw
            } else {
                yaw - spread + 2.0 * spread * i as f64 / (steps - 1) as f64
            }
        })
        .collect()
}

/// Principal axes of the library whose coordinates bound a pose's distance to each library pose.
const LIBRARY_AXES: usize = 8;

/// A pose's 45 joint coordinates along one axis.
fn along(axis: &[f64; 3 * JOINT_COUNT], p: &JointPositions) -> f64 {
    p.0.iter()
        .enumerate()
        .map(|(j, v)| axis[3 * j] * v.x + axis[3 * j + 1] * v.y + axis[3 * j + 2] * v.z)
        .sum()
}

/// The leading principal axes of a set of poses (their 45 joint coordinates, centred), by power
/// iteration with deflation: unit and mutually orthogonal. Any unit vector u bounds a distance
/// from below, (u·a − u·b)² ≤ |a − b|², so the axes only make the bound tight, never wrong.
fn principal_axes(poses: &[JointPositions]) -> [[f64; 3 * JOINT_COUNT]; LIBRARY_AXES] {
    let flat: Vec<[f64; 3 * JOINT_COUNT]> = poses
        .iter()
        .map(|p| {
            let mut x = [0.0; 3 * JOINT_COUNT];
            for (j, v) in p.0.iter().enumerate() {
                x[3 * j] = v.x;
                x[3 * j + 1] = v.y;
                x[3 * j + 2] = v.z;
            }
            x
        })
        .collect();
    leading_axes(&flat)
}

/// The `K` leading principal axes of some points in `D` dimensions (centred), by power iteration
/// with deflation: unit and mutually orthogonal (an axis is 0 where the points do not spread).
fn leading_axes<const D: usize, const K: usize>(points: &[[f64; D]]) -> [[f64; D]; K] {
    let n = points.len().max(1) as f64;
    let mut mean = [0.0; D];
    for p in points {
        for (m, x) in mean.iter_mut().zip(p) {
            *m += x / n;
        }
    }
    let mut cov = vec![[0.0; D]; D];
    for x in points {
        for a in 0..D {
            let da = x[a] - mean[a];
            for b in 0..D {
                cov[a][b] += da * (x[b] - mean[b]) / n;
            }
        }
    }
    let mut axes = [[0.0; D]; K];
    for k in 0..K {
        // A fixed, generic start; the earlier axes projected out at every step.
        let mut v = [0.0; D];
        for (i, x) in v.iter_mut().enumerate() {
            *x = 1.0 + 0.1 * i as f64;
        }
        for _ in 0..100 {
            let mut w = [0.0; D];
            for a in 0..D {
                w[a] = (0..D).map(|b| cov[a][b] * v[b]).sum();
            }
            for prev in axes.iter().take(k) {
                let d: f64 = w.iter().zip(prev).map(|(x, y)| x * y).sum();
                for (x, y) in w.iter_mut().zip(prev) {
                    *x -= d * y;
                }
            }
            let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm < 1e-12 {
                break;
            }
            v = w.map(|x| x / norm);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        axes[k] = if norm > 1e-9 {
            v.map(|x| x / norm)
        } else {
            [0.0; D]
        };
    }
    axes
}

/// The yaw that turns a pose so its lateral axis (own left) points along +X.
pub fn facing_yaw(p: &JointPositions) -> f64 {
    let lat = (p.get(Joint::HipL) - p.get(Joint::HipR))
        + (p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR));
    lat.z.atan2(lat.x)
}

/// Root-relative, turned to face +Z.
pub fn canonical(p: &JointPositions) -> JointPositions {
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), facing_yaw(p));
    let root = p.get(Joint::Pelvis);
    JointPositions(p.0.map(|x| r * (x - root)))
}

/// The same bone directions with new bone lengths, pelvis kept.
pub fn relength(p: &JointPositions, lengths: &[f64; JOINT_COUNT]) -> JointPositions {
    let mut out = JointPositions::zeros();
    out.set(Joint::Pelvis, p.get(Joint::Pelvis));
    for j in Joint::ALL.into_iter().skip(1) {
        let parent = j.parent().unwrap_or(Joint::Pelvis);
        let d = p.get(j) - p.get(parent);
        let n = d.norm();
        let dir = if n > 1e-9 { d / n } else { Vector3::y() };
        out.set(j, out.get(parent) + dir * lengths[j.index()]);
    }
    out
}

/// A pose turned about the vertical axis through the origin.
pub fn turned(p: &JointPositions, yaw: f64) -> JointPositions {
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
    JointPositions(p.0.map(|x| r * x))
}

/// Descriptor segments of a pose under orthographic projection (x, y), the head drawn out to where
/// a drawn head circle's centre would be.
pub fn view_segments(p: &JointPositions) -> Vec<Seg2> {
    DESCRIPTOR_BONES
        .iter()
        .map(|&(a, b)| {
            let pa = p.get(a);
            let mut pb = p.get(b);
            if b == Joint::Head {
                pb = pa + (pb - pa) * 2.0;
            }
            (pa.xy(), pb.xy())
        })
        .collect()
}

impl PosePrior {
    /// Builds the prior from joint positions of library frames (any skeleton, any facing), each
    /// put on the frames' [`TypicalBody`] first.
    pub fn from_joint_positions(frames: &[JointPositions]) -> Result<PosePrior, PriorError> {
        if frames.is_empty() {
            return Err(PriorError::Empty);
        }
        for (i, f) in frames.iter().enumerate() {
            let lat = (f.get(Joint::HipL) - f.get(Joint::HipR))
                + (f.get(Joint::ShoulderL) - f.get(Joint::ShoulderR));
            if !f.is_finite() || lat.xz().norm() < 1e-6 {
                return Err(PriorError::BadPose(i));
            }
        }
        // One body for every frame: a library that mixes performers (the CMU subject's shoulders
        // are a third wider than the Bandai Namco performer's) would otherwise read a drawing on
        // whichever body its nearest start came from.
        let body = TypicalBody::of(frames);
        let frames: Vec<JointPositions> = frames.par_iter().map(|f| body.pose(f)).collect();
        let frames = &frames[..];
        // Thin long captures first, then keep a spread-out subset.
        let stride = frames.len().div_ceil(20_000).max(1);
        let all: Vec<JointPositions> = frames.par_iter().step_by(stride).map(canonical).collect();
        let chains_of = |cs: [usize; 2]| {
            let pts: Vec<ChainPoint> = all
                .par_iter()
                .flat_map_iter(|p| cs.map(|c| chain_point(p, c)).into_iter().flatten())
                .collect();
            let density = Centres::of(&pts, MAX_DENSITY_POINTS);
            let (kept, counts) = farthest_chains(&pts, MAX_CHAIN_POINTS);
            let total = counts.iter().sum::<f32>().max(1.0);
            let tree = KdTree::of(&kept);
            (
                kept,
                counts.iter().map(|w| w / total).collect::<Vec<_>>(),
                density,
                tree,
            )
        };
        let leg_pairs = || {
            let pts: Vec<LegPairPoint> = all
                .par_iter()
                .flat_map_iter(|p| {
                    [false, true]
                        .map(|swapped| leg_pair_point(p, swapped))
                        .into_iter()
                        .flatten()
                })
                .collect();
            Centres::of(&pts, MAX_LEG_PAIR_POINTS)
        };
        // Greedy farthest-point picks come in order: the first indexed poses of the larger
        // likelihood set are the index itself.
        let library = || farthest_point_subset(&all, MAX_LIBRARY_POSES.max(MAX_INDEXED_POSES));
        // The four subsets are independent: each is worked out beside the others.
        let (
            (
                (arm_chains, arm_chain_weights, arm_density, arm_chain_tree),
                (leg_chains, leg_chain_weights, leg_density, leg_chain_tree),
            ),
            (leg_pairs, library),
        ) = rayon::join(
            || rayon::join(|| chains_of([0, 1]), || chains_of([2, 3])),
            || rayon::join(leg_pairs, library),
        );
        let poses: Vec<JointPositions> = library.iter().take(MAX_INDEXED_POSES).copied().collect();
        let library_axes = principal_axes(&library);
        let coords: Vec<[f32; LIBRARY_AXES]> = library
            .iter()
            .map(|p| library_axes.map(|a| along(&a, p) as f32))
            .collect();
        let library_tree = KdTree::of(&coords);
        // Kept in the tree's leaf order.
        let library_coords = library_tree
            .ids
            .iter()
            .map(|&i| coords[i as usize])
            .collect();
        let library_points = library_tree
            .ids
            .iter()
            .map(|&i| search_point(&library[i as usize]))
            .collect();
        let mut library_slots = vec![0u32; library.len()];
        for (slot, &i) in library_tree.ids.iter().enumerate() {
            library_slots[i as usize] = slot as u32;
        }
        // Each indexed pose's views, worked out in parallel and kept in the poses' order.
        let (views, fields): (Vec<View>, Vec<_>) = poses
            .par_iter()
            .enumerate()
            .flat_map_iter(|(pi, p)| {
                (0..YAW_STEPS).filter_map(move |k| {
                    let yaw = k as f64 * std::f64::consts::TAU / YAW_STEPS as f64;
                    let segs = view_segments(&turned(p, yaw));
                    let (centre, radius) = centroid_and_radius(&segs)?;
                    let field = distance_field(&segs, &centre, radius);
                    Some((
                        View {
                            pose: pi,
                            yaw,
                            centre,
                            radius,
                        },
                        field,
                    ))
                })
            })
            .unzip();
        let view_fields = ViewFields::of(&fields);
        let pose_moments = poses
            .iter()
            .map(|p| {
                let mut m = [0.0; 7];
                for x in &p.0 {
                    add_moments(&mut m, &moments_of(x, 1.0));
                }
                m
            })
            .collect();
        let pose_columns = (0..3 * JOINT_COUNT)
            .map(|c| poses.iter().map(|p| p.0[c / 3][c % 3]).collect())
            .collect();
        Ok(PosePrior {
            body,
            pose_moments,
            pose_columns,
            poses,
            views,
            view_fields,
            arm_chains,
            leg_chains,
            arm_chain_tree,
            leg_chain_tree,
            arm_chain_weights,
            leg_chain_weights,
            arm_density,
            leg_density,
            leg_pairs,
            library,
            library_axes,
            library_coords,
            library_tree,
            library_points,
            library_slots,
        })
    }

    /// Builds the prior from motion clips on the canonical body (every `stride`-th frame).
    pub fn from_clips(
        clips: &[ekonte_motion::Clip],
        stride: usize,
    ) -> Result<PosePrior, PriorError> {
        PosePrior::from_joint_positions(&clip_frames(clips, stride))
    }

    /// Builds the prior from a motion library (every other frame of its clips) — what the server
    /// and the worker hold.
    pub fn from_library(
        library: &ekonte_motion::library::Library,
    ) -> Result<PosePrior, PriorError> {
        PosePrior::from_clips(&library.clips, 2)
    }

    /// The built-in prior: ekonte's own generated motions ([`ekonte_motion::builtin`]).
    pub fn builtin() -> Result<PosePrior, PriorError> {
        PosePrior::from_clips(&ekonte_motion::builtin::clips(1), 2)
    }

    /// The views whose descriptor is nearest a drawing's, best first.
    pub fn nearest_views(&self, field: &[f32; GRID * GRID], k: usize) -> Vec<(usize, f32)> {
        let mut scored: Vec<(usize, f32)> = self
            .view_fields
            .squared_distances(field)
            .into_iter()
            .enumerate()
            .collect();
        let k = k.min(scored.len());
        if k == 0 {
            return Vec::new();
        }
        scored.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
        scored.truncate(k);
        scored.sort_by(|a, b| a.1.total_cmp(&b.1));
        scored
    }

    /// The library poses and yaws whose orthographic projection best fits observed 2D joints
    /// (image points in "up" coordinates, x right, y up) under a scale and a shift, for yaws within
    /// ±`spread` of `yaw`: (pose, yaw, scale px/m, shift px, residual px²), best first.
    pub fn nearest_by_joints(
        &self,
        observed: &[(Joint, Vector2<f64>)],
        yaw: f64,
        spread: f64,
        steps: usize,
        k: usize,
    ) -> Vec<(usize, f64, f64, Vector2<f64>, f64)> {
        self.nearest_by_joints_among(observed, yaw, spread, steps, k, self.poses.len())
    }

    /// [`PosePrior::nearest_by_joints`] among the first `poses` indexed poses only (the first ones
    /// of the farthest-point subset are the most spread out: a cheap, coarse look-up).
    pub fn nearest_by_joints_among(
        &self,
        observed: &[(Joint, Vector2<f64>)],
        yaw: f64,
        spread: f64,
        steps: usize,
        k: usize,
        poses: usize,
    ) -> Vec<(usize, f64, f64, Vector2<f64>, f64)> {
        if observed.len() < 3 {
            return Vec::new();
        }
        let n = observed.len() as f64;
        let qc = observed.iter().map(|(_, q)| q).sum::<Vector2<f64>>() / n;
        let qq: f64 = observed.iter().map(|(_, q)| (q - qc).norm_squared()).sum();
        if k == 0 {
            return Vec::new();
        }
        let yaws = look_up_yaws(yaw, spread, steps);
        let trig: Vec<(f64, f64)> = yaws.iter().map(|y| (y.cos(), y.sin())).collect();
        // The k best so far, best first (k is small: a sorted insert beats collecting them all).
        let mut out: Vec<(usize, f64, f64, Vector2<f64>, f64)> = Vec::with_capacity(k + 1);
        // The observed points centred once (their sum is 0, so the cross terms below need the
        // pose's raw sums only).
        let centred: Vec<(usize, Vector2<f64>)> =
            observed.iter().map(|(j, q)| (j.index(), q - qc)).collect();
        // How many times each joint is observed, less once: a pose's moments over the observed
        // joints are its moments over all of them with these taken out (or added, for a joint
        // observed twice).
        let mut times = [-1.0; JOINT_COUNT];
        for &(j, _) in &centred {
            times[j] += 1.0;
        }
        let odd: Vec<(usize, f64)> = (0..JOINT_COUNT)
            .filter(|&j| times[j] != 0.0)
            .map(|j| (j, times[j]))
            .collect();
        // Turned by a yaw, a joint's image is (x c + z s, y). The best scale and the residual
        // need only sums over the observed joints (centred), so each yaw costs O(1). The sums
        // with the drawing, every pose's at once (each pose's added in the drawn joints' order).
        let count = self.poses.len().min(poses);
        let column = |j: usize, axis: usize| &self.pose_columns[3 * j + axis][..count];
        // Started at the first drawn joint's terms (observed holds at least three).
        let (j0, q0) = centred[0];
        let first = |axis: usize, q: f64| column(j0, axis).iter().map(|x| x * q).collect();
        let (mut sxqs, mut szqs, mut syqs): (Vec<f64>, Vec<f64>, Vec<f64>) =
            (first(0, q0.x), first(2, q0.x), first(1, q0.y));
        for &(j, qd) in &centred[1..] {
            for (sum, x) in sxqs.iter_mut().zip(column(j, 0)) {
                *sum += x * qd.x;
            }
            for (sum, z) in szqs.iter_mut().zip(column(j, 2)) {
                *sum += z * qd.x;
            }
            for (sum, y) in syqs.iter_mut().zip(column(j, 1)) {
                *sum += y * qd.y;
            }
        }
        for (pi, pose) in self.poses.iter().enumerate().take(poses) {
            let mut m = self.pose_moments[pi];
            for &(j, t) in &odd {
                add_moments(&mut m, &moments_of(&pose.0[j], t));
            }
            let [mx, my, mz, mut sxx, mut sxz, mut szz, mut syy] = m;
            let (sxq, szq, syq) = (sxqs[pi], szqs[pi], syqs[pi]);
            let (mx, my, mz) = (mx / n, my / n, mz / n);
            sxx -= n * mx * mx;
            sxz -= n * mx * mz;
            szz -= n * mz * mz;
            syy -= n * my * my;
            // No turn can fit better than this bound (pq at most |(sxq, szq)| + syq, pp at least
            // the least eigenvalue of the turned xz moments plus syy): a pose whose bound cannot
            // beat the k-th best is passed over without trying its turns.
            if out.len() == k {
                let reach = (sxq * sxq + szq * szq).sqrt() + syq;
                let half = 0.5 * (sxx - szz);
                let least = 0.5 * (sxx + szz) - (half * half + sxz * sxz).sqrt() + syy;
                if reach <= 0.0
                    || (least > 1e-12
                        && out
                            .last()
                            .is_some_and(|w| qq - reach * reach / least >= w.4))
                {
                    continue;
                }
            }
            for (yi, &(c, s)) in trig.iter().enumerate() {
                let pp = c * c * sxx + 2.0 * c * s * sxz + s * s * szz + syy;
                let pq = c * sxq + s * szq + syq;
                if pp <= 1e-12 || pq <= 0.0 {
                    continue;
                }
                let resid = (qq - pq * pq / pp).max(0.0);
                if out.len() == k && out.last().is_some_and(|w| w.4 <= resid) {
                    continue;
                }
                let scale = pq / pp;
                let pc = Vector2::new(c * mx + s * mz, my);
                let at = out.partition_point(|o| o.4 <= resid);
                out.insert(at, (pi, yaws[yi], scale, qc - pc * scale, resid));
                out.truncate(k);
            }
        }
        out
    }

    /// How far (Euclidean, in [`chain_point`]'s six numbers) chain `c` of a pose is from the
    /// nearest chain configuration of the library: the part-wise likelihood of a limb's reading,
    /// which holds across performers and styles where whole poses do not. `None` when the chain is
    /// degenerate.
    pub fn chain_distance(&self, p: &JointPositions, c: usize) -> Option<f64> {
        self.chain_distance_at(&chain_point(p, c)?, c)
    }

    /// [`PosePrior::chain_distance`] of the configuration `q` of chain `c` (`None` with no
    /// configuration to compare it with).
    pub fn chain_distance_at(&self, q: &ChainPoint, c: usize) -> Option<f64> {
        let (set, tree) = if c < 2 {
            (&self.arm_chains, &self.arm_chain_tree)
        } else {
            (&self.leg_chains, &self.leg_chain_tree)
        };
        let mut best = f32::INFINITY;
        tree.search(q, &mut best, |i, best| {
            let x = &set[i];
            let up = (x[0] - q[0]).powi(2) + (x[1] - q[1]).powi(2) + (x[2] - q[2]).powi(2);
            if up < *best {
                let d = up + (x[3] - q[3]).powi(2) + (x[4] - q[4]).powi(2) + (x[5] - q[5]).powi(2);
                *best = best.min(d);
            }
        });
        best.is_finite().then(|| f64::from(best).sqrt())
    }

    /// The kernel density of the library's limb chains at chain `c` of a pose
    /// ([`Centres::density`] over [`PosePrior::arm_density`] or [`PosePrior::leg_density`]).
    /// `None` when the chain is degenerate.
    pub fn chain_density(&self, p: &JointPositions, c: usize, h: f64) -> Option<f64> {
        Some(self.chain_density_at(&chain_point(p, c)?, c, h))
    }

    /// [`PosePrior::chain_density`] at the configuration `q` of chain `c`.
    pub fn chain_density_at(&self, q: &ChainPoint, c: usize, h: f64) -> f64 {
        let set = if c < 2 {
            &self.arm_density
        } else {
            &self.leg_density
        };
        set.density(q, h)
    }

    /// The kernel density of the library's configurations of both legs together at a pose's
    /// ([`Centres::density`] over [`PosePrior::leg_pairs`]). The chains' own densities take each
    /// leg alone; this says how often the library holds the two so together: a walker's or a
    /// runner's legs apart, one forward and one back, seldom both forward or both back. `None`
    /// when a leg is degenerate.
    pub fn leg_pair_density(&self, p: &JointPositions, h: f64) -> Option<f64> {
        Some(self.leg_pairs.density(&leg_pair_point(p, false)?, h))
    }

    /// The library chain configuration that, hung from chain `c`'s root joint of `p` in `p`'s
    /// torso frame with `p`'s bone lengths, minimises `cost(elbow or knee, wrist or ankle)`; its
    /// middle and end joint positions. `None` when the chain is degenerate.
    pub fn best_library_chain(
        &self,
        p: &JointPositions,
        c: usize,
        cost: impl Fn(&Vector3<f64>, &Vector3<f64>) -> f64,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let (root, mid, end, side) = CHAINS[c];
        let f = torso_frame(p, c < 2)?;
        let r = p.get(root);
        let l1 = (p.get(mid) - r).norm();
        let l2 = (p.get(end) - p.get(mid)).norm();
        let set = if c < 2 {
            &self.arm_chains
        } else {
            &self.leg_chains
        };
        let world = |x: f32, y: f32, z: f32| {
            f[0] * (side * f64::from(x)) + f[1] * f64::from(y) + f[2] * f64::from(z)
        };
        let mut best: Option<(f64, Vector3<f64>, Vector3<f64>)> = None;
        for q in set {
            let m = r + world(q[0], q[1], q[2]) * l1;
            let e = m + world(q[3], q[4], q[5]) * l2;
            let k = cost(&m, &e);
            if best.as_ref().is_none_or(|b| k < b.0) {
                best = Some((k, m, e));
            }
        }
        best.map(|(_, m, e)| (m, e))
    }

    /// The posterior mean of chain `c`'s middle and end joints given the drawing: every library
    /// chain configuration, hung from `p`'s root joint in `p`'s torso frame with `p`'s bone
    /// lengths, weighted by its share of the library times exp(−`nll_mid`(middle) − `nll_end`(end))
    /// (the drawing's negative log-likelihood), among those `keep` accepts; the means are put back at the bone
    /// lengths. The estimate that minimises the expected squared joint error when the drawing
    /// cannot tell one reading from another (a limb nearly in the image plane drawn a little
    /// short, its near and far readings). `None` when the chain is degenerate or nothing is kept.
    pub fn chain_posterior(
        &self,
        p: &JointPositions,
        c: usize,
        nll_mid: impl Fn(&Vector3<f64>) -> f64,
        nll_end: impl Fn(&Vector3<f64>) -> f64,
        keep: impl Fn(&Vector3<f64>, &Vector3<f64>) -> bool,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let (root, mid, end, side) = CHAINS[c];
        let f = torso_frame(p, c < 2)?;
        let r = p.get(root);
        let l1 = (p.get(mid) - r).norm();
        let l2 = (p.get(end) - p.get(mid)).norm();
        let (set, weights) = if c < 2 {
            (&self.arm_chains, &self.arm_chain_weights)
        } else {
            (&self.leg_chains, &self.leg_chain_weights)
        };
        let world = |x: f32, y: f32, z: f32| {
            f[0] * (side * f64::from(x)) + f[1] * f64::from(y) + f[2] * f64::from(z)
        };
        // One pass, the weights relative to the smallest cost so far (rescaled when it drops),
        // so they neither underflow nor need a buffer.
        let mut best = f64::INFINITY;
        let (mut wm, mut we, mut total) = (Vector3::zeros(), Vector3::zeros(), 0.0);
        for (q, &w) in set.iter().zip(weights) {
            let m = r + world(q[0], q[1], q[2]) * l1;
            // The middle joint's term alone can rule a configuration out.
            let km = nll_mid(&m);
            if km.is_nan() || km - best > 30.0 {
                continue;
            }
            let e = m + world(q[3], q[4], q[5]) * l2;
            if !keep(&m, &e) {
                continue;
            }
            let k = km + nll_end(&e);
            if !k.is_finite() {
                continue;
            }
            if k < best {
                let shrink = if best.is_finite() {
                    (k - best).exp()
                } else {
                    0.0
                };
                wm *= shrink;
                we *= shrink;
                total *= shrink;
                best = k;
            }
            // Beyond e⁻³⁰ of the best a configuration adds nothing.
            if k - best > 30.0 {
                continue;
            }
            let x = (best - k).exp() * f64::from(w);
            wm += (m - r) * x;
            we += (e - m) * x;
            total += x;
        }
        if total <= 0.0 {
            return None;
        }
        let u = (wm / total).try_normalize(1e-9)?;
        let v = (we / total).try_normalize(1e-9)?;
        let m = r + u * l1;
        Some((m, m + v * l2))
    }

    /// Root-mean-square joint distance (metres) from a pose, in any frame, to its nearest library
    /// pose.
    pub fn distance_to_library(&self, p: &JointPositions) -> f64 {
        self.nearest_in_library(p, None).0
    }

    /// [`PosePrior::distance_to_library`] and the index of that nearest library pose; `hint` (a
    /// library index, say the nearest pose of a reading this one was made from) is scored first,
    /// so the early exits start tight. The answer does not depend on the hint.
    pub fn nearest_in_library(&self, p: &JointPositions, hint: Option<usize>) -> (f64, usize) {
        let c = canonical(p);
        let qc = self.library_axes.map(|a| along(&a, &c) as f32);
        let qp = search_point(&c);
        let mut best = (f32::INFINITY, usize::MAX);
        let visit = |i: usize, best: &mut (f32, usize)| {
            // The coordinates along the principal axes bound the distance from below.
            let bound = lead_distance(&self.library_coords[i], &qc);
            if bound >= best.0 {
                return;
            }
            // Stop summing once this pose cannot beat the best so far (a joint at a time).
            let q = &self.library_points[i];
            let mut sum = 0.0;
            for (a, b) in qp.chunks_exact(3).zip(q.chunks_exact(3)) {
                sum += (a[0] - b[0]) * (a[0] - b[0])
                    + (a[1] - b[1]) * (a[1] - b[1])
                    + (a[2] - b[2]) * (a[2] - b[2]);
                if sum >= best.0 {
                    return;
                }
            }
            *best = (sum, i);
        };
        if let Some(&slot) = hint.and_then(|h| self.library_slots.get(h)) {
            visit(slot as usize, &mut best);
        }
        // The poses whose coordinates along the axes alone may be nearer than the best so far:
        // exact, the same answer as scanning every pose.
        let mut bound = best.0;
        self.library_tree
            .search_slots(&qc, &mut bound, |slot, bound| {
                visit(slot, &mut best);
                *bound = best.0;
            });
        let index = self.library_tree.ids.get(best.1).map_or(0, |&i| i as usize);
        ((best.0 as f64 / JOINT_COUNT as f64).sqrt(), index)
    }
}

/// The order [`PosePrior::nearest_in_library`] sums a pose's joints in: extremities first, as
/// they differ most, so its early exit comes sooner.
const LIBRARY_ORDER: [usize; JOINT_COUNT] = [5, 8, 11, 14, 4, 7, 10, 13, 2, 1, 3, 6, 9, 12, 0];

/// A pose's joint coordinates in [`LIBRARY_ORDER`], single precision.
fn search_point(p: &JointPositions) -> [f32; 3 * JOINT_COUNT] {
    let mut out = [0f32; 3 * JOINT_COUNT];
    for (k, &j) in LIBRARY_ORDER.iter().enumerate() {
        let v = p.0[j];
        out[3 * k..3 * k + 3].copy_from_slice(&[v.x as f32, v.y as f32, v.z as f32]);
    }
    out
}

/// The squared distance along the principal axes, summed pairwise (so that the squares are
/// taken in vector instructions; a sum in order would not let them be).
fn lead_distance(k: &[f32; LIBRARY_AXES], q: &[f32; LIBRARY_AXES]) -> f32 {
    const _: () = assert!(LIBRARY_AXES == 8);
    let d: [f32; LIBRARY_AXES] = std::array::from_fn(|a| (k[a] - q[a]) * (k[a] - q[a]));
    ((d[0] + d[4]) + (d[1] + d[5])) + ((d[2] + d[6]) + (d[3] + d[7]))
}

/// The median of `v` (empty: 0).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The joints that hang from the torso: the head and every limb joint below a shoulder or hip, each
/// after its parent.
const HANGING: [Joint; 9] = [
    Joint::Head,
    Joint::ElbowL,
    Joint::WristL,
    Joint::ElbowR,
    Joint::WristR,
    Joint::KneeL,
    Joint::AnkleL,
    Joint::KneeR,
    Joint::AnkleR,
];

/// How tall [`Skeleton::standard`]'s body stands, metres: a character's `height_m` unless it is
/// given another ([`TypicalBody::stature`]).
pub const STATURE_M: f64 = 1.75;

/// The heights a figure may be read at, metres: from a small child's to past a giant's; a
/// character's `height_m` and a request's `height_m` alike.
pub const HEIGHT_RANGE_M: std::ops::RangeInclusive<f64> = 0.3..=3.0;

/// `value` when it is a height a figure may be read at ([`HEIGHT_RANGE_M`]); otherwise what is
/// wrong with it.
pub fn height_m(value: f64) -> Result<f64, String> {
    if !value.is_finite() {
        Err("must be a finite number of metres".into())
    } else if !HEIGHT_RANGE_M.contains(&value) {
        Err(format!(
            "must be between {} and {} m (got {value})",
            HEIGHT_RANGE_M.start(),
            HEIGHT_RANGE_M.end()
        ))
    } else {
        Ok(value)
    }
}

/// The sum of a pose's bone lengths (each joint to its parent), metres: its size, whatever its
/// stance.
pub fn bone_sum(p: &JointPositions) -> f64 {
    Joint::ALL
        .iter()
        .filter_map(|&j| Some((p.get(j) - p.get(j.parent()?)).norm()))
        .sum()
}

/// The body a library's poses are read on: the median length of each bone (a side's and its
/// mirror's together) and a rigid torso, the median place of the shoulders (from the neck) and of
/// the hips (from the pelvis) in the torso's frame (`torso_frame`: the shoulders' frame for the
/// shoulders, the hips' for the hips), the two sides mirrored alike. Medians, so a library mostly
/// of one performer keeps that performer's body whatever else it holds. The torso is rigid as the
/// estimator's ten-part body has it: on the bench a per-pose tilt of the pelvis or shrug of the
/// shoulders, kept, read worse (unlabelled N-MPJPE 57.4 → 59.8 mm).
#[derive(Clone, Debug, PartialEq)]
pub struct TypicalBody {
    lengths: [f64; JOINT_COUNT],
    /// The left shoulder from the neck and the left hip from the pelvis, in the torso's frame.
    shoulder: Vector3<f64>,
    hip: Vector3<f64>,
}

impl TypicalBody {
    /// The typical body of some frames (at most 5,000 of them looked at, evenly spread).
    pub fn of(frames: &[JointPositions]) -> TypicalBody {
        let stride = frames.len().div_ceil(5000).max(1);
        let some: Vec<&JointPositions> = frames.iter().step_by(stride).collect();
        let mut lengths = [0.0; JOINT_COUNT];
        for j in Joint::ALL.into_iter().skip(1) {
            let parent = j.parent().unwrap_or(Joint::Pelvis);
            let m = j.mirror();
            let mp = m.parent().unwrap_or(Joint::Pelvis);
            lengths[j.index()] = median(
                some.iter()
                    .flat_map(|f| {
                        [
                            (f.get(j) - f.get(parent)).norm(),
                            (f.get(m) - f.get(mp)).norm(),
                        ]
                    })
                    .collect(),
            );
        }
        // The median place of a left joint `l` (and of `r`, its mirror, mirrored) from `from`.
        let local = |from: Joint, l: Joint, r: Joint, arms: bool| {
            let mut coords: [Vec<f64>; 3] = Default::default();
            for f in &some {
                let Some(frame) = torso_frame(f, arms) else {
                    continue;
                };
                let (a, b) = (f.get(l) - f.get(from), f.get(r) - f.get(from));
                for (k, axis) in frame.iter().enumerate() {
                    let flip = if k == 0 { -1.0 } else { 1.0 };
                    coords[k].extend([a.dot(axis), flip * b.dot(axis)]);
                }
            }
            let [x, y, z] = coords.map(median);
            Vector3::new(x, y, z)
        };
        TypicalBody {
            lengths,
            shoulder: local(Joint::Neck, Joint::ShoulderL, Joint::ShoulderR, true),
            hip: local(Joint::Pelvis, Joint::HipL, Joint::HipR, false),
        }
    }

    /// This body in another shape: each [`BODY_SHAPE`] measure scaled by its factor (1 keeps
    /// it). A bone pair's two sides scale alike.
    pub fn reshaped(&self, factors: &[f64; BODY_SHAPE.len()]) -> TypicalBody {
        let mut out = self.clone();
        for (measure, f) in BODY_SHAPE.iter().zip(factors) {
            match *measure {
                BodyMeasure::Bone(j) => {
                    out.lengths[j.index()] *= f;
                    if j.mirror() != j {
                        out.lengths[j.mirror().index()] *= f;
                    }
                }
                BodyMeasure::ShoulderWidth => out.shoulder.x *= f,
                BodyMeasure::HipWidth => out.hip.x *= f,
            }
        }
        out
    }

    /// The length of the bone from `j`'s parent to `j` (0 for the pelvis), metres.
    pub fn length(&self, j: Joint) -> f64 {
        self.lengths[j.index()]
    }

    /// How tall this body stands, metres: the span from the ankle up to the head joint, standing
    /// straight (shin, thigh, the hip's drop below the pelvis, the torso and the head), times
    /// [`STATURE_M`] over that span on [`Skeleton::standard`] (whose body stands 1.75 m tall,
    /// the ankle's height and the crown above the head joint counted in proportion).
    pub fn stature(&self) -> f64 {
        let span = |shin: f64, thigh: f64, drop: f64, torso: f64, head: f64| {
            shin + thigh + drop.max(0.0) + torso + head
        };
        let sk = Skeleton::standard();
        let standard = span(
            sk.bone_length(Joint::AnkleL),
            sk.bone_length(Joint::KneeL),
            -sk.offsets[Joint::HipL.index()].y,
            sk.bone_length(Joint::Neck),
            sk.bone_length(Joint::Head),
        );
        let own = span(
            self.length(Joint::AnkleL),
            self.length(Joint::KneeL),
            -self.hip.y,
            self.length(Joint::Neck),
            self.length(Joint::Head),
        );
        STATURE_M * own / standard
    }

    /// How far the midpoint of this body's shoulders (from the neck) and of its hips (from the
    /// pelvis) sits forward or back of its spine, as shares of its [`TypicalBody::stature`]:
    /// seen from the side, a drawing's arms and legs start that far off its torso's line. The
    /// Bandai Namco performer's are about 0.2 % each; a CMU subject's hips sit 4–7 cm in front
    /// of its root, 2.5–4 %.
    pub fn off_spine(&self) -> [f64; 2] {
        let s = self.stature().max(1e-9);
        [self.shoulder.z.abs() / s, self.hip.z.abs() / s]
    }

    /// The sum of this body's bone lengths, metres (a pose's size, [`bone_sum`]).
    pub fn bone_sum(&self) -> f64 {
        self.lengths.iter().sum()
    }

    /// `p` on this body: the pelvis, the torso's two frames (so its twist) and the head's and
    /// every limb's direction kept; the neck, shoulders and hips placed as this body's, every bone
    /// at this body's length. A pose without a torso frame (neck on the pelvis, shoulders or hips
    /// on the spine) is returned as it is.
    pub fn pose(&self, p: &JointPositions) -> JointPositions {
        let (Some(arms), Some(legs)) = (torso_frame(p, true), torso_frame(p, false)) else {
            return *p;
        };
        let mut out = JointPositions::zeros();
        let pelvis = p.get(Joint::Pelvis);
        out.set(Joint::Pelvis, pelvis);
        let neck = pelvis + arms[1] * self.lengths[Joint::Neck.index()];
        out.set(Joint::Neck, neck);
        // The left joint's place in `frame`, or the right one's (mirrored).
        let at = |[x, y, z]: [Vector3<f64>; 3], v: &Vector3<f64>, left: bool| {
            x * if left { v.x } else { -v.x } + y * v.y + z * v.z
        };
        out.set(Joint::ShoulderL, neck + at(arms, &self.shoulder, true));
        out.set(Joint::ShoulderR, neck + at(arms, &self.shoulder, false));
        out.set(Joint::HipL, pelvis + at(legs, &self.hip, true));
        out.set(Joint::HipR, pelvis + at(legs, &self.hip, false));
        for j in HANGING {
            let parent = j.parent().unwrap_or(Joint::Pelvis);
            let d = (p.get(j) - p.get(parent))
                .try_normalize(1e-9)
                .unwrap_or(-Vector3::y());
            out.set(j, out.get(parent) + d * self.lengths[j.index()]);
        }
        out
    }
}

/// A measure of a body that [`TypicalBody::reshaped`] scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyMeasure {
    /// The bone from this joint's parent (and its mirror's, which is the same bone pair).
    Bone(Joint),
    /// How far each shoulder sits out from the neck.
    ShoulderWidth,
    /// How far each hip sits out from the pelvis.
    HipWidth,
}

impl BodyMeasure {
    /// The measure's name in the API and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BodyMeasure::Bone(Joint::Neck) => "torso",
            BodyMeasure::Bone(Joint::Head) => "head",
            BodyMeasure::Bone(Joint::ElbowL | Joint::ElbowR) => "upper_arm",
            BodyMeasure::Bone(Joint::WristL | Joint::WristR) => "forearm",
            BodyMeasure::Bone(Joint::KneeL | Joint::KneeR) => "thigh",
            BodyMeasure::Bone(Joint::AnkleL | Joint::AnkleR) => "shin",
            BodyMeasure::Bone(_) => "bone",
            BodyMeasure::ShoulderWidth => "shoulder_width",
            BodyMeasure::HipWidth => "hip_width",
        }
    }
}

/// The factors a body is given by, one per [`BODY_SHAPE`] measure in its order, each finite and
/// within 0.5–2 (a body half or twice the typical one's in some measure is past what a reading
/// of it means); otherwise what is wrong, by the measure's name.
pub fn body_factors(values: &[f64]) -> Result<[f64; BODY_SHAPE.len()], String> {
    if values.len() != BODY_SHAPE.len() {
        let names: Vec<&str> = BODY_SHAPE.iter().map(|m| m.name()).collect();
        return Err(format!(
            "{} factors given; a body takes {}, one each for {}",
            values.len(),
            BODY_SHAPE.len(),
            names.join(", ")
        ));
    }
    let mut out = [1.0; BODY_SHAPE.len()];
    for ((o, &v), m) in out.iter_mut().zip(values).zip(BODY_SHAPE) {
        if !(0.5..=2.0).contains(&v) {
            return Err(format!(
                "the {} factor is {v}; each factor must be within 0.5–2",
                m.name()
            ));
        }
        *o = v;
    }
    Ok(out)
}

/// A build as the pose estimator reads it: a factor on each of the library's typical body's
/// measures ([`BODY_SHAPE`]: the torso, head, upper arm, forearm, thigh and shin, the shoulders'
/// and the hips' widths), each within 0.5–2. Written as an object by measure name
/// (`{"torso": 0.95, "forearm": 1.1, …}`, to four decimals: a search's products of steps,
/// 0.94 × 0.97, would otherwise write as 0.9117999999999999); a measure left out is 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Build(pub crate::estimate::BodyFactors);

impl serde::Serialize for Build {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(BODY_SHAPE.len()))?;
        for (m, f) in BODY_SHAPE.iter().zip(self.0) {
            map.serialize_entry(m.name(), &((f * 1e4).round() / 1e4))?;
        }
        map.end()
    }
}

impl<'de> serde::Deserialize<'de> for Build {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let given =
            <std::collections::BTreeMap<String, f64> as serde::Deserialize>::deserialize(d)?;
        Build::try_from(&given).map_err(serde::de::Error::custom)
    }
}

impl TryFrom<&std::collections::BTreeMap<String, f64>> for Build {
    type Error = String;
    fn try_from(given: &std::collections::BTreeMap<String, f64>) -> Result<Self, Self::Error> {
        let names: Vec<&str> = BODY_SHAPE.iter().map(|m| m.name()).collect();
        let mut values = [1.0; BODY_SHAPE.len()];
        for (name, &v) in given {
            let Some(i) = names.iter().position(|n| n == name) else {
                return Err(format!(
                    "no measure `{name}`: a body's measures are {}",
                    names.join(", ")
                ));
            };
            values[i] = v;
        }
        body_factors(&values).map(Build)
    }
}

/// The measures a body is read by ([`crate::estimate::EstimatorConfig::body_steps`]): the
/// torso (pelvis → neck), the head, the upper arms, forearms, thighs and shins, and the widths of
/// the shoulders and the hips.
pub const BODY_SHAPE: [BodyMeasure; 8] = [
    BodyMeasure::Bone(Joint::Neck),
    BodyMeasure::Bone(Joint::Head),
    BodyMeasure::Bone(Joint::ElbowL),
    BodyMeasure::Bone(Joint::WristL),
    BodyMeasure::Bone(Joint::KneeL),
    BodyMeasure::Bone(Joint::AnkleL),
    BodyMeasure::ShoulderWidth,
    BodyMeasure::HipWidth,
];

/// Every `stride`-th frame of each clip, its joints placed by its own skeleton: the frames
/// [`PosePrior::from_clips`] builds a prior from (and its [`TypicalBody`] is of).
pub fn clip_frames(clips: &[ekonte_motion::Clip], stride: usize) -> Vec<JointPositions> {
    clips
        .iter()
        .flat_map(|c| {
            c.poses
                .iter()
                .step_by(stride.max(1))
                .map(|p| c.skeleton.forward(p))
        })
        .collect()
}

/// Greedy farthest-point sampling by mean joint distance, starting from the first pose.
fn farthest_point_subset(all: &[JointPositions], max: usize) -> Vec<JointPositions> {
    if all.len() <= max {
        return all.to_vec();
    }
    let (picks, _) = farthest_first(all, max, JointPositions::mean_distance);
    picks.iter().map(|&i| all[i]).collect()
}

/// e^(−x) for 0 ≤ x ≤ 4.5 (a kernel's weight within its cut), to a relative 10⁻⁴: (e^(−x/8))⁸,
/// the eighth by its Taylor polynomial. Multiplications alone, so the callers' loops run in
/// vector instructions.
fn exp_neg(x: f32) -> f32 {
    let y = x * 0.125;
    let p = 1.0
        - y * (1.0
            - y / 2.0 * (1.0 - y / 3.0 * (1.0 - y / 4.0 * (1.0 - y / 5.0 * (1.0 - y / 6.0)))));
    let p2 = p * p;
    let p4 = p2 * p2;
    p4 * p4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_body_stands_its_stature_and_longer_shins_stand_taller() {
        // Known answer: the standard skeleton's body (its rest pose the only frame) stands
        // STATURE_M; shins 10 % longer add a tenth of the shin (0.42 m) in proportion (1.75 /
        // 1.53, the span from the ankle to the head joint).
        let body = TypicalBody::of(&[Skeleton::standard().rest_positions()]);
        assert!(
            (body.stature() - STATURE_M).abs() < 1e-9,
            "{}",
            body.stature()
        );
        let mut longer = [1.0; BODY_SHAPE.len()];
        longer[5] = 1.1;
        let taller = body.reshaped(&longer).stature();
        assert!(
            (taller - (STATURE_M + 0.042 * STATURE_M / 1.53)).abs() < 1e-9,
            "{taller}"
        );
        // Its bones' sum is its rest pose's.
        let rest = Skeleton::standard().rest_positions();
        assert!((body.bone_sum() - bone_sum(&rest)).abs() < 1e-9);
    }

    #[test]
    fn a_body_s_hips_in_front_of_its_spine_are_off_it_by_their_share_of_its_stature() {
        // Known answer: the standard skeleton's shoulders and hips sit beside its spine (0 off
        // it); with both hips 5 cm forward (a CMU skeleton's hips are 4–7 cm in front of its
        // root), they are 5 cm off it, shoulders still 0, over a stature the hips' move does
        // not change.
        let body = TypicalBody::of(&[Skeleton::standard().rest_positions()]);
        assert_eq!(body.off_spine(), [0.0, 0.0]);
        let mut sk = Skeleton::standard();
        for j in [Joint::HipL, Joint::HipR] {
            sk.offsets[j.index()].z = 0.05;
        }
        let forward = TypicalBody::of(&[sk.rest_positions()]);
        let [shoulders, hips] = forward.off_spine();
        assert!(shoulders.abs() < 1e-12, "{shoulders}");
        assert!((hips * forward.stature() - 0.05).abs() < 1e-9, "{hips}");
        assert!((forward.stature() - STATURE_M).abs() < 1e-9);
    }
    use crate::synthetic;
    use ekonte_motion::Skeleton;

    #[test]
    fn the_distance_field_is_each_cells_distance_to_the_nearest_segment_to_the_bit() {
        // Known answer: the field swept a segment at a time is, cell by cell, the least of
        // `point_segment_distance` over the segments (capped at 1.5), exactly; with segments of
        // every kind: long, short, off the lattice, a point (zero length) and one repeated.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..200 {
            let mut segs: Vec<Seg2> = (0..1 + case % 15)
                .map(|_| {
                    let a = Vector2::new(rng.gen_range(-1.5..1.5), rng.gen_range(-1.5..1.5));
                    let b = Vector2::new(rng.gen_range(-1.5..1.5), rng.gen_range(-1.5..1.5));
                    (a, b)
                })
                .collect();
            segs.push((segs[0].1, segs[0].1));
            segs.push(segs[0]);
            let centre = Vector2::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
            let radius = rng.gen_range(0.2..1.0);
            let field = distance_field(&segs, &centre, radius);
            for gy in 0..GRID {
                for gx in 0..GRID {
                    let p = Vector2::new(lattice(gx), lattice(gy));
                    let want = segs
                        .iter()
                        .map(|(a, b)| {
                            let (a, b) = ((a - centre) / radius, (b - centre) / radius);
                            crate::segments::point_segment_distance(&p, &a, &b)
                        })
                        .fold(f64::INFINITY, f64::min)
                        .min(1.5) as f32;
                    assert_eq!(
                        field[gy * GRID + gx].to_bits(),
                        want.to_bits(),
                        "case {case}"
                    );
                }
            }
        }
        // And a value worked by hand: one segment along the x axis from −1 to 1, centred, radius
        // 1; the lattice's cell nearest the origin is (±0.2, ±0.2) away from it.
        let one = [(Vector2::new(-1.0, 0.0), Vector2::new(1.0, 0.0))];
        let field = distance_field(&one, &Vector2::zeros(), 1.0);
        let h = GRID / 2;
        assert!(
            (field[h * GRID + h] - 0.2).abs() < 1e-6,
            "{}",
            field[h * GRID + h]
        );
        // A cell beyond the segment's end: (2.2, 0.2) from the origin is (1.2, 0.2) from (1, 0).
        let beyond = field[h * GRID + GRID - 1];
        assert!(
            (beyond - (1.2f32 * 1.2 + 0.04).sqrt()).abs() < 1e-6,
            "{beyond}"
        );
    }

    #[test]
    fn canonical_frame_faces_plus_z_with_left_on_plus_x() {
        let rest = Skeleton::standard().rest_positions();
        let turned_rest = turned(&rest, 1.1);
        assert!((facing_yaw(&turned_rest) + 1.1).abs() < 1e-9);
        let back = canonical(&turned_rest);
        assert!(
            back.mean_distance(&rest) < 1e-9,
            "{}",
            back.mean_distance(&rest)
        );
        assert!(back.get(Joint::WristL).x > 0.5);
    }

    #[test]
    fn a_library_pose_is_retrieved_from_its_own_drawing_at_its_own_yaw() {
        let poses = synthetic::poses(300, 7);
        let prior = PosePrior::from_joint_positions(&poses).expect("prior");
        assert!(prior.poses.len() <= MAX_INDEXED_POSES);
        let target = &prior.views[37];
        let p = turned(&prior.poses[target.pose], target.yaw);
        // Scale and shift do not matter: draw it 300× larger, flipped into image-like numbers.
        let segs: Vec<Seg2> = view_segments(&p)
            .into_iter()
            .map(|(a, b)| {
                (
                    a * 300.0 + Vector2::new(50.0, 9.0),
                    b * 300.0 + Vector2::new(50.0, 9.0),
                )
            })
            .collect();
        let (c, r) = centroid_and_radius(&segs).expect("non-degenerate");
        let best = prior.nearest_views(&distance_field(&segs, &c, r), 3);
        assert_eq!(best[0].0, 37);
        assert!(best[0].1 < 1e-6);
        // A pose's distance to the library is 0 when it is in it, at any yaw and offset.
        let mut moved = turned(&prior.poses[5], 2.0);
        for x in moved.0.iter_mut() {
            *x += Vector3::new(1.0, 2.0, -3.0);
        }
        assert!(prior.distance_to_library(&moved) < 1e-9);
    }

    #[test]
    fn the_views_are_scored_as_summing_each_view_s_field_alone() {
        use rand::{Rng, SeedableRng};
        let poses = synthetic::poses(301, 7);
        let prior = PosePrior::from_joint_positions(&poses).expect("prior");
        // An odd number of poses' 12 views: not a whole number of blocks, so the last block has
        // empty lanes.
        assert_ne!(prior.views.len() % VIEW_LANES, 0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let query: [f32; GRID * GRID] = std::array::from_fn(|_| rng.gen_range(0.0f32..1.5));
        let plain: Vec<f32> = prior
            .views
            .iter()
            .enumerate()
            .map(|(i, v)| {
                // The view's field drawn again, as the prior drew it, and summed in order.
                let segs = view_segments(&turned(&prior.poses[v.pose], v.yaw));
                let field = distance_field(&segs, &v.centre, v.radius);
                assert_eq!(field, prior.view_fields.field(i));
                field
                    .iter()
                    .zip(&query)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum()
            })
            .collect();
        let blocked = prior.view_fields.squared_distances(&query);
        assert_eq!(blocked.len(), plain.len());
        for (i, (a, b)) in blocked.iter().zip(&plain).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "view {i}: {a} against {b}");
        }
        let mut order: Vec<usize> = (0..plain.len()).collect();
        order.sort_by(|&a, &b| plain[a].total_cmp(&plain[b]));
        let best = prior.nearest_views(&query, 5);
        assert_eq!(best.iter().map(|b| b.0).collect::<Vec<_>>(), order[..5]);
    }

    #[test]
    fn chain_configurations_are_read_in_the_torso_frame_and_found_in_the_library() {
        let rest = Skeleton::standard().rest_positions();
        // Known answer: the rest pose (a T-pose) holds both arms straight out to its sides —
        // along +x for the left, and for the right once mirrored — and stands on straight legs.
        for c in 0..4 {
            let q = chain_point(&rest, c).expect("a chain");
            let (up, low) = ([q[0], q[1], q[2]], [q[3], q[4], q[5]]);
            if c < 2 {
                assert!(up[0] > 0.95 && low[0] > 0.95, "arm {c}: {q:?}");
            } else {
                assert!(up[1] < -0.95 && low[1] < -0.95, "leg {c}: {q:?}");
            }
        }
        // Left and right are mirrored onto one set: a symmetric pose's chains coincide.
        let l = chain_point(&rest, 0).expect("left arm");
        let r = chain_point(&rest, 1).expect("right arm");
        assert!(chain_sq(&l, &r) < 1e-9);
        // A library pose's chains are in the library, whatever its yaw and place; a limb
        // pointing backwards over the shoulder is far from every hanging or reaching arm.
        let poses = synthetic::poses(200, 3);
        let prior = PosePrior::from_joint_positions(&poses).expect("prior");
        let mut moved = turned(&poses[7], 2.3);
        for x in moved.0.iter_mut() {
            *x += Vector3::new(0.5, 0.1, -4.0);
        }
        for c in 0..4 {
            assert!(prior.chain_distance(&moved, c).expect("a chain") < 1e-5);
        }
        let mut odd = rest;
        let sh = odd.get(Joint::ShoulderL);
        odd.set(Joint::ElbowL, sh + Vector3::new(0.0, 0.2, -0.2));
        odd.set(Joint::WristL, sh + Vector3::new(0.0, 0.4, -0.4));
        assert!(prior.chain_distance(&odd, 0).expect("a chain") > 0.3);
    }

    /// A pose of a body whose rest joint positions are `rest` (a rigid torso): every limb bone
    /// and the head pointing anywhere, the whole turned and leant at random.
    fn posed(rest: &JointPositions, rng: &mut rand_chacha::ChaCha8Rng) -> JointPositions {
        use rand::Rng;
        let mut p = *rest;
        for j in HANGING {
            let parent = j.parent().expect("a bone");
            let len = (rest.get(j) - rest.get(parent)).norm();
            let d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            )
            .normalize();
            p.set(j, p.get(parent) + d * len);
        }
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), rng.gen_range(0.0..6.3))
            * Rotation3::from_axis_angle(&Vector3::x_axis(), rng.gen_range(-0.5..0.5));
        JointPositions(p.0.map(|x| r * x))
    }

    #[test]
    fn a_reshaped_body_scales_each_measure_and_both_sides_alike() {
        // Known answer: the standard body with its forearms 10 % longer and its hips 20 %
        // narrower; a pose put on it keeps every bone's direction.
        use rand::SeedableRng;
        let rest = Skeleton::standard().rest_positions();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let frames: Vec<JointPositions> = (0..50).map(|_| posed(&rest, &mut rng)).collect();
        let body = TypicalBody::of(&frames);
        assert_eq!(body.reshaped(&[1.0; BODY_SHAPE.len()]), body);
        let mut factors = [1.0; BODY_SHAPE.len()];
        factors[3] = 1.1;
        factors[7] = 0.8;
        let other = body.reshaped(&factors);
        for j in Joint::ALL {
            let want = body.length(j)
                * if matches!(j, Joint::WristL | Joint::WristR) {
                    1.1
                } else {
                    1.0
                };
            assert!((other.length(j) - want).abs() < 1e-12, "{j:?}");
        }
        let p = other.pose(&frames[0]);
        let q = body.pose(&frames[0]);
        let hips = |p: &JointPositions| (p.get(Joint::HipL) - p.get(Joint::HipR)).norm();
        let shoulders =
            |p: &JointPositions| (p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR)).norm();
        assert!(
            (hips(&p) / hips(&q) - 0.8).abs() < 0.05,
            "{} {}",
            hips(&p),
            hips(&q)
        );
        assert!((shoulders(&p) - shoulders(&q)).abs() < 1e-12);
        for j in [Joint::WristL, Joint::WristR] {
            let bone = |p: &JointPositions| p.get(j) - p.get(j.parent().expect("a bone"));
            assert!((bone(&p).norm() / bone(&q).norm() - 1.1).abs() < 1e-9);
            assert!(bone(&p).angle(&bone(&q)) < 1e-6);
        }
    }

    #[test]
    fn body_factors_are_eight_numbers_within_half_and_twice() {
        let ok = body_factors(&[1.0, 0.9, 1.1, 1.2, 0.8, 1.0, 2.0, 0.5]).expect("a body");
        assert_eq!(ok[3], 1.2);
        let short = body_factors(&[1.0, 1.0]).unwrap_err();
        assert!(
            short.contains("2 factors given") && short.contains("hip_width"),
            "{short}"
        );
        let far = body_factors(&[1.0, 1.0, 1.0, 2.5, 1.0, 1.0, 1.0, 1.0]).unwrap_err();
        assert!(far.contains("forearm factor is 2.5"), "{far}");
        let nan = body_factors(&[f64::NAN, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]).unwrap_err();
        assert!(nan.contains("torso factor is NaN"), "{nan}");
    }

    #[test]
    fn a_library_of_two_bodies_is_read_on_the_more_common_one() {
        // Known answer: 300 poses of the standard body and 100 of a body with shoulders and
        // hips a third narrower, a longer spine and shorter forearms. The typical body is the
        // standard one: a pose of it stays where it is, a pose of the other body moves onto it
        // with its torso's turn and every limb bone's direction kept.
        use rand::SeedableRng;
        let sk = Skeleton::standard();
        let rest = sk.rest_positions();
        let mut narrow = rest;
        let neck = rest.get(Joint::Neck) * 1.1;
        narrow.set(Joint::Neck, neck);
        for (j, from) in [
            (Joint::ShoulderL, Joint::Neck),
            (Joint::ShoulderR, Joint::Neck),
            (Joint::HipL, Joint::Pelvis),
            (Joint::HipR, Joint::Pelvis),
        ] {
            narrow.set(j, narrow.get(from) + (rest.get(j) - rest.get(from)) * 0.67);
        }
        for j in Joint::ALL.into_iter().skip(1) {
            if matches!(
                j,
                Joint::Neck | Joint::ShoulderL | Joint::ShoulderR | Joint::HipL | Joint::HipR
            ) {
                continue;
            }
            let parent = j.parent().expect("a bone");
            let factor = if matches!(j, Joint::WristL | Joint::WristR) {
                0.85
            } else {
                1.0
            };
            narrow.set(
                j,
                narrow.get(parent) + (rest.get(j) - rest.get(parent)) * factor,
            );
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let standard: Vec<JointPositions> = (0..300).map(|_| posed(&rest, &mut rng)).collect();
        let other: Vec<JointPositions> = (0..100).map(|_| posed(&narrow, &mut rng)).collect();
        let mut frames = standard.clone();
        frames.extend(other.iter().copied());
        let body = TypicalBody::of(&frames);
        for j in Joint::ALL.into_iter().skip(1) {
            let (got, want) = (body.lengths[j.index()], sk.bone_length(j));
            assert!((got - want).abs() < 1e-9, "{j:?}: {got} vs {want}");
        }
        for p in &standard {
            let q = body.pose(p);
            for j in Joint::ALL {
                assert!((q.get(j) - p.get(j)).norm() < 1e-9, "{j:?} moved");
            }
        }
        let direction = |p: &JointPositions, j: Joint| {
            (p.get(j) - p.get(j.parent().expect("a bone"))).normalize()
        };
        let across = |p: &JointPositions, l: Joint, r: Joint| (p.get(l) - p.get(r)).normalize();
        for p in &other {
            let q = body.pose(p);
            for j in Joint::ALL.into_iter().skip(1) {
                let len = (q.get(j) - q.get(j.parent().expect("a bone"))).norm();
                assert!((len - sk.bone_length(j)).abs() < 1e-9, "{j:?} {len}");
                if !matches!(
                    j,
                    Joint::ShoulderL | Joint::ShoulderR | Joint::HipL | Joint::HipR
                ) {
                    assert!(
                        direction(&q, j).angle(&direction(p, j)) < 1e-6,
                        "{j:?} turned"
                    );
                }
            }
            for (l, r) in [
                (Joint::ShoulderL, Joint::ShoulderR),
                (Joint::HipL, Joint::HipR),
            ] {
                assert!(across(&q, l, r).angle(&across(p, l, r)) < 1e-6);
            }
        }
        // Every pose the prior holds is on that body.
        let prior = PosePrior::from_joint_positions(&frames).expect("prior");
        let width = |p: &JointPositions| (p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR)).norm();
        for p in &prior.library {
            assert!((width(p) - width(&rest)).abs() < 1e-9);
        }
    }

    #[test]
    fn the_chain_tree_finds_what_scanning_every_chain_finds() {
        // 6000 frames: more chain configurations than the prior keeps.
        let prior = PosePrior::from_joint_positions(&synthetic::poses(6000, 4)).expect("prior");
        for (set, tree) in [
            (&prior.arm_chains, &prior.arm_chain_tree),
            (&prior.leg_chains, &prior.leg_chain_tree),
        ] {
            assert_eq!(set.len(), MAX_CHAIN_POINTS);
            // Every configuration is in the tree once, each leaf within its size.
            let mut seen = vec![0; set.len()];
            for n in &tree.nodes {
                if let TreeNode::Leaf { start, end } = *n {
                    assert!(end - start <= KdTree::<f32, 6>::LEAF as u32);
                    for &i in &tree.ids[start as usize..end as usize] {
                        seen[i as usize] += 1;
                    }
                }
            }
            assert!(
                seen.iter().all(|&k| k == 1),
                "a configuration missing or twice"
            );
        }
        // An empty tree visits nothing.
        let mut best = f32::INFINITY;
        KdTree::<f32, 6>::of(&[]).search(&[0.0; 6], &mut best, |_, _| panic!("visited"));
        // Held-out poses (another seed): the same nearest chain as a scan of every one.
        for p in &synthetic::poses(80, 12) {
            for c in 0..4 {
                let q = chain_point(p, c).expect("a chain");
                let set = if c < 2 {
                    &prior.arm_chains
                } else {
                    &prior.leg_chains
                };
                let brute = set
                    .iter()
                    .map(|x| chain_sq(x, &q))
                    .fold(f32::INFINITY, f32::min);
                let got = prior.chain_distance(p, c).expect("a chain");
                let want = f64::from(brute).sqrt();
                assert!((got - want).abs() < 1e-6, "chain {c}: {got} against {want}");
            }
        }
    }

    #[test]
    fn the_pruned_library_scan_finds_what_scanning_every_pose_finds() {
        // More frames than the library keeps, so it is a farthest-point subset.
        let frames = synthetic::poses(MAX_LIBRARY_POSES + 500, 3);
        let prior = PosePrior::from_joint_positions(&frames).expect("prior");
        assert_eq!(prior.library.len(), MAX_LIBRARY_POSES);
        // The axes are unit and orthogonal, the first the widest spread of the library.
        for a in 0..LIBRARY_AXES {
            for b in 0..LIBRARY_AXES {
                let d: f64 = (0..3 * JOINT_COUNT)
                    .map(|i| prior.library_axes[a][i] * prior.library_axes[b][i])
                    .sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-6, "axes {a}, {b}: {d}");
            }
        }
        let spread = |a: usize| {
            let k: Vec<f64> = prior.library_coords.iter().map(|c| c[a] as f64).collect();
            let m = k.iter().sum::<f64>() / k.len() as f64;
            k.iter().map(|x| (x - m).powi(2)).sum::<f64>() / k.len() as f64
        };
        assert!(spread(0) >= spread(1) && spread(1) >= spread(2) && spread(2) > 0.0);
        // Held-out poses (another seed), turned and moved, with and without a hint.
        let brute = |p: &JointPositions| {
            let c = canonical(p);
            prior
                .library
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    (
                        c.0.iter()
                            .zip(&q.0)
                            .map(|(a, b)| (a - b).norm_squared())
                            .sum::<f64>(),
                        i,
                    )
                })
                .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
        };
        for (k, p) in synthetic::poses(60, 11).iter().enumerate() {
            let moved = JointPositions(
                turned(p, 0.7 * k as f64)
                    .0
                    .map(|x| x + Vector3::new(0.3, -1.0, -4.0)),
            );
            let (want, wi) = brute(&moved);
            let want = (want / JOINT_COUNT as f64).sqrt();
            for hint in [None, Some(k), Some(wi)] {
                let (d, i) = prior.nearest_in_library(&moved, hint);
                // The search sums in single precision.
                assert!(
                    (d - want).abs() < 1e-6,
                    "pose {k}, hint {hint:?}: {d} vs {want}"
                );
                assert_eq!(i, wi, "pose {k}");
            }
        }
    }

    #[test]
    fn the_bounded_joint_look_up_finds_what_trying_every_turn_finds() {
        use rand::{Rng, SeedableRng};
        let prior = PosePrior::from_joint_positions(&synthetic::poses(800, 5)).expect("prior");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        // Every pose at every turn, its residual from its own projected points (centred, the best
        // positive scale): the look-up's answer with nothing passed over.
        let brute = |observed: &[(Joint, Vector2<f64>)], yaws: &[f64], k: usize| {
            let n = observed.len() as f64;
            let qc = observed.iter().map(|(_, q)| q).sum::<Vector2<f64>>() / n;
            let mut all: Vec<(usize, f64, f64)> = Vec::new();
            for (pi, pose) in prior.poses.iter().enumerate() {
                for &yaw in yaws {
                    let (c, s) = (yaw.cos(), yaw.sin());
                    let pts: Vec<Vector2<f64>> = observed
                        .iter()
                        .map(|(j, _)| {
                            let p = pose.get(*j);
                            Vector2::new(p.x * c + p.z * s, p.y)
                        })
                        .collect();
                    let pc = pts.iter().sum::<Vector2<f64>>() / n;
                    let (mut pp, mut pq, mut qq) = (0.0, 0.0, 0.0);
                    for (p, (_, q)) in pts.iter().zip(observed) {
                        pp += (p - pc).norm_squared();
                        pq += (p - pc).dot(&(q - qc));
                        qq += (q - qc).norm_squared();
                    }
                    if pp > 1e-12 && pq > 0.0 {
                        all.push((pi, yaw, (qq - pq * pq / pp).max(0.0)));
                    }
                }
            }
            all.sort_by(|a, b| a.2.total_cmp(&b.2));
            all.truncate(k);
            all
        };
        for (t, truth) in synthetic::poses(30, 17).iter().enumerate() {
            // Some drawings lack the legs or an arm; the observed joints are a turned held-out
            // pose, scaled into pixels, with a little noise.
            let yaw = rng.gen_range(0.0..std::f64::consts::TAU);
            let p = turned(truth, yaw);
            let drop = t % 3;
            let observed: Vec<(Joint, Vector2<f64>)> = Joint::ALL
                .iter()
                .filter(|j| match drop {
                    1 => !matches!(
                        j,
                        Joint::KneeL | Joint::AnkleL | Joint::KneeR | Joint::AnkleR
                    ),
                    2 => !matches!(j, Joint::ElbowR | Joint::WristR),
                    _ => true,
                })
                .map(|&j| {
                    let x = p.get(j);
                    let noise = Vector2::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0));
                    (
                        j,
                        Vector2::new(x.x, x.y) * 250.0 + Vector2::new(400.0, 300.0) + noise,
                    )
                })
                .collect();
            for (centre, spread, steps, k) in [
                (0.0, std::f64::consts::PI, 24, 3),
                (0.0, std::f64::consts::PI, 16, 1),
                (yaw + 0.2, 0.7, 7, 5),
            ] {
                let yaws = look_up_yaws(centre, spread, steps);
                let want = brute(&observed, &yaws, k);
                let got = prior.nearest_by_joints(&observed, centre, spread, steps, k);
                assert_eq!(got.len(), want.len(), "drawing {t}");
                for (g, w) in got.iter().zip(&want) {
                    assert_eq!((g.0, g.1), (w.0, w.1), "drawing {t}, k {k}");
                    assert!(
                        (g.4 - w.2).abs() <= 1e-6 * (1.0 + w.2),
                        "drawing {t}: {g:?} {w:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn chain_density_is_the_parzen_window_of_the_library_chains() {
        // Known answer: a library of one symmetric pose (the rest pose) holds two chain
        // configurations per kind, left and mirrored right, identical: two centres of share ½.
        // At its own chains the relative density is m·Σ wᵢ = 2; at a chain whose configuration
        // is d away it is 2·exp(−d²/2h²); beyond 3h nothing counts.
        let rest = Skeleton::standard().rest_positions();
        let prior = PosePrior::from_joint_positions(&[rest]).expect("prior");
        assert_eq!(prior.arm_density.len(), 2);
        let total: f32 = prior.leg_density.shares.iter().sum();
        assert!((total - 1.0).abs() < 1e-6);
        let h = 0.2;
        for c in 0..4 {
            let rho = prior.chain_density(&rest, c, h).expect("a chain");
            assert!((rho - 2.0).abs() < 1e-5, "chain {c}: {rho}");
        }
        // The left forearm turned 20° about the vertical: only its lower direction changes.
        let mut bent = rest;
        let el = bent.get(Joint::ElbowL);
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 20f64.to_radians());
        bent.set(Joint::WristL, el + turn * (bent.get(Joint::WristL) - el));
        let (a, b) = (
            chain_point(&rest, 0).expect("a chain"),
            chain_point(&bent, 0).expect("a chain"),
        );
        let d2 = f64::from(chain_sq(&a, &b));
        assert!(d2 > 0.1 && d2 < 9.0 * h * h, "{d2}");
        let rho = prior.chain_density(&bent, 0, h).expect("a chain");
        let want = 2.0 * (-d2 / (2.0 * h * h)).exp();
        assert!((rho - want).abs() < 1e-4 * want.max(1.0), "{rho} vs {want}");
        // The right arm is untouched, and far off is nothing at all.
        assert!((prior.chain_density(&bent, 1, h).expect("a chain") - 2.0).abs() < 1e-5);
        let mut up = rest;
        let sh = up.get(Joint::ShoulderL);
        up.set(Joint::ElbowL, sh + Vector3::new(0.0, 0.3, 0.0));
        up.set(Joint::WristL, sh + Vector3::new(0.0, 0.55, 0.0));
        assert_eq!(prior.chain_density(&up, 0, h), Some(0.0));
    }

    /// The plain greedy loop the parallel, pruned sampler stands for: each pick the first
    /// element farthest from the picks before it, each element owned by the first nearest pick.
    fn plain_farthest_first<T>(
        all: &[T],
        max: usize,
        dist: impl Fn(&T, &T) -> f64,
    ) -> (Vec<usize>, Vec<usize>) {
        let mut picks = vec![0];
        let mut near: Vec<f64> = all.iter().map(|p| dist(p, &all[0])).collect();
        let mut owners = vec![0; all.len()];
        while picks.len() < max {
            let (best, _) =
                near.iter().enumerate().fold(
                    (0, -1.0),
                    |acc, (i, &d)| if d > acc.1 { (i, d) } else { acc },
                );
            let k = picks.len();
            picks.push(best);
            for ((d, o), p) in near.iter_mut().zip(owners.iter_mut()).zip(all) {
                let e = dist(p, &all[best]);
                if e < *d {
                    *d = e;
                    *o = k;
                }
            }
        }
        (picks, owners)
    }

    #[test]
    fn the_pruned_farthest_point_sampler_picks_as_the_plain_loop_on_any_number_of_threads() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Clustered chains with exact repeats (ties in distance and in ownership), fewer distinct
        // points than picks in one case (the sampler then picks an element twice).
        let centres: Vec<ChainPoint> = (0..12)
            .map(|_| std::array::from_fn(|_| rng.gen_range(-1.0..1.0)))
            .collect();
        let chains: Vec<ChainPoint> = (0..3000)
            .map(|i| {
                let c = centres[i % centres.len()];
                if i % 7 == 0 {
                    c
                } else {
                    c.map(|x| x + rng.gen_range(-0.05f32..0.05))
                }
            })
            .collect();
        let few: Vec<ChainPoint> = chains.iter().step_by(50).take(40).copied().collect();
        let few: Vec<ChainPoint> = few.iter().chain(&few).copied().collect();
        let poses = synthetic::poses(600, 5);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a pool");
            pool.install(|| {
                for max in [1, 5, 200, 900] {
                    assert_eq!(
                        farthest_first(&chains, max, chain_distance),
                        plain_farthest_first(&chains, max, chain_distance),
                        "chains, {max} picks, {threads} threads"
                    );
                }
                let (picks, owners) = farthest_first(&few, 60, chain_distance);
                assert_eq!(
                    (picks.clone(), owners),
                    plain_farthest_first(&few, 60, chain_distance)
                );
                assert!(
                    picks.len() == 60 && picks[40..].iter().all(|&i| i == 0),
                    "{picks:?}"
                );
                assert_eq!(
                    farthest_first(&poses, 150, JointPositions::mean_distance),
                    plain_farthest_first(&poses, 150, JointPositions::mean_distance),
                    "poses, {threads} threads"
                );
            });
        }
    }

    #[test]
    fn chain_weights_are_shares_and_the_posterior_follows_the_evidence() {
        // Thinning keeps a share per configuration: every frame's chain is counted once.
        let all: Vec<ChainPoint> = (0..50)
            .map(|i| [i as f32 * 0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
            .chain(std::iter::repeat_n([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], 150))
            .collect();
        let (kept, counts) = farthest_chains(&all, 5);
        assert_eq!(kept.len(), 5);
        assert_eq!(counts.iter().sum::<f32>(), 200.0);
        let heavy = kept
            .iter()
            .position(|k| k == &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
            .expect("the repeated configuration is kept");
        assert!(counts[heavy] >= 150.0);
        // Known answers on the library's own chains: evidence that names one library
        // configuration sharply gives back that configuration; no evidence at all gives the
        // share-weighted mean direction, whatever the pose's place.
        let poses = synthetic::poses(200, 3);
        let prior = PosePrior::from_joint_positions(&poses).expect("prior");
        let mut p = turned(&poses[11], 0.7);
        for x in p.0.iter_mut() {
            *x += Vector3::new(0.3, 0.0, -4.0);
        }
        let (m0, e0) = (p.get(Joint::KneeL), p.get(Joint::AnkleL));
        let sharp_m = |m: &Vector3<f64>| (m - m0).norm_squared() * 1e6;
        let sharp_e = |e: &Vector3<f64>| (e - e0).norm_squared() * 1e6;
        let (m, e) = prior
            .chain_posterior(&p, 2, sharp_m, sharp_e, |_, _| true)
            .expect("a chain");
        assert!(
            (m - m0).norm() < 0.02 && (e - e0).norm() < 0.02,
            "{m:?} {e:?}"
        );
        let (m, _) = prior
            .chain_posterior(&p, 2, |_| 0.0, |_| 0.0, |_, _| true)
            .expect("a chain");
        let f = torso_frame(&p, false).expect("a frame");
        let l1 = (m0 - p.get(Joint::HipL)).norm();
        let mut mean = Vector3::zeros();
        for (q, &w) in prior.leg_chains.iter().zip(&prior.leg_chain_weights) {
            mean += (f[0] * f64::from(q[0]) + f[1] * f64::from(q[1]) + f[2] * f64::from(q[2]))
                * f64::from(w);
        }
        let want = p.get(Joint::HipL) + mean.normalize() * l1;
        assert!((m - want).norm() < 1e-6, "{m:?} vs {want:?}");
        // Nothing accepted: no answer.
        assert!(prior
            .chain_posterior(&p, 2, sharp_m, sharp_e, |_, _| false)
            .is_none());
    }

    #[test]
    fn empty_or_degenerate_priors_are_errors() {
        assert_eq!(
            PosePrior::from_joint_positions(&[]).unwrap_err(),
            PriorError::Empty
        );
        assert_eq!(
            PosePrior::from_joint_positions(&[JointPositions::zeros()]).unwrap_err(),
            PriorError::BadPose(0)
        );
    }

    #[test]
    fn the_legs_together_are_read_under_the_library_s_strides_not_each_leg_alone() {
        // Known answer: a library of one stride (the left thigh swung forward by 30°, the right
        // back by 30°, shins along them) holds, with its mirror, two leg-pair configurations of
        // share ½ each, 4 apart (squared: each leg's two directions each move by 2 sin 30° = 1
        // along z), beyond the 3h cut at h = 0.5. At the stride the density is m·Σ wᵢ kᵢ = 2·½ =
        // 1, and at its mirror the same. Both thighs forward matches each centre in one leg and
        // misses by about 2 (squared) in the other: 2·(½ e⁻⁴ + ½ e⁻⁴) = 2 e⁻⁴. Each leg alone is as
        // common in both readings, and that is what the chains' own densities see.
        let rest = Skeleton::standard().rest_positions();
        let swung = |p: &JointPositions, hip: Joint, knee: Joint, ankle: Joint, deg: f64| {
            let mut q = *p;
            let h = q.get(hip);
            let turn = Rotation3::from_axis_angle(&Vector3::x_axis(), -deg.to_radians());
            for j in [knee, ankle] {
                q.set(j, h + turn * (p.get(j) - h));
            }
            q
        };
        let left =
            |p: &JointPositions, deg| swung(p, Joint::HipL, Joint::KneeL, Joint::AnkleL, deg);
        let right =
            |p: &JointPositions, deg| swung(p, Joint::HipR, Joint::KneeR, Joint::AnkleR, deg);
        let stride = right(&left(&rest, 30.0), -30.0);
        assert!(stride.get(Joint::KneeL).z > 0.1 && stride.get(Joint::KneeR).z < -0.1);
        let mirror = right(&left(&rest, -30.0), 30.0);
        let forward = right(&left(&rest, 30.0), 30.0);
        let prior = PosePrior::from_joint_positions(&[stride]).expect("prior");
        assert_eq!(prior.leg_pairs.shares, vec![0.5, 0.5]);
        let h = 0.5;
        let rho = |p: &JointPositions| prior.leg_pair_density(p, h).expect("legs");
        let near = |a: f64, b: f64| (a - b).abs() < 2e-4 * b.max(1e-3);
        assert!(near(rho(&stride), 1.0), "{}", rho(&stride));
        assert!(near(rho(&mirror), 1.0), "{}", rho(&mirror));
        let point = |p: &JointPositions, swapped| leg_pair_point(p, swapped).expect("legs");
        let kernel = |d: f32| {
            let d = f64::from(d);
            if d < 9.0 * h * h {
                (-d / (2.0 * h * h)).exp()
            } else {
                0.0
            }
        };
        let apart = chain_sq(&point(&stride, false), &point(&stride, true));
        assert!(f64::from(apart) > 9.0 * h * h, "{apart}");
        let (d1, d2) = (
            chain_sq(&point(&forward, false), &point(&stride, false)),
            chain_sq(&point(&forward, false), &point(&stride, true)),
        );
        assert!(
            (d1 - 2.0).abs() < 0.1 && (d2 - 2.0).abs() < 0.1,
            "{d1}, {d2}"
        );
        let both = 2.0 * (0.5 * kernel(d1) + 0.5 * kernel(d2));
        assert!(near(rho(&forward), both), "{} vs {both}", rho(&forward));
        assert!(rho(&forward) < 0.05);
        // Each leg alone: the same density in the stride and with both legs forward.
        for c in [2, 3] {
            let (a, b) = (
                prior.chain_density(&stride, c, 0.2).expect("a leg"),
                prior.chain_density(&forward, c, 0.2).expect("a leg"),
            );
            assert!(
                (a - 1.0).abs() < 1e-5 && (b - 1.0).abs() < 1e-5,
                "leg {c}: {a}, {b}"
            );
        }
        // Far from every stride (both legs kicked up to the front) there is nothing.
        let kicked = right(&left(&rest, 90.0), 90.0);
        assert_eq!(prior.leg_pair_density(&kicked, h), Some(0.0));
    }

    #[test]
    fn the_kernel_s_exponential_is_good_to_a_ten_thousandth_within_its_cut() {
        for i in 0..=4500 {
            let x = i as f32 / 1000.0;
            let (got, want) = (f64::from(exp_neg(x)), (-f64::from(x)).exp());
            assert!(
                (got - want).abs() <= 1e-4 * want,
                "x = {x}: {got} vs {want}"
            );
        }
    }
}
