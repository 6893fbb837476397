//! Reading an unlabelled stick figure as a body: which drawn line is which part.
//!
//! The drawing is parsed as a joint graph, a pictorial-structure search over the body's tree
//! (Felzenszwalb & Huttenlocher 2005) whose parts are the drawn lines. Every drawn line, either way
//! round, is tried as the torso (pelvis → neck). The head is the circle or the short line at the
//! neck end. An upper limb is a line that starts near the neck (arms: at a shoulder, or at the neck
//! itself as children draw them) or near the pelvis (legs: at a hip or at the pelvis); its lower
//! limb is the line that starts where it ends, and a straight limb drawn as one line is split at the
//! library's bone-length ratio. A candidate costs the squared gaps of its junctions in units of a
//! junction tolerance σ_J (Σ (gap / σ_J)², the negative log-likelihood of Gaussian junction noise up
//! to a constant), plus fixed costs for lines (and a head circle) it leaves unexplained and parts
//! it leaves missing, plus how far the midpoints of its two arms' and two legs' start points sit
//! across the spine (shoulders and hips are symmetric about it, so a limb read from its far end —
//! a hand at the chin taken for a shoulder — costs there).
//!
//! Left and right, and so front and back, are not settled here: a [`Parse`] holds the two arm chains
//! and the two leg chains in no particular order, and [`Parse::labelled`] names them for each of
//! the four assignments, for the library and the filter to decide between.

use crate::segments::{Drawing, HeadCircle, LineSegment};
use ekonte_motion::{Joint, Part, JOINT_COUNT};
use nalgebra::Vector2;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};

/// Junction tolerance σ_J, as a share of the figure's extent (endpoints of lines that meet at a
/// joint are this far apart, one standard deviation; a noisy drawing's ends are ~2–3 % apart).
pub const JUNCTION_SD: f64 = 0.03;
/// How far from the neck a shoulder may be drawn, as a share of the figure's extent (a shoulder is
/// ≤ 0.2 m from the neck on a body ~1.6 m tall in the drawing).
const SHOULDER_REACH: f64 = 0.13;
/// How far from the pelvis a hip may be drawn, as a share of the figure's extent.
const HIP_REACH: f64 = 0.08;
/// Cost of a drawn line (longer than 5 % of the extent) that no part explains.
const UNEXPLAINED: f64 = 5.0;
/// Cost of a limb chain that is not drawn at all.
const MISSING_LIMB: f64 = 9.0;
/// Cost of a lower limb not drawn (an upper limb alone).
const MISSING_LOWER: f64 = 4.0;
/// Cost of reading one straight line as a whole limb (two parts).
const STRAIGHT_LIMB: f64 = 1.0;
/// Cost of a head that is not drawn.
const MISSING_HEAD: f64 = 5.0;
/// The largest circle read as a hand, as a share of the torso line's length.
const HAND_RADIUS: f64 = 0.12;
/// The longest line read as a foot, as a share of the figure's extent (a foot is 0.15 m of a body
/// ~1.6 m tall).
const FOOT_MAX: f64 = 0.15;
/// A shin drawn shorter than this share of its thigh costs more the shorter it is (a foot at the
/// end of a straight leg drawn in one line is no shin).
const SHORT_SHIN: f64 = 0.35;
/// Cost of reading a line as a foot at a leg's end.
const FOOT: f64 = 0.5;
/// How far apart (share of the extent) a line and its retrace may be drawn.
const RETRACE_OFF: f64 = 0.01;
/// Cost of a line left over as a retrace of a line in use (instead of [`UNEXPLAINED`]).
const RETRACE: f64 = 1.0;
/// Cost of reading a short tail dropped from a stroke's end as a lower limb.
const TAIL: f64 = 0.5;
/// How far (share of the extent) the midpoint of the arms' or legs' start points lies off the
/// spine on a clean drawing (perspective, the neck turned against the chest), beside the body's
/// own offset of its shoulders or hips off the spine ([`parse`]'s `off_spine`).
const SYMMETRY_SLACK: f64 = 0.006;
/// Weight of the arms' and legs' asymmetry about the spine (squared, in junction tolerances) in a
/// reading's cost.
const SYMMETRY_WEIGHT: f64 = 0.5;
/// Chain candidates kept per limb kind (arm, leg) for the joint search.
const CHAINS_KEPT: usize = 8;

type Seg = (Vector2<f64>, Vector2<f64>);

/// An upper limb with its lower limb, proximal ends first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    pub upper: Seg,
    pub lower: Option<Seg>,
    /// Indices of the drawing's segments used (the same twice for a split straight limb), and of
    /// a foot drawn at a leg's end.
    items: [Option<usize>; 3],
    cost: f64,
    /// Squared gap (px²) between the upper limb's end and a separately drawn lower limb's start.
    link: Option<f64>,
    /// The side its lines' labels give it (0 left, 1 right), when a line of it is labelled.
    side: Option<usize>,
}

/// The figure's head as drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Head {
    Line(Seg),
    Circle(HeadCircle),
}

/// One reading of which drawn line is which part.
#[derive(Clone, Debug, PartialEq)]
pub struct Parse {
    /// Pelvis → neck.
    pub torso: Seg,
    pub head: Option<Head>,
    /// The arm chains and the leg chains, in no particular order (left/right is open).
    pub arms: Vec<Chain>,
    pub legs: Vec<Chain>,
    /// Drawn lines no part explains.
    pub unexplained: usize,
    /// Junction, missing-part and unexplained-line cost (dimensionless, lower is better).
    pub cost: f64,
    /// Squared gaps (px²) of its junctions between separately drawn lines (neck and head, upper
    /// and lower limbs): they measure how carefully the figure was drawn.
    pub junction_gaps: Vec<f64>,
    /// Squared offsets (px²), across the torso line, of the midpoint of the two arms' start
    /// points from the neck and of the two legs' from the pelvis, past what the body and
    /// perspective allow. On the body the shoulders and the hips sit symmetrically about the
    /// spine, forward or back of it by the body's own offset, so these are the drawing's noise
    /// alone.
    pub symmetry_gaps: Vec<f64>,
    /// Which drawing segments it uses, sorted (two parses using the same lines the same way are
    /// one reading).
    key: Vec<(usize, u8)>,
}

/// The line's ends, the one nearer `to` first.
fn nearer_first(s: &LineSegment, to: &Vector2<f64>) -> Seg {
    if (s.a - to).norm() <= (s.b - to).norm() {
        (s.a, s.b)
    } else {
        (s.b, s.a)
    }
}

fn gap_cost(p: &Vector2<f64>, q: &Vector2<f64>, sigma: f64) -> f64 {
    ((p - q).norm() / sigma).powi(2)
}

/// Cost of a limb drawn starting `d` px from its torso end when it may start up to `reach` away.
fn reach_cost(d: f64, reach: f64, sigma: f64) -> f64 {
    ((d - reach).max(0.0) / sigma).powi(2)
}

impl Parse {
    /// The drawing's end-point noise, σ per coordinate as a share of `extent`, from the junction
    /// gaps (two independent ends each off by σ are apart by 2σ² per coordinate on average) and
    /// the symmetry gaps (1.5σ² across the torso): the pooled per-coordinate estimate; 0 without
    /// either. Junctions that meet exactly (pieces of one stroke, or a careful drawing) are left
    /// out; a figure drawn with its limbs in one stroke each has few junctions, so the symmetry
    /// of its shoulders and hips carries most of the evidence.
    pub fn noise_share(&self, extent: f64) -> f64 {
        // A junction's gap² has expectation 4σ² (two coordinates, two noisy ends); a symmetry
        // gap² 1.5σ² (one coordinate: the neck or pelvis, and the mean of two starts).
        let samples = 2 * self.junction_gaps.len() + self.symmetry_gaps.len();
        if samples == 0 || extent <= 0.0 {
            return 0.0;
        }
        let sum = self.junction_gaps.iter().sum::<f64>() / 2.0
            + self.symmetry_gaps.iter().sum::<f64>() / 1.5;
        (sum / samples as f64).sqrt() / extent
    }

    /// The larger side of the bounding box of the lines it reads as parts (and its head circle),
    /// pixels: the figure's own extent, without the lines it leaves unexplained (a ground line,
    /// a prop). Every line it uses is in its key, by index into `drawing`'s segments and then
    /// its tails.
    pub fn extent(&self, drawing: &Drawing) -> f64 {
        let n = drawing.segments.len();
        let lines = self.key.iter().filter_map(|&(i, _)| {
            if i < n {
                drawing.segments.get(i)
            } else {
                drawing.tails.get(i - n)
            }
        });
        let head = match self.head {
            Some(Head::Circle(c)) => Some([c.centre, Vector2::repeat(c.radius)]),
            _ => None,
        }
        .into_iter()
        .flat_map(|[c, r]| [c - r, c + r]);
        let (lo, hi) = crate::sketch::bounds_of(lines.flat_map(|l| [l.a, l.b]).chain(head));
        (hi - lo).max()
    }

    /// Whether naming the arms and legs as [`Parse::labelled`] would (`swap_arms` / `swap_legs`)
    /// keeps every labelled line's side: a limb drawn with a label is on the side it says.
    pub fn keeps_labels(&self, swap_arms: bool, swap_legs: bool) -> bool {
        let keeps = |chains: &[Chain], swap: bool| {
            chains.iter().enumerate().all(|(k, c)| {
                let at = if swap { 1 - k.min(1) } else { k.min(1) };
                c.side.is_none_or(|s| s == at)
            })
        };
        keeps(&self.arms, swap_arms) && keeps(&self.legs, swap_legs)
    }

    /// The drawing's lines labelled with their parts, proximal end first, arms and legs named as
    /// given (`swap_arms` / `swap_legs` exchange left and right). The first arm chain is the left
    /// one unless swapped.
    pub fn labelled(&self, swap_arms: bool, swap_legs: bool) -> Vec<LineSegment> {
        let mut out = vec![LineSegment {
            a: self.torso.0,
            b: self.torso.1,
            part: Some(Part::Torso),
        }];
        if let Some(Head::Line((a, b))) = self.head {
            out.push(LineSegment {
                a,
                b,
                part: Some(Part::Head),
            });
        }
        let mut name = |chains: &[Chain], swap: bool, parts: [(Part, Part); 2]| {
            for (k, c) in chains.iter().enumerate() {
                let (upper, lower) = parts[if swap { 1 - k.min(1) } else { k.min(1) }];
                out.push(LineSegment {
                    a: c.upper.0,
                    b: c.upper.1,
                    part: Some(upper),
                });
                if let Some((a, b)) = c.lower {
                    out.push(LineSegment {
                        a,
                        b,
                        part: Some(lower),
                    });
                }
            }
        };
        name(&self.arms, swap_arms, ARM_PARTS);
        name(&self.legs, swap_legs, LEG_PARTS);
        out
    }
}

/// The left and right arm's parts (upper, lower).
const ARM_PARTS: [(Part, Part); 2] = [
    (Part::UpperArmL, Part::ForearmL),
    (Part::UpperArmR, Part::ForearmR),
];
/// The left and right leg's parts (upper, lower).
const LEG_PARTS: [(Part, Part); 2] = [(Part::ThighL, Part::ShinL), (Part::ThighR, Part::ShinR)];

/// The side (0 left, 1 right) a line labelled `label` takes as the upper (`lower` false) or lower
/// part of one of `parts`' chains: `Ok(None)` unlabelled, `Err(())` when the label is another
/// part's.
fn side_of(
    label: Option<Part>,
    parts: &[(Part, Part); 2],
    lower: bool,
) -> Result<Option<usize>, ()> {
    let Some(label) = label else { return Ok(None) };
    parts
        .iter()
        .position(|&(u, l)| label == if lower { l } else { u })
        .map(Some)
        .ok_or(())
}

/// Limb chains of `parts` (an arm's or a leg's, left and right) that could hang from `root` (the
/// neck for arms, the pelvis for legs), cheapest first, at most [`CHAINS_KEPT`]. A labelled line
/// takes only its own part, on its own side; `retraces` are each line's retraces ([`retraced`]).
#[allow(clippy::too_many_arguments)]
fn chains(
    segs: &[LineSegment],
    taken: &[bool],
    root: &Vector2<f64>,
    reach: f64,
    ratio: f64,
    sigma: f64,
    min_len: f64,
    hints: &[Vec<Vector2<f64>>],
    tails: &[LineSegment],
    parts: &[(Part, Part); 2],
    retraces: &[u64],
) -> Vec<Chain> {
    let mut out: Vec<Chain> = Vec::with_capacity(CHAINS_KEPT + 1);
    for (i, u) in segs.iter().enumerate() {
        if taken[i] || u.length() < min_len {
            continue;
        }
        let Ok(side) = side_of(u.part, parts, false) else {
            continue;
        };
        for (s, e) in [(u.a, u.b), (u.b, u.a)] {
            let start = reach_cost((s - root).norm(), reach, sigma);
            // A limb pointing back at its root is read the other way round.
            if (e - root).norm() < (s - root).norm() {
                continue;
            }
            // Upper alone, or a straight limb drawn in one line.
            keep_cheapest(
                &mut out,
                Chain {
                    upper: (s, e),
                    lower: None,
                    items: [Some(i), None, None],
                    cost: start + MISSING_LOWER,
                    link: None,
                    side,
                },
            );
            // A labelled line is one part: it is split only when unlabelled.
            if u.part.is_none() {
                let (split, cost) = split_point(&s, &e, ratio, hints_of(hints, i));
                keep_cheapest(
                    &mut out,
                    Chain {
                        upper: (s, split),
                        lower: Some((split, e)),
                        items: [Some(i), Some(i), None],
                        cost: start + cost,
                        link: None,
                        side,
                    },
                );
            }
            // A tail of the same stroke (a lower limb seen nearly end-on) may be the lower limb.
            for (k, t) in tails.iter().enumerate() {
                let link = gap_cost(&t.a, &e, sigma);
                if link > 1.0 || taken[segs.len() + k] {
                    continue;
                }
                keep_cheapest(
                    &mut out,
                    Chain {
                        upper: (s, e),
                        lower: Some((t.a, t.b)),
                        items: [Some(i), Some(segs.len() + k), None],
                        cost: start + link + TAIL,
                        link: None,
                        side,
                    },
                );
            }
            for (j, v) in segs.iter().enumerate() {
                // (A line drawn again over the upper limb is no lower limb folded back on it.)
                if j == i || taken[j] || v.length() < min_len || retraces[i] & (1 << j) != 0 {
                    continue;
                }
                // The lower line's label, if any, is this chain's lower part on its side.
                let side = match (side, side_of(v.part, parts, true)) {
                    (_, Err(())) => continue,
                    (Some(a), Ok(Some(b))) if a != b => continue,
                    (a, Ok(b)) => a.or(b),
                };
                let (p, q) = nearer_first(v, &e);
                let link = gap_cost(&p, &e, sigma);
                if link > 16.0 {
                    continue;
                }
                // A shin drawn far shorter than its thigh is more likely a foot.
                let stub = if parts == &LEG_PARTS {
                    let r = (q - p).norm() / (e - s).norm().max(1e-9);
                    ((SHORT_SHIN - r).max(0.0) / 0.1).powi(2)
                } else {
                    0.0
                };
                keep_cheapest(
                    &mut out,
                    Chain {
                        upper: (s, e),
                        lower: Some((p, q)),
                        items: [Some(i), Some(j), None],
                        cost: start + link + stub,
                        link: Some((p - e).norm_squared()),
                        side,
                    },
                );
            }
        }
    }
    // A leg may end in a drawn foot: a short line from its ankle that ends in the air, not above
    // the ankle. It then explains itself (read beside the same leg without it; a foot is no part
    // of the body).
    if parts == &LEG_PARTS {
        let extent = sigma / JUNCTION_SD;
        let foot_at = |c: &Chain| {
            // (A leg with no shin drawn has no ankle to stand on.)
            let ankle = c.lower?.1;
            segs.iter()
                .enumerate()
                .filter(|&(k, f)| {
                    !taken[k]
                        && f.part.is_none()
                        && !c.items.contains(&Some(k))
                        && (min_len..=FOOT_MAX * extent).contains(&f.length())
                })
                .filter_map(|(k, f)| {
                    let (near, far) = nearer_first(f, &ankle);
                    let free = segs.iter().enumerate().all(|(o, g)| {
                        o == k || ((g.a - far).norm() > sigma && (g.b - far).norm() > sigma)
                    });
                    let gap = gap_cost(&near, &ankle, sigma);
                    (gap <= 1.0 && free && far.y >= ankle.y - sigma).then_some((k, gap))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
        };
        let feet: Vec<Chain> = out
            .iter()
            .filter_map(|c| {
                let (f, gap) = foot_at(c)?;
                let mut with_foot = *c;
                with_foot.items[2] = Some(f);
                with_foot.cost += gap + FOOT;
                Some(with_foot)
            })
            .collect();
        out.extend(feet);
        out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    }
    out
}

/// Puts `c` into `out`, the [`CHAINS_KEPT`] cheapest chains so far in cost order (a chain costing
/// the same as one kept goes after it, as a stable sort would put it).
fn keep_cheapest(out: &mut Vec<Chain>, c: Chain) {
    let at = out.partition_point(|o| o.cost.total_cmp(&c.cost).is_le());
    if at < CHAINS_KEPT {
        out.insert(at, c);
        out.truncate(CHAINS_KEPT);
    }
}

/// Where a straight line (s, e) holding two parts is split: at a drawn joint hint of that line in
/// its middle or within a tenth of its length of the bone ratio (nearest the bone ratio), else at
/// the bone ratio; with the cost of reading it so (a hint says a joint was drawn there, so it
/// costs less). `hints` are the line's own ([`hints_of`]).
fn split_point(
    s: &Vector2<f64>,
    e: &Vector2<f64>,
    ratio: f64,
    hints: &[Vector2<f64>],
) -> (Vector2<f64>, f64) {
    let d = e - s;
    let len2 = d.norm_squared();
    let mut best = (s + d * ratio, STRAIGHT_LIMB, f64::INFINITY);
    if len2 <= 0.0 {
        return (best.0, best.1);
    }
    for h in hints {
        let t = (h - s).dot(&d) / len2;
        // Inside the line's middle, or near where the bone ratio puts the joint (the neck of a
        // torso drawn on into its head sits 0.85–0.9 along it).
        let in_middle = (0.2..=0.85).contains(&t);
        let near_ratio = (t - ratio).abs() <= 0.1 && t < 0.97;
        if !in_middle && !near_ratio {
            continue;
        }
        let miss = (t - ratio).abs();
        if miss < best.2 {
            best = (*h, 0.3 * STRAIGHT_LIMB, miss);
        }
    }
    (best.0, best.1)
}

/// Whether `t` goes over `s` again (the same line drawn twice): both unlabelled, not meeting end
/// to end, nearly parallel ([`crate::segments::COLLINEAR_DEG`]), `t`'s ends within `off` of
/// `s`'s line, and the stretch they share along it at least 70 % of the shorter and half the
/// longer.
fn retraced(s: &LineSegment, t: &LineSegment, off: f64) -> bool {
    if s.part.is_some() || t.part.is_some() || s.length() <= 0.0 || t.length() <= 0.0 {
        return false;
    }
    // Lines that meet end to end are a joint (a limb folded back along its parent), not a
    // retrace, which is drawn a little apart all along.
    let meet = 0.25 * off;
    if [s.a, s.b]
        .iter()
        .any(|p| (p - t.a).norm() < meet || (p - t.b).norm() < meet)
    {
        return false;
    }
    let (ds, dt) = (s.direction(), t.direction());
    if ds.dot(&dt).abs() < crate::segments::COLLINEAR_DEG.to_radians().cos() {
        return false;
    }
    let across = |p: &Vector2<f64>| {
        let q = p - s.a;
        (q.x * ds.y - q.y * ds.x).abs()
    };
    if across(&t.a) > off || across(&t.b) > off {
        return false;
    }
    let along = |p: &Vector2<f64>| (p - s.a).dot(&ds);
    let (t0, t1) = {
        let (a, b) = (along(&t.a), along(&t.b));
        (a.min(b), b.max(a))
    };
    let shared = (t1.min(s.length()) - t0.max(0.0)).max(0.0);
    shared >= 0.7 * s.length().min(t.length()) && shared >= 0.5 * s.length().max(t.length())
}

/// A shoulder or hip line as drawn: one line, or two drawn out from the joint.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Girdle {
    items: [Option<usize>; 2],
    /// Its two outer ends, where the limbs start.
    ends: (Vector2<f64>, Vector2<f64>),
    /// The squared miss of the joint, in σ_J.
    cost: f64,
}

/// The drawn girdle through `joint` (a shoulder line through the neck, a hip line through the
/// pelvis) that misses it least, if any: unlabelled lines, not `skip`, across the spine `axis`
/// (unit; at least 55° to it: the shoulders and hips are level across an upright body at any
/// turn), no longer than `max_len` in all. Either one line that passes within 1.5 σ_J of the
/// joint between its first and last fifth (a line that ends at the joint is a limb from it), or
/// two that each start within 1.5 σ_J of it and go out opposite ways (within
/// [`crate::segments::COLLINEAR_DEG`]), as a T is drawn.
fn girdle(
    segs: &[LineSegment],
    skip: usize,
    joint: &Vector2<f64>,
    axis: &Vector2<f64>,
    (min_len, max_len): (f64, f64),
    sigma: f64,
) -> Option<Girdle> {
    let across = 55f64.to_radians().cos();
    let usable = |i: usize, g: &LineSegment| {
        i != skip
            && g.part.is_none()
            && g.length() >= min_len
            && g.direction().dot(axis).abs() <= across
    };
    let whole = segs
        .iter()
        .enumerate()
        .filter(|&(i, g)| usable(i, g) && g.length() <= max_len)
        .filter_map(|(i, g)| {
            let d = g.b - g.a;
            let t = (joint - g.a).dot(&d) / d.norm_squared();
            let miss = g.distance_to(joint) / sigma;
            ((0.2..=0.8).contains(&t) && miss <= 1.5).then_some(Girdle {
                items: [Some(i), None],
                ends: (g.a, g.b),
                cost: miss * miss,
            })
        });
    // Halves: each line from its end nearer the joint, outward.
    let halves: Vec<(usize, Vector2<f64>, Vector2<f64>, f64)> = segs
        .iter()
        .enumerate()
        .filter(|&(i, g)| usable(i, g))
        .filter_map(|(i, g)| {
            let (near, far) = nearer_first(g, joint);
            let miss = (near - joint).norm() / sigma;
            (miss <= 1.5).then_some((i, near, far, miss))
        })
        .collect();
    let opposite = -crate::segments::COLLINEAR_DEG.to_radians().cos();
    let split = halves.iter().enumerate().flat_map(|(k, a)| {
        halves[k + 1..].iter().filter_map(move |b| {
            let (da, db) = ((a.2 - a.1).normalize(), (b.2 - b.1).normalize());
            let long = (a.2 - a.1).norm() + (b.2 - b.1).norm();
            (da.dot(&db) <= opposite && long <= max_len).then_some(Girdle {
                items: [Some(a.0), Some(b.0)],
                ends: (a.2, b.2),
                cost: a.3.powi(2).max(b.3.powi(2)),
            })
        })
    });
    whole.chain(split).min_by(|a, b| a.cost.total_cmp(&b.cost))
}

/// Line `i`'s own joint hints ([`Drawing::joint_hints`]): a hint is a joint of the line it was
/// found on, whatever other line it stands near (two limbs drawn side by side are a few pixels
/// apart).
fn hints_of(hints: &[Vec<Vector2<f64>>], i: usize) -> &[Vector2<f64>] {
    hints.get(i).map_or(&[], Vec::as_slice)
}

fn uses(c: &Chain) -> impl Iterator<Item = usize> + '_ {
    c.items.iter().flatten().copied()
}

/// The indices of the bits set in `mask`, lowest first.
fn bits(mut mask: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let k = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            k
        })
    })
}

/// Squared gaps (px²) of a reading's junctions between separately drawn lines: each limb's
/// upper and lower line, and a head line drawn apart from the torso and the neck
/// ([`Parse::junction_gaps`]).
fn junction_gaps(
    neck: Vector2<f64>,
    head: Option<Seg>,
    arms: &[Chain],
    legs: &[Chain],
) -> Vec<f64> {
    let mut gaps: Vec<f64> = arms
        .iter()
        .chain(legs)
        .filter_map(|c| c.link)
        // Pieces of one stroke meet exactly: no evidence either way.
        .filter(|&g| g > 1e-6)
        .collect();
    if let Some((a, _)) = head {
        let g = (a - neck).norm_squared();
        if g > 1e-6 {
            gaps.push(g);
        }
    }
    gaps
}

/// The head's line when it is drawn apart from the torso's (its own item).
fn separate_head(head: Option<Head>, head_item: Option<usize>) -> Option<Seg> {
    match (head, head_item) {
        (Some(Head::Line(h)), Some(_)) => Some(h),
        _ => None,
    }
}

/// Squared offsets (px²) across the torso line of the arms' mean start from the neck and of the
/// legs' from the pelvis, less what `allow` allows (px, the arms' and the legs': the body's own
/// offset off the spine and perspective; [`Parse::symmetry_gaps`]).
fn symmetry_gaps(torso: Seg, arms: &[Chain], legs: &[Chain], allow: [f64; 2]) -> Vec<f64> {
    symmetry_gap_pair(torso, arms, legs, allow)
        .into_iter()
        .flatten()
        .collect()
}

/// [`symmetry_gaps`] in place: the arms' gap and the legs', where there are two to compare.
fn symmetry_gap_pair(
    torso: Seg,
    arms: &[Chain],
    legs: &[Chain],
    allow: [f64; 2],
) -> [Option<f64>; 2] {
    let (pelvis, neck) = torso;
    let Some(axis) = (neck - pelvis).try_normalize(1e-9) else {
        return [None, None];
    };
    let across = |chains: &[Chain], root: Vector2<f64>, allow: f64| {
        let [a, b] = chains else { return None };
        let off = (a.upper.0 + b.upper.0) / 2.0 - root;
        Some(((off.x * axis.y - off.y * axis.x).powi(2) - allow * allow).max(0.0))
    };
    [across(arms, neck, allow[0]), across(legs, pelvis, allow[1])]
}

/// A line drawn twice is drawn a little apart by the going over: of the line and its retraces
/// (`retraces`, by line), the reading takes whichever meets its neighbours best. The torso is the
/// one its arms and legs start most symmetrically about and its head line starts nearest; each
/// limb's upper and lower lines the two that meet most closely; the head line the one that starts
/// nearest the neck. Its junction and symmetry gaps are then those of the lines taken (the going
/// over says nothing of the drawing's noise). Its cost stays as it was parsed.
fn meet_over_retraces(
    p: &mut Parse,
    segs: &[LineSegment],
    retraces: &[u64],
    torso_item: usize,
    head_item: Option<usize>,
    allow: [f64; 2],
) {
    // The line as read and each of its retraces, oriented the same way.
    let versions = |seg: Seg, line: Option<usize>| {
        let again = line.and_then(|i| retraces.get(i)).copied().unwrap_or(0);
        std::iter::once(seg)
            .chain(bits(again).map(|j| nearer_first(&segs[j], &seg.0)))
            .collect::<Vec<_>>()
    };
    let best_of = |options: Vec<Seg>, cost: &dyn Fn(&Seg) -> f64| {
        // The first (as read) wins ties.
        options
            .into_iter()
            .map(|s| (cost(&s), s))
            .reduce(|a, b| if b.0 < a.0 { b } else { a })
            .map(|(_, s)| s)
    };
    let head_line = separate_head(p.head, head_item);
    let torso_cost = |t: &Seg| {
        symmetry_gaps(*t, &p.arms, &p.legs, allow)
            .iter()
            .sum::<f64>()
            + head_line.map_or(0.0, |h| (h.0 - t.1).norm_squared())
    };
    if let Some(t) = best_of(versions(p.torso, Some(torso_item)), &torso_cost) {
        p.torso = t;
    }
    let neck = p.torso.1;
    if let Some(h) = head_line {
        if let Some(h) = best_of(versions(h, head_item), &|s: &Seg| {
            (s.0 - neck).norm_squared()
        }) {
            p.head = Some(Head::Line(h));
        }
    }
    for c in p.arms.iter_mut().chain(p.legs.iter_mut()) {
        let (Some(lower), Some(_)) = (c.lower, c.link) else {
            continue;
        };
        let lowers = versions(lower, c.items[1]);
        let mut best = (f64::INFINITY, c.upper, lower);
        for u in versions(c.upper, c.items[0]) {
            for l in &lowers {
                let g = (l.0 - u.1).norm_squared();
                if g < best.0 {
                    best = (g, u, *l);
                }
            }
        }
        (c.upper, c.lower, c.link) = (best.1, Some(best.2), Some(best.0));
    }
    p.junction_gaps = junction_gaps(neck, separate_head(p.head, head_item), &p.arms, &p.legs);
    p.symmetry_gaps = symmetry_gaps(p.torso, &p.arms, &p.legs, allow);
}

/// At most two limb chains, one of [`pairs`]' choices, held in place (the parse weighs
/// thousands of them a drawing).
#[derive(Clone, Copy)]
struct Pair {
    chains: [Chain; 2],
    len: usize,
}

impl Pair {
    fn of(chains: &[Chain]) -> Pair {
        let none = Chain {
            upper: (Vector2::zeros(), Vector2::zeros()),
            lower: None,
            items: [None; 3],
            cost: 0.0,
            link: None,
            side: None,
        };
        let mut pair = Pair {
            chains: [none; 2],
            len: chains.len(),
        };
        pair.chains[..chains.len()].copy_from_slice(chains);
        pair
    }

    fn chains(&self) -> &[Chain] {
        &self.chains[..self.len]
    }
}

/// Choices of at most two disjoint chains from `chains` that avoid the items in `avoid` (a bit
/// mask): (chains, cost, items used), cheapest first, a missing chain costing [`MISSING_LIMB`].
fn pairs(chains: &[Chain], avoid: u64) -> Vec<(Pair, f64, u64)> {
    let masks: Vec<u64> = chains
        .iter()
        .map(|c| uses(c).fold(0u64, |m, i| m | 1 << i))
        .collect();
    // The choices as indices first (a pair is a few hundred bytes, and there are hundreds of
    // them): sorted by cost, then built once each, in order.
    let mut picks: Vec<([Option<usize>; 2], f64, u64)> = vec![([None; 2], 2.0 * MISSING_LIMB, 0)];
    for (i, a) in chains.iter().enumerate() {
        let ma = masks[i];
        if ma & avoid != 0 {
            continue;
        }
        picks.push(([Some(i), None], a.cost + MISSING_LIMB, ma));
        for (j, b) in chains.iter().enumerate().skip(i + 1) {
            let mb = masks[j];
            let same_side = a.side.is_some() && a.side == b.side;
            if mb & (avoid | ma) == 0 && !same_side {
                picks.push(([Some(i), Some(j)], a.cost + b.cost, ma | mb));
            }
        }
    }
    picks.sort_by(|a, b| a.1.total_cmp(&b.1));
    picks
        .into_iter()
        .map(|(ij, cost, used)| {
            let pair = match ij {
                [Some(i), Some(j)] => Pair::of(&[chains[i], chains[j]]),
                [Some(i), None] => Pair::of(&[chains[i]]),
                _ => Pair::of(&[]),
            };
            (pair, cost, used)
        })
        .collect()
}

/// The costs of the cheapest readings kept so far by the parse's searches together, at most
/// `cap` of them: once there are `cap`, a reading dearer than all of them cannot be among the
/// `cap` cheapest. The bound only falls, so a search that reads it late prunes less, never
/// wrongly.
struct Cheapest {
    cap: usize,
    costs: Mutex<Vec<f64>>,
    /// The dearest of the `cap` costs (∞ until there are `cap`), as the bits of an f64.
    bound: AtomicU64,
}

impl Cheapest {
    fn new(cap: usize) -> Self {
        Cheapest {
            cap,
            costs: Mutex::new(Vec::with_capacity(cap + 1)),
            bound: AtomicU64::new(f64::INFINITY.to_bits()),
        }
    }

    /// Whether no reading at `cost` or more can be among the cheapest.
    fn excludes(&self, cost: f64) -> bool {
        cost > f64::from_bits(self.bound.load(Ordering::Relaxed))
    }

    /// A reading kept at `cost`, in place of the one of its own key at `old` when there was one.
    /// (Should `old` have left the list and another reading cost the same, that one goes: the
    /// bound then stands higher than it might, which prunes less and is never wrong.)
    fn keep(&self, cost: f64, old: Option<f64>) {
        let mut costs = self.costs.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(i) = old.and_then(|o| costs.iter().position(|&c| c == o)) {
            costs.remove(i);
        }
        let at = costs.partition_point(|&c| c <= cost);
        costs.insert(at, cost);
        costs.truncate(self.cap);
        let bound = if costs.len() >= self.cap {
            costs[self.cap - 1]
        } else {
            f64::INFINITY
        };
        self.bound.store(bound.to_bits(), Ordering::Relaxed);
    }
}

fn mask(flags: &[bool]) -> u64 {
    flags
        .iter()
        .enumerate()
        .fold(0, |m, (i, &f)| if f { m | 1 << i } else { m })
}

/// The cheapest readings of a drawing with unlabelled lines, at most `max`, cheapest first.
/// `lengths` are the body's bone lengths (for splitting a straight limb); `off_spine` how far its
/// shoulders' and its hips' midpoints sit forward or back of its spine, as shares of its stature
/// ([`crate::prior::TypicalBody::off_spine`]), the drawing's extent standing for the figure's
/// height: seen from the side, its arms and legs start that much more off the torso's line on a
/// clean drawing, and that is no noise. A labelled line is read
/// only as its part (a labelled limb on its side, as [`Parse::keeps_labels`] tells the namings
/// that keep it there). Empty when every line is labelled (the drawing is its own reading) or
/// nothing could be a torso.
pub fn parse(
    drawing: &Drawing,
    lengths: &[f64; JOINT_COUNT],
    off_spine: [f64; 2],
    max: usize,
) -> Vec<Parse> {
    let segs = &drawing.segments;
    // (At most 64 lines: the search keeps its sets of lines as bit masks; a drawing of more is
    // read by the filter's own correspondence.)
    if segs.is_empty()
        || segs.len() + drawing.tails.len() > 64
        || segs.iter().all(|s| s.part.is_some())
        || max == 0
    {
        return Vec::new();
    }
    let ext = drawing.extent_px.max(1.0);
    let sigma = JUNCTION_SD * ext;
    // How far the arms' and the legs' mean start may lie off the spine on a clean drawing.
    let allow = off_spine.map(|o| (SYMMETRY_SLACK + o.max(0.0)) * ext);
    let min_len = 0.02 * ext;
    let ratio = |upper: Joint, lower: Joint| {
        let (u, l) = (lengths[upper.index()], lengths[lower.index()]);
        if u + l > 1e-9 {
            u / (u + l)
        } else {
            0.5
        }
    };
    let arm_ratio = ratio(Joint::ElbowL, Joint::WristL);
    let leg_ratio = ratio(Joint::KneeL, Joint::AnkleL);
    let hints = &drawing.joint_hints;
    let long_lines = mask(
        &segs
            .iter()
            .map(|s| s.length() > 0.05 * ext)
            .collect::<Vec<_>>(),
    );
    // Each line's retraces: the lines that go over it again (drawn twice, a little apart).
    let retraces: Vec<u64> = segs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let again: Vec<bool> = segs
                .iter()
                .enumerate()
                .map(|(j, t)| j != i && retraced(s, t, RETRACE_OFF * ext))
                .collect();
            mask(&again)
        })
        .collect();
    let any_retrace = retraces.iter().any(|&m| m != 0);
    // A labelled line is trusted: every reading explains it as its part.
    let labelled_lines = mask(&segs.iter().map(|s| s.part.is_some()).collect::<Vec<_>>());
    // A line may be read as the torso (head) when labelled so, or unlabelled while no line is.
    let labelled_as = |part: Part| segs.iter().any(|s| s.part == Some(part));
    let (torso_labelled, head_labelled) = (labelled_as(Part::Torso), labelled_as(Part::Head));
    let may_be =
        |s: &LineSegment, part: Part, labelled: bool| s.part.map_or(!labelled, |p| p == part);
    // Each line read as the torso is searched on its own, in parallel. Two readings with
    // different torso lines never share a key (the torso line is in it as the torso), so each
    // search keeps its own cheapest readings, and the cheapest of all are among them. Each also
    // prunes against the cheapest kept by all of them so far ([`Cheapest`]): a reading dearer
    // than those cannot be among the cheapest, whichever search finds it, so the result is the
    // one a single search over every torso line gives, however the searches interleave.
    let cheapest = Cheapest::new(max);
    let per_torso = |(ti, t): (usize, &LineSegment)| -> Vec<Parse> {
        let mut out: Vec<Parse> = Vec::new();
        let mut taken = vec![false; segs.len() + drawing.tails.len()];
        // No reading at `cost` or more gets in: this search's list is full and its dearest costs
        // no more, or all the searches together keep enough cheaper ones.
        let dearer = |out: &[Parse], cost: f64| {
            (out.len() >= max && out.last().is_some_and(|w| w.cost <= cost))
                || cheapest.excludes(cost)
        };
        // A labelled torso is the torso; no other labelled line is.
        if t.length() < 0.08 * ext || !may_be(t, Part::Torso, torso_labelled) {
            return out;
        }
        // Either way round; and the torso line may run on into the head (drawn in one line, or
        // merged with it when they continue each other): split at the bone ratio.
        let torso_ratio = ratio(Joint::Neck, Joint::Head);
        let options = [(t.a, t.b), (t.b, t.a)].into_iter().flat_map(|(p, e)| {
            let (split, _) = split_point(&p, &e, torso_ratio, hints_of(hints, ti));
            // A labelled torso line is the torso alone.
            let with_head = t.part.is_none().then_some((p, split, Some((split, e))));
            std::iter::once((p, e, None)).chain(with_head)
        });
        for (pelvis, neck, head_in_line) in options {
            let torso_len = (neck - pelvis).norm();
            // Figures are drawn upright more often than not.
            let upright = 2.0 * ((neck.y - pelvis.y) / torso_len).max(0.0);
            // Head options: the circle nearest the neck, the short lines starting at it, none.
            // A drawn circle is the head or a hand unless a better reading explains it: any
            // other circle is left unexplained (counted with the limbs, below).
            let mut heads: Vec<(Option<Head>, Option<usize>, f64)> = Vec::new();
            if let Some(h) = head_in_line {
                heads.push((Some(Head::Line(h)), None, STRAIGHT_LIMB));
            } else {
                heads.push((None, None, MISSING_HEAD));
            }
            let circle = drawing.circles.iter().min_by(|a, b| {
                ((a.centre - neck).norm() - a.radius)
                    .abs()
                    .total_cmp(&((b.centre - neck).norm() - b.radius).abs())
            });
            if let Some(c) = circle.filter(|_| head_in_line.is_none()) {
                // The circle starts where the head joint is, up to a neck's length (the head
                // bone, scaled by the torso) from the torso's end.
                let neck_len = torso_len * lengths[Joint::Head.index()]
                    / lengths[Joint::Neck.index()].max(1e-9);
                let ring = ((c.centre - neck).norm() - c.radius - neck_len).max(0.0);
                heads.push((Some(Head::Circle(*c)), None, (ring / (1.5 * sigma)).powi(2)));
            }
            let mut lines: Vec<(Option<Head>, Option<usize>, f64)> = Vec::new();
            // (With a circle drawn, a head line leaves it to be a hand or unexplained: only the
            // nearer lines are tried.)
            let circle_left = if drawing.circles.is_empty() {
                0.0
            } else {
                UNEXPLAINED
            };
            for (hi, h) in segs.iter().enumerate() {
                if hi == ti || h.length() < min_len || head_in_line.is_some() {
                    continue;
                }
                // A labelled head is the head; no other labelled line is.
                if !may_be(h, Part::Head, head_labelled) {
                    continue;
                }
                let (p, q) = nearer_first(h, &neck);
                let long = (h.length() / torso_len - 0.7).max(0.0) * 10.0;
                let cost = gap_cost(&p, &neck, sigma) + long * long;
                if cost + circle_left < 16.0 {
                    lines.push((Some(Head::Line((p, q))), Some(hi), cost));
                }
            }
            lines.sort_by(|a, b| a.2.total_cmp(&b.2));
            heads.extend(lines.into_iter().take(2));
            // Shoulder and hip lines, when drawn, explain themselves; read with and without.
            let spine = (neck - pelvis) / torso_len.max(1e-9);
            let lens = (min_len, 0.9 * torso_len);
            let shoulder_line = girdle(segs, ti, &neck, &spine, lens, sigma);
            let hip_line = girdle(segs, ti, &pelvis, &spine, lens, sigma);
            let mut girdles = vec![(None, None)];
            for s in [None, shoulder_line] {
                for h in [None, hip_line] {
                    let shared = s.zip(h).is_some_and(|(s, h)| {
                        s.items
                            .iter()
                            .flatten()
                            .any(|i| h.items.contains(&Some(*i)))
                    });
                    if (s.is_some() || h.is_some()) && !shared {
                        girdles.push((s, h));
                    }
                }
            }
            for ((head, head_item, head_cost), (shoulders, hips)) in heads
                .into_iter()
                .flat_map(|h| girdles.iter().map(move |&g| (h, g)))
            {
                let girdle_items: Vec<usize> = [shoulders, hips]
                    .iter()
                    .flatten()
                    .flat_map(|g| g.items.into_iter().flatten())
                    .collect();
                if head_item.is_some_and(|h| girdle_items.contains(&h)) {
                    continue;
                }
                taken.iter_mut().for_each(|x| *x = false);
                taken[ti] = true;
                if let Some(h) = head_item {
                    taken[h] = true;
                }
                for &g in &girdle_items {
                    taken[g] = true;
                }
                let girdle_cost: f64 = [shoulders, hips].iter().flatten().map(|g| g.cost).sum();
                let arm_chains = chains(
                    segs,
                    &taken,
                    &neck,
                    SHOULDER_REACH * ext,
                    arm_ratio,
                    sigma,
                    min_len,
                    hints,
                    &drawing.tails,
                    &ARM_PARTS,
                    &retraces,
                );
                let leg_chains = chains(
                    segs,
                    &taken,
                    &pelvis,
                    HIP_REACH * ext,
                    leg_ratio,
                    sigma,
                    min_len,
                    hints,
                    &drawing.tails,
                    &LEG_PARTS,
                    &retraces,
                );
                let base = head_cost + upright + girdle_cost;
                let taken_mask = mask(&taken);
                let arm_pairs = pairs(&arm_chains, 0);
                let leg_pairs = pairs(&leg_chains, 0);
                for (arms, arm_cost, arm_mask) in &arm_pairs {
                    let arms = arms.chains();
                    if dearer(&out, base + arm_cost) {
                        break;
                    }
                    for (legs, leg_cost, leg_mask) in &leg_pairs {
                        let legs = legs.chains();
                        // The pairs come cheapest first, and every cost added below is ≥ 0: once
                        // the list is full and this pair's own cost reaches its dearest reading,
                        // no later pair gets in.
                        if dearer(&out, base + arm_cost + leg_cost) {
                            break;
                        }
                        if leg_mask & arm_mask != 0 {
                            continue;
                        }
                        let used = taken_mask | arm_mask | leg_mask;
                        if labelled_lines & !used != 0 {
                            continue;
                        }
                        let unexplained = long_lines & !used;
                        // A line left over that goes over a line in use again is its retrace.
                        let retraced_lines = if any_retrace {
                            bits(unexplained)
                                .filter(|&k| retraces[k] & used != 0)
                                .count()
                        } else {
                            0
                        };
                        let unexplained_cost = UNEXPLAINED
                            * (unexplained.count_ones() as usize - retraced_lines) as f64
                            + RETRACE * retraced_lines as f64;
                        let symmetry = symmetry_gap_pair((pelvis, neck), arms, legs, allow);
                        // Shoulders and hips sit symmetrically about the spine: a limb read from
                        // its far end (a hand at the chin read as a shoulder) is off it.
                        let asymmetry: f64 = symmetry.iter().flatten().sum::<f64>()
                            / (1.5 * sigma * sigma)
                            * SYMMETRY_WEIGHT;
                        // A girdle's limbs start at its ends: a line read as one that no limb
                        // hangs from is a limb or a stray line, not a shoulder or hip line.
                        let hung: f64 = [(shoulders, arms), (hips, legs)]
                            .iter()
                            .filter_map(|(g, chains)| Some((g.as_ref()?.ends, chains)))
                            .map(|((a, b), chains)| {
                                if chains.is_empty() {
                                    return MISSING_LOWER;
                                }
                                chains
                                    .iter()
                                    .map(|c| {
                                        let s = c.upper.0;
                                        gap_cost(&s, &a, sigma).min(gap_cost(&s, &b, sigma))
                                    })
                                    .sum()
                            })
                            .sum();
                        // A small circle round an arm's end is its hand (a head's radius is about
                        // a fifth of the torso, a hand's under half that); one that is neither
                        // the head nor a hand is left unexplained.
                        let head_circle = match head {
                            Some(Head::Circle(c)) => Some(c),
                            _ => None,
                        };
                        let circles_left = drawing
                            .circles
                            .iter()
                            .filter(|c| {
                                Some(**c) != head_circle
                                    && !(c.radius <= HAND_RADIUS * torso_len
                                        && arms.iter().any(|a| {
                                            let wrist = a.lower.map_or(a.upper.1, |l| l.1);
                                            (wrist - c.centre).norm() <= c.radius + sigma
                                        }))
                            })
                            .count();
                        let cost = base
                            + arm_cost
                            + leg_cost
                            + asymmetry
                            + hung
                            + unexplained_cost
                            + UNEXPLAINED * circles_left as f64;
                        if dearer(&out, cost) {
                            continue;
                        }
                        let mut key: Vec<(usize, u8)> =
                            vec![(ti, if head_in_line.is_some() { 4 } else { 0 })];
                        if let Some(h) = head_item {
                            key.push((h, 1));
                        }
                        key.extend(girdle_items.iter().map(|&g| (g, 5)));
                        for c in arms {
                            key.extend(uses(c).map(|i| (i, 2)));
                        }
                        for c in legs {
                            key.extend(uses(c).map(|i| (i, 3)));
                        }
                        key.sort_unstable();
                        let mut p = Parse {
                            junction_gaps: junction_gaps(
                                neck,
                                separate_head(head, head_item),
                                arms,
                                legs,
                            ),
                            symmetry_gaps: symmetry.into_iter().flatten().collect(),
                            torso: (pelvis, neck),
                            head,
                            arms: arms.to_vec(),
                            legs: legs.to_vec(),
                            unexplained: unexplained.count_ones() as usize,
                            cost,
                            key,
                        };
                        let same = out.iter().position(|o| o.key == p.key);
                        if same.is_some_and(|i| out[i].cost <= p.cost) {
                            continue;
                        }
                        // (Only for a reading that goes in: it moves no cost.)
                        if any_retrace {
                            meet_over_retraces(&mut p, segs, &retraces, ti, head_item, allow);
                        }
                        cheapest.keep(p.cost, same.map(|i| out[i].cost));
                        match same {
                            Some(i) => out[i] = p,
                            None => out.push(p),
                        }
                        out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
                        out.truncate(max);
                    }
                }
            }
        }
        out
    };
    // In the order of the torso lines, then stably by cost: ties go as one search over the
    // lines in order would have kept them.
    let mut out: Vec<Parse> = segs
        .par_iter()
        .enumerate()
        .flat_map_iter(per_torso)
        .collect();
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    out.truncate(max);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segments;
    use crate::sketch::{Sketch, Stroke};

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn lengths() -> [f64; JOINT_COUNT] {
        let sk = ekonte_motion::Skeleton::standard();
        let mut l = [0.0; JOINT_COUNT];
        for j in Joint::ALL {
            l[j.index()] = sk.bone_length(j);
        }
        l
    }

    fn drawing(lines: &[(Vector2<f64>, Vector2<f64>)]) -> Drawing {
        let unlabelled: Vec<_> = lines.iter().map(|&(a, b)| (a, b, None)).collect();
        drawing_labelled(&unlabelled)
    }

    fn drawing_labelled(lines: &[(Vector2<f64>, Vector2<f64>, Option<Part>)]) -> Drawing {
        let strokes = lines
            .iter()
            .map(|&(a, b, part)| Stroke {
                points: vec![a, b],
                part,
            })
            .collect();
        segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid")).expect("lines")
    }

    /// A front-view figure's drawn joints, in `Joint::ALL`'s order (pelvis, neck, head, then the
    /// left arm, the right arm, the left leg and the right leg, each from its root).
    fn front_view() -> [Vector2<f64>; JOINT_COUNT] {
        [
            v(400.0, 300.0),
            v(400.0, 180.0),
            v(412.0, 152.0),
            v(430.0, 190.0),
            v(470.0, 250.0),
            v(520.0, 230.0),
            v(370.0, 190.0),
            v(340.0, 255.0),
            v(345.0, 320.0),
            v(415.0, 305.0),
            v(430.0, 390.0),
            v(435.0, 470.0),
            v(385.0, 305.0),
            v(360.0, 385.0),
            v(330.0, 460.0),
        ]
    }

    /// [`front_view`] with its shoulders and hips moved so that the lines between them pass the
    /// neck and the pelvis.
    fn girdled_view() -> [Vector2<f64>; JOINT_COUNT] {
        let mut f = front_view();
        for (j, p) in [
            (Joint::ShoulderL, v(430.0, 182.0)),
            (Joint::ShoulderR, v(370.0, 178.0)),
            (Joint::HipL, v(418.0, 301.0)),
            (Joint::HipR, v(382.0, 299.0)),
        ] {
            f[j.index()] = p;
        }
        f
    }

    /// A figure's ten parts as two-point lines, each from its proximal joint (`f` in
    /// `Joint::ALL`'s order, as [`front_view`]).
    fn part_lines(f: &[Vector2<f64>; JOINT_COUNT]) -> Vec<Seg> {
        Part::ALL
            .iter()
            .map(|p| {
                let (a, b) = p.joints();
                (f[a.index()], f[b.index()])
            })
            .collect()
    }

    #[test]
    fn the_front_view_fixture_is_in_joint_order() {
        let f = front_view();
        assert_eq!(Joint::ALL[0], Joint::Pelvis);
        assert_eq!(Joint::ALL[5], Joint::WristL);
        assert_eq!(Joint::ALL[14], Joint::AnkleR);
        assert!(f[Joint::Head.index()].y < f[Joint::Neck.index()].y);
    }

    /// The figure's extent is that of the lines read as its parts: a ground line under its feet,
    /// wider than the figure, is left unexplained and out of it.
    #[test]
    fn a_ground_line_is_no_part_of_the_figure_s_extent() {
        let f = front_view();
        let mut lines = part_lines(&f);
        let plain = drawing(&lines);
        // The figure spans x 330–520 and y 152–470: 318 px tall.
        assert!((plain.extent_px - 318.0).abs() < 1e-9);
        let best = &parse(&plain, &lengths(), [0.0; 2], 5)[0];
        assert_eq!(best.unexplained, 0);
        assert!((best.extent(&plain) - 318.0).abs() < 1e-9);
        lines.push((v(250.0, 490.0), v(600.0, 490.0)));
        let ground = drawing(&lines);
        assert!((ground.extent_px - 350.0).abs() < 1e-9);
        let best = &parse(&ground, &lengths(), [0.0; 2], 5)[0];
        assert_eq!(best.unexplained, 1);
        assert!((best.extent(&ground) - 318.0).abs() < 1e-9);
    }

    fn same(s: &LineSegment, a: Vector2<f64>, b: Vector2<f64>) -> bool {
        (s.a - a).norm() < 1.0 && (s.b - b).norm() < 1.0
    }

    /// A front-view figure, drawn in shuffled order and directions; every part is found, proximal
    /// end first, and the two left/right namings of each pair are the figure's two sides.
    #[test]
    fn a_shuffled_unlabelled_stick_figure_is_parsed_into_its_parts() {
        let [pelvis, neck, head, sh_l, el_l, wr_l, sh_r, el_r, wr_r, hip_l, kn_l, an_l, hip_r, kn_r, an_r] =
            front_view();
        let d = drawing(&[
            (kn_r, an_r),
            (head, neck),
            (el_l, sh_l),
            (pelvis, neck),
            (wr_r, el_r),
            (hip_l, kn_l),
            (el_l, wr_l),
            (an_l, kn_l),
            (sh_r, el_r),
            (kn_r, hip_r),
        ]);
        assert_eq!(d.segments.len(), 10, "{:?}", d.segments);
        let parses = parse(&d, &lengths(), [0.0; 2], 5);
        let best = &parses[0];
        assert!((best.torso.0 - pelvis).norm() < 1.0 && (best.torso.1 - neck).norm() < 1.0);
        assert_eq!(best.unexplained, 0);
        // One of the four namings is the truth, and its mirror is another.
        let truth = [
            (Part::Head, neck, head),
            (Part::UpperArmL, sh_l, el_l),
            (Part::ForearmL, el_l, wr_l),
            (Part::UpperArmR, sh_r, el_r),
            (Part::ForearmR, el_r, wr_r),
            (Part::ThighL, hip_l, kn_l),
            (Part::ShinL, kn_l, an_l),
            (Part::ThighR, hip_r, kn_r),
            (Part::ShinR, kn_r, an_r),
        ];
        let matches = |segs: &[LineSegment], mirror: bool| {
            truth.iter().all(|&(p, a, b)| {
                let p = if mirror {
                    crate::estimate::mirror_part(p)
                } else {
                    p
                };
                segs.iter().any(|s| s.part == Some(p) && same(s, a, b))
            })
        };
        let namings: Vec<Vec<LineSegment>> = [(false, false), (true, true)]
            .iter()
            .map(|&(a, l)| best.labelled(a, l))
            .collect();
        let straight = namings.iter().filter(|n| matches(n, false)).count();
        let mirrored = namings.iter().filter(|n| matches(n, true)).count();
        assert_eq!((straight, mirrored), (1, 1), "{namings:?}");
    }

    /// A child's figure: arms from the neck, legs from the pelvis, the head a circle, a straight
    /// arm as one line (split at the bone ratio).
    #[test]
    fn a_child_style_figure_with_a_straight_arm_is_parsed() {
        let (pelvis, neck) = (v(400.0, 300.0), v(400.0, 180.0));
        let wr_l = v(520.0, 180.0);
        let (el_r, wr_r) = (v(350.0, 240.0), v(360.0, 300.0));
        let (kn_l, an_l) = (v(430.0, 390.0), v(435.0, 470.0));
        let (kn_r, an_r) = (v(370.0, 390.0), v(350.0, 470.0));
        let circle: Vec<Vector2<f64>> = (0..=28)
            .map(|i| {
                let t = i as f64 / 28.0 * std::f64::consts::TAU;
                v(400.0, 150.0) + v(t.cos(), t.sin()) * 25.0
            })
            .collect();
        let mut strokes: Vec<Stroke> = [
            (neck, wr_l),
            (neck, el_r),
            (el_r, wr_r),
            (pelvis, neck),
            (pelvis, kn_l),
            (kn_l, an_l),
            (pelvis, kn_r),
            (kn_r, an_r),
        ]
        .iter()
        .map(|(a, b)| Stroke {
            points: vec![*b, *a],
            part: None,
        })
        .collect();
        strokes.push(Stroke {
            points: circle,
            part: None,
        });
        let d = segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid"))
            .expect("lines");
        let parses = parse(&d, &lengths(), [0.0; 2], 5);
        let best = &parses[0];
        assert!(matches!(best.head, Some(Head::Circle(_))));
        assert!((best.torso.1 - neck).norm() < 1.0, "{best:?}");
        assert_eq!(best.arms.len(), 2);
        assert_eq!(best.legs.len(), 2);
        let straight = best
            .arms
            .iter()
            .find(|c| (c.lower.map_or(c.upper.1, |l| l.1) - wr_l).norm() < 1.0)
            .expect("the straight arm");
        let lower = straight.lower.expect("split into two parts");
        let (ls, le) = lengths_of(&straight.upper, &lower);
        let sk = ekonte_motion::Skeleton::standard();
        let want = sk.bone_length(Joint::ElbowL)
            / (sk.bone_length(Joint::ElbowL) + sk.bone_length(Joint::WristL));
        assert!((ls / (ls + le) - want).abs() < 1e-6);
    }

    /// Known answer: legs drawn one stroke each, the left one's knee 7 px from the right one's
    /// line. The left leg bends by 25° at its knee (under a corner's 28°, so it is one straight
    /// line with a joint hint, the knee 6.5 % of the figure's extent off that line); the right one
    /// is straight. The bent leg is split at its own knee; the straight one at the bone ratio, not
    /// at the other leg's knee.
    #[test]
    fn a_slightly_bent_limb_drawn_in_one_stroke_is_split_at_its_own_knee() {
        let (pelvis, neck) = (v(400.0, 300.0), v(400.0, 180.0));
        let (hip_l, kn_l) = (v(410.0, 302.0), v(398.0, 400.0));
        let shin = {
            let t = (kn_l - hip_l).normalize();
            let turn = (-25f64).to_radians();
            v(
                t.x * turn.cos() - t.y * turn.sin(),
                t.x * turn.sin() + t.y * turn.cos(),
            )
        };
        let an_l = kn_l + shin * 95.0;
        let (hip_r, an_r) = (v(390.0, 302.0), v(392.0, 498.0));
        let strokes: Vec<Stroke> = [
            vec![pelvis, neck],
            vec![neck, v(460.0, 250.0)],
            vec![neck, v(340.0, 250.0)],
            vec![hip_l, kn_l, an_l],
            vec![hip_r, an_r],
        ]
        .into_iter()
        .map(|points| Stroke { points, part: None })
        .collect();
        let d = segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid"))
            .expect("lines");
        let ext = d.extent_px;
        let off = segments::point_segment_distance(&kn_l, &hip_l, &an_l) / ext;
        assert!(
            off > 0.06 && off < segments::BEND_MAX_OFF,
            "knee {off} of the extent off"
        );
        assert!(segments::point_segment_distance(&kn_l, &hip_r, &an_r) < 0.03 * ext);
        assert!(
            d.joint_hints
                .iter()
                .flatten()
                .any(|h| (h - kn_l).norm() < 1.0),
            "{:?}",
            d.joint_hints
        );
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        let leg_to = |ankle: Vector2<f64>| {
            *best
                .legs
                .iter()
                .find(|c| (c.lower.map_or(c.upper.1, |l| l.1) - ankle).norm() < 1.0)
                .expect("the leg")
        };
        let bent = leg_to(an_l);
        assert!((bent.upper.1 - kn_l).norm() < 1.0, "{bent:?}");
        let straight = leg_to(an_r);
        let lower = straight.lower.expect("split into two parts");
        let (ls, le) = lengths_of(&straight.upper, &lower);
        let sk = ekonte_motion::Skeleton::standard();
        let want = sk.bone_length(Joint::KneeL)
            / (sk.bone_length(Joint::KneeL) + sk.bone_length(Joint::AnkleL));
        assert!((ls / (ls + le) - want).abs() < 1e-6, "{straight:?}");
    }

    /// The front-view figure above with a shoulder line through its neck and a hip line through
    /// its pelvis: both explain themselves (nothing left unexplained) and the limbs are read from
    /// their ends, as without them.
    #[test]
    fn shoulder_and_hip_lines_are_read_as_girdles_the_limbs_hang_from() {
        let [pelvis, neck, head, sh_l, el_l, wr_l, sh_r, el_r, wr_r, hip_l, kn_l, an_l, hip_r, kn_r, an_r] =
            girdled_view();
        let d = drawing(&[
            (kn_r, an_r),
            (head, neck),
            (sh_r, sh_l),
            (el_l, sh_l),
            (pelvis, neck),
            (wr_r, el_r),
            (hip_l, kn_l),
            (el_l, wr_l),
            (hip_l, hip_r),
            (an_l, kn_l),
            (sh_r, el_r),
            (kn_r, hip_r),
        ]);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert_eq!(best.unexplained, 0, "{best:?}");
        assert!(same(
            &LineSegment {
                a: best.torso.0,
                b: best.torso.1,
                part: None
            },
            pelvis,
            neck
        ));
        let starts = |chains: &[Chain]| {
            let mut s: Vec<Vector2<f64>> = chains.iter().map(|c| c.upper.0).collect();
            s.sort_by(|a, b| a.x.total_cmp(&b.x));
            s
        };
        let near = |a: &[Vector2<f64>], b: &[Vector2<f64>]| {
            a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p - q).norm() < 1.0)
        };
        assert!(near(&starts(&best.arms), &[sh_r, sh_l]), "{:?}", best.arms);
        assert!(
            near(&starts(&best.legs), &[hip_r, hip_l]),
            "{:?}",
            best.legs
        );
        let named = best.labelled(false, false);
        for (a, b) in [(sh_l, el_l), (el_l, wr_l), (hip_l, kn_l), (kn_l, an_l)] {
            assert!(named.iter().any(|s| same(s, a, b)), "{named:?}");
        }
    }

    /// The same girdles, each drawn as two strokes out from the neck and the pelvis (a T): the
    /// halves are one girdle each, not arms from the neck and legs from the pelvis.
    #[test]
    fn girdles_drawn_out_from_the_middle_are_girdles() {
        let f = girdled_view();
        let [_, _, _, sh_l, _, _, sh_r, _, _, hip_l, _, _, hip_r, _, _] = f;
        let mut lines = part_lines(&f);
        lines.extend([
            ((sh_l + sh_r) / 2.0, sh_l),
            ((sh_l + sh_r) / 2.0, sh_r),
            ((hip_l + hip_r) / 2.0, hip_l),
            ((hip_l + hip_r) / 2.0, hip_r),
        ]);
        let d = drawing(&lines);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert_eq!(best.unexplained, 0, "{best:?}");
        for (chains, starts) in [(&best.arms, [sh_l, sh_r]), (&best.legs, [hip_l, hip_r])] {
            for s in starts {
                assert!(
                    chains.iter().any(|c| (c.upper.0 - s).norm() < 1.0),
                    "{best:?}"
                );
            }
        }
    }

    /// The front-view figure above with a foot drawn at each ankle, one of its legs straight and
    /// drawn as one line: the feet explain themselves and the straight leg is split into thigh
    /// and shin, not read whole as a thigh with its foot for a shin.
    #[test]
    fn feet_drawn_at_the_ankles_are_not_read_as_shins() {
        let [pelvis, neck, head, sh_l, el_l, wr_l, sh_r, el_r, wr_r, hip_l, kn_l, an_l, hip_r, _, _] =
            front_view();
        let an_r = v(375.0, 470.0);
        let d = drawing(&[
            (head, neck),
            (pelvis, neck),
            (sh_l, el_l),
            (el_l, wr_l),
            (sh_r, el_r),
            (el_r, wr_r),
            (hip_l, kn_l),
            (kn_l, an_l),
            (hip_r, an_r),
            (an_l, v(462.0, 474.0)),
            (an_r, v(350.0, 476.0)),
        ]);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert_eq!(best.unexplained, 0, "{best:?}");
        let straight = best
            .legs
            .iter()
            .find(|c| (c.upper.0 - hip_r).norm() < 1.0)
            .expect("the straight leg");
        let shin = straight.lower.expect("split into thigh and shin");
        assert!((shin.1 - an_r).norm() < 1.0, "{straight:?}");
        let bent = best
            .legs
            .iter()
            .find(|c| (c.upper.0 - hip_l).norm() < 1.0)
            .expect("the bent leg");
        assert!(
            (bent.upper.1 - kn_l).norm() < 1.0
                && bent.lower.is_some_and(|l| (l.1 - an_l).norm() < 1.0)
        );
    }

    /// The front-view figure above with its left upper arm gone over again 2 px off and its
    /// forearm short (pointing at the camera): the second line is left over as a retrace, not
    /// read as the forearm folded back along the upper arm.
    #[test]
    fn a_line_drawn_twice_is_a_retrace_not_a_folded_limb() {
        let mut f = front_view();
        f[Joint::WristL.index()] = v(476.0, 258.0);
        let [_, _, _, sh_l, el_l, wr_l, ..] = f;
        let again = v(1.5, -1.5);
        let mut lines = part_lines(&f);
        lines.push((el_l + again, sh_l + again));
        let d = drawing(&lines);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert_eq!(best.unexplained, 1, "{best:?}");
        let arm = best
            .arms
            .iter()
            .find(|c| (c.upper.1 - el_l).norm() < 3.0)
            .expect("the left arm");
        let forearm = arm.lower.expect("a forearm");
        assert!((forearm.1 - wr_l).norm() < 1.0, "{arm:?}");
    }

    /// The front-view figure above with its torso, left thigh and right forearm each gone over
    /// again 2.5 px off, and its left upper arm 2.5 px nearer the neck (where an arm's start is
    /// cheaper), the retraces drawn first: in each of the three best readings, whichever of a
    /// line and its retrace the parse took, the reading has the lines that meet (each within half
    /// a pixel of the figure's), and the going over is no evidence of noise (the drawing is
    /// exact: no gaps). Taken as parsed, a reading among them has the left thigh's retrace, 2.5 px
    /// off its shin.
    #[test]
    fn of_a_line_and_its_retrace_the_reading_takes_the_one_that_meets() {
        let f = front_view();
        let again = v(2.0, -1.5);
        let mut drawn: Vec<Seg> = [Part::Torso, Part::ThighL, Part::ForearmR]
            .iter()
            .map(|p| {
                let (a, b) = p.joints();
                (f[a.index()] + again, f[b.index()] + again)
            })
            .collect();
        let [_, neck, _, sh_l, el_l, ..] = f;
        let toward = (neck - sh_l).normalize() * 2.5;
        drawn.push((sh_l + toward, el_l + toward));
        drawn.extend(part_lines(&f));
        let d = drawing(&drawn);
        let parses = parse(&d, &lengths(), [0.0; 2], 3);
        assert_eq!(parses.len(), 3);
        let near = |s: &Seg, a: Joint, b: Joint| {
            (s.0 - f[a.index()]).norm() < 0.5 && (s.1 - f[b.index()]).norm() < 0.5
        };
        let has = |chains: &[Chain], (a, b, c): (Joint, Joint, Joint)| {
            chains
                .iter()
                .any(|ch| near(&ch.upper, a, b) && ch.lower.is_some_and(|l| near(&l, b, c)))
        };
        for p in &parses {
            assert_eq!(p.unexplained, 4, "{p:?}");
            assert!(near(&p.torso, Joint::Pelvis, Joint::Neck), "{:?}", p.torso);
            assert!(
                has(&p.legs, (Joint::HipL, Joint::KneeL, Joint::AnkleL)),
                "{:?}",
                p.legs
            );
            for arm in [
                (Joint::ShoulderL, Joint::ElbowL, Joint::WristL),
                (Joint::ShoulderR, Joint::ElbowR, Joint::WristR),
            ] {
                assert!(has(&p.arms, arm), "{:?}", p.arms);
            }
            assert!(p.junction_gaps.is_empty(), "{:?}", p.junction_gaps);
            assert_eq!(p.noise_share(d.extent_px), 0.0);
        }
    }

    /// The front-view figure above, its left hand raised beside its head and drawn as a small
    /// circle round the wrist, the right hand too: the head stays the drawn head line, and each
    /// circle is the hand at its arm's end.
    #[test]
    fn hands_drawn_as_circles_are_hands_not_the_head() {
        let mut f = front_view();
        for (j, p) in [
            (Joint::Head, v(404.0, 150.0)),
            (Joint::ElbowL, v(455.0, 160.0)),
            (Joint::WristL, v(420.0, 160.0)),
        ] {
            f[j.index()] = p;
        }
        let [_, neck, head, _, _, wr_l, _, _, wr_r, ..] = f;
        let ring = |c: Vector2<f64>| Stroke {
            points: crate::render::circle_points(c, 8.0, 20, 0.0),
            part: None,
        };
        let mut strokes: Vec<Stroke> = part_lines(&f)
            .into_iter()
            .map(|(a, b)| Stroke {
                points: vec![a, b],
                part: None,
            })
            .collect();
        strokes.extend([ring(wr_l), ring(wr_r)]);
        let d = segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid"))
            .expect("lines");
        assert_eq!(d.circles.len(), 2, "{:?}", d.circles);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        let Some(Head::Line((a, b))) = best.head else {
            panic!("the head line is the head: {best:?}")
        };
        assert!(
            (a - neck).norm() < 1.0 && (b - head).norm() < 1.0,
            "{best:?}"
        );
        for wrist in [wr_l, wr_r] {
            assert!(
                best.arms
                    .iter()
                    .any(|c| c.lower.is_some_and(|l| (l.1 - wrist).norm() < 1.0)),
                "{best:?}"
            );
        }
    }

    /// A torso drawn on into its head (two strokes that continue one line, merged into one with
    /// a joint hint where they met): the line is split at the hint, though the neck sits 0.9 of
    /// the way along it, beyond a limb's middle (the standard body's ratio would put it 0.84).
    #[test]
    fn a_torso_drawn_on_into_its_head_is_split_at_the_drawn_neck() {
        let (pelvis, neck, head) = (v(400.0, 330.0), v(400.0, 195.0), v(400.0, 180.0));
        let strokes: Vec<Stroke> = [
            vec![pelvis, neck],
            vec![neck, head],
            vec![v(420.0, 200.0), v(470.0, 260.0), v(500.0, 320.0)],
            vec![v(380.0, 200.0), v(330.0, 260.0), v(300.0, 320.0)],
            vec![v(412.0, 334.0), v(430.0, 420.0), v(440.0, 500.0)],
            vec![v(388.0, 334.0), v(370.0, 420.0), v(360.0, 500.0)],
        ]
        .into_iter()
        .map(|points| Stroke { points, part: None })
        .collect();
        let d = segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid"))
            .expect("lines");
        assert!(
            d.segments
                .iter()
                .any(|s| same(s, pelvis, head) || same(s, head, pelvis)),
            "merged into one line: {:?}",
            d.segments
        );
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert!((best.torso.0 - pelvis).norm() < 1.0, "{best:?}");
        assert!((best.torso.1 - neck).norm() < 1.0, "{best:?}");
        let Some(Head::Line((a, b))) = best.head else {
            panic!("a head line: {best:?}")
        };
        assert!(
            (a - neck).norm() < 1.0 && (b - head).norm() < 1.0,
            "{best:?}"
        );
    }

    /// A child's figure whose head circle begins a neck's length above the torso (where the head
    /// joint is): the circle is the head and the torso keeps its whole line, not split into a
    /// torso and a head line with the circle left over.
    #[test]
    fn a_head_circle_a_neck_above_the_torso_is_the_head() {
        let (pelvis, neck) = (v(400.0, 300.0), v(400.0, 180.0));
        let l = lengths();
        let neck_len = 120.0 * l[Joint::Head.index()] / l[Joint::Neck.index()];
        let centre = v(400.0, 180.0 - neck_len - 25.0);
        let circle: Vec<Vector2<f64>> = (0..=28)
            .map(|i| {
                let t = i as f64 / 28.0 * std::f64::consts::TAU;
                centre + v(t.cos(), t.sin()) * 25.0
            })
            .collect();
        let mut strokes: Vec<Stroke> = [
            (pelvis, neck),
            (neck, v(460.0, 240.0)),
            (v(460.0, 240.0), v(500.0, 300.0)),
            (neck, v(340.0, 240.0)),
            (v(340.0, 240.0), v(300.0, 300.0)),
            (pelvis, v(430.0, 390.0)),
            (v(430.0, 390.0), v(435.0, 470.0)),
            (pelvis, v(370.0, 390.0)),
            (v(370.0, 390.0), v(350.0, 470.0)),
        ]
        .iter()
        .map(|(a, b)| Stroke {
            points: vec![*a, *b],
            part: None,
        })
        .collect();
        strokes.push(Stroke {
            points: circle,
            part: None,
        });
        let d = segments::extract(&Sketch::new(800.0, 600.0, 40.0, strokes).expect("valid"))
            .expect("lines");
        let best = &parse(&d, &l, [0.0; 2], 3)[0];
        assert!(matches!(best.head, Some(Head::Circle(_))), "{best:?}");
        assert!((best.torso.0 - pelvis).norm() < 1.0, "{best:?}");
        assert!((best.torso.1 - neck).norm() < 1.0, "{best:?}");
    }

    /// A hand raised to the chin ends nearer the neck than its shoulder: read from the wrist, the
    /// arm would start off the spine's symmetry with the other shoulder, so it is read from the
    /// shoulder.
    #[test]
    fn an_arm_with_its_hand_at_the_chin_is_read_from_the_shoulder() {
        let (pelvis, neck) = (v(400.0, 300.0), v(400.0, 180.0));
        let (sh_l, el_l, wr_l) = (v(426.0, 190.0), v(450.0, 245.0), v(410.0, 196.0));
        let (sh_r, el_r, wr_r) = (v(374.0, 190.0), v(345.0, 250.0), v(335.0, 310.0));
        let d = drawing(&[
            (wr_l, el_l),
            (pelvis, neck),
            (neck, v(402.0, 150.0)),
            (el_l, sh_l),
            (sh_r, el_r),
            (el_r, wr_r),
            (v(412.0, 305.0), v(425.0, 390.0)),
            (v(425.0, 390.0), v(430.0, 470.0)),
            (v(388.0, 305.0), v(370.0, 390.0)),
            (v(370.0, 390.0), v(355.0, 470.0)),
        ]);
        let best = &parse(&d, &lengths(), [0.0; 2], 3)[0];
        assert_eq!(best.arms.len(), 2, "{best:?}");
        for c in &best.arms {
            let starts_at_shoulder =
                (c.upper.0 - sh_l).norm() < 1.0 || (c.upper.0 - sh_r).norm() < 1.0;
            assert!(
                starts_at_shoulder,
                "an arm read from {:?}: {best:?}",
                c.upper.0
            );
        }
    }

    fn lengths_of(a: &Seg, b: &Seg) -> (f64, f64) {
        ((a.1 - a.0).norm(), (b.1 - b.0).norm())
    }

    #[test]
    fn the_noise_of_a_drawing_is_read_from_its_junction_gaps() {
        // Two junctions 6 px and 8 px apart: σ² = (36 + 64) / 2 / 4 = 12.5 px².
        let mut p = parse(
            &drawing(&[
                (v(400.0, 300.0), v(400.0, 180.0)),
                (v(300.0, 50.0), v(320.0, 60.0)),
            ]),
            &lengths(),
            [0.0; 2],
            1,
        )
        .remove(0);
        p.junction_gaps = vec![36.0, 64.0];
        p.symmetry_gaps.clear();
        assert!((p.noise_share(250.0) - 12.5f64.sqrt() / 250.0).abs() < 1e-12);
        // Plus one symmetry gap of 6 px² (expectation 1.5σ², one coordinate):
        // σ² = (100 / 2 + 6 / 1.5) / (2·2 + 1) = 10.8 px².
        p.symmetry_gaps = vec![6.0];
        assert!((p.noise_share(250.0) - 10.8f64.sqrt() / 250.0).abs() < 1e-12);
        p.junction_gaps.clear();
        p.symmetry_gaps.clear();
        assert_eq!(p.noise_share(250.0), 0.0);
        // Strokes that meet exactly say nothing: a clean figure parses with no junction gaps.
        let clean = drawing(&[
            (v(400.0, 300.0), v(400.0, 180.0)),
            (v(400.0, 180.0), v(412.0, 152.0)),
            (v(430.0, 190.0), v(470.0, 250.0)),
            (v(470.0, 250.0), v(520.0, 230.0)),
        ]);
        assert!(parse(&clean, &lengths(), [0.0; 2], 1)[0]
            .junction_gaps
            .is_empty());
        // Shoulders sit symmetrically about the spine: arms drawn from (430, 190) and (380, 190)
        // on a vertical torso put their midpoint 5 px across it, less the clean drawing's slack.
        let lines = [
            (v(400.0, 300.0), v(400.0, 180.0)),
            (v(400.0, 180.0), v(400.0, 150.0)),
            (v(430.0, 190.0), v(470.0, 250.0)),
            (v(470.0, 250.0), v(520.0, 230.0)),
            (v(380.0, 190.0), v(340.0, 250.0)),
            (v(340.0, 250.0), v(300.0, 230.0)),
        ];
        let d = drawing(&lines);
        let best = &parse(&d, &lengths(), [0.0; 2], 1)[0];
        assert_eq!(best.arms.len(), 2, "{best:?}");
        let want = 25.0 - (SYMMETRY_SLACK * d.extent_px).powi(2);
        assert_eq!(best.symmetry_gaps.len(), 1, "{:?}", best.symmetry_gaps);
        assert!(
            (best.symmetry_gaps[0] - want).abs() < 1e-6,
            "{:?}",
            best.symmetry_gaps
        );
    }

    /// Seen from the side, the legs of a body whose hips sit in front of its spine start off
    /// the torso's line by that much on a clean drawing: the parse allows the body's own offset
    /// (`off_spine`), and reads no noise from it.
    #[test]
    fn legs_drawn_from_hips_in_front_of_the_spine_are_no_noise_on_a_body_built_so() {
        // A side view: a vertical torso, both legs starting 11 px in front of the pelvis.
        let lines = [
            (v(400.0, 300.0), v(400.0, 180.0)),
            (v(400.0, 180.0), v(404.0, 150.0)),
            (v(402.0, 190.0), v(420.0, 250.0)),
            (v(420.0, 250.0), v(450.0, 240.0)),
            (v(398.0, 190.0), v(380.0, 250.0)),
            (v(380.0, 250.0), v(395.0, 300.0)),
            (v(410.0, 305.0), v(430.0, 385.0)),
            (v(430.0, 385.0), v(425.0, 465.0)),
            (v(412.0, 305.0), v(395.0, 385.0)),
            (v(395.0, 385.0), v(400.0, 465.0)),
        ];
        let d = drawing(&lines);
        let ext = d.extent_px;
        assert!((ext - 315.0).abs() < 1e-9, "{ext}");
        let legs_gap = |off_spine: [f64; 2]| {
            let best = &parse(&d, &lengths(), off_spine, 1)[0];
            assert_eq!((best.arms.len(), best.legs.len()), (2, 2), "{best:?}");
            // The arms start symmetrically about the neck: theirs is none.
            assert_eq!(best.symmetry_gaps.len(), 2, "{:?}", best.symmetry_gaps);
            assert_eq!(best.symmetry_gaps[0], 0.0);
            (best.symmetry_gaps[1], best.noise_share(ext))
        };
        // Read on a body with its hips beside its spine: 11² px² less the slack, read as noise.
        let (gap, noise) = legs_gap([0.0, 0.0]);
        assert!(
            (gap - (121.0 - (SYMMETRY_SLACK * ext).powi(2))).abs() < 1e-6,
            "{gap}"
        );
        // √(117.4 / 1.5 / 2) px of noise (the arms' gap a second sample): 2 % of the extent, ten
        // times the estimator's floor for a clean drawing (`EstimatorConfig::noise_floor`).
        assert!(noise > 0.015, "{noise}");
        // On a body whose hips sit 3 % of its height in front (9.5 px here): 11 px less 9.5 and
        // the slack's 1.9 is nothing.
        assert_eq!(legs_gap([0.0, 0.03]), (0.0, 0.0));
        // At 2 %, 6.3 px: 11 − 6.3 − 1.9 = 2.8 px are left.
        let (gap, _) = legs_gap([0.0, 0.02]);
        let want = 121.0 - ((SYMMETRY_SLACK + 0.02) * ext).powi(2);
        assert!((gap - want).abs() < 1e-6, "{gap} {want}");
    }

    /// The figure above with its torso and right upper arm labelled and the rest not: the labelled
    /// lines are read as their parts only, and only the namings that keep the labelled arm on the
    /// right keep the labels (the legs are still free either way).
    #[test]
    fn labelled_lines_of_a_partly_labelled_figure_keep_their_parts_and_sides() {
        let [pelvis, neck, head, sh_l, el_l, wr_l, sh_r, el_r, wr_r, hip_l, kn_l, an_l, hip_r, kn_r, an_r] =
            front_view();
        let d = drawing_labelled(&[
            (kn_r, an_r, None),
            (head, neck, None),
            (el_l, sh_l, None),
            (neck, pelvis, Some(Part::Torso)),
            (wr_r, el_r, None),
            (hip_l, kn_l, None),
            (el_l, wr_l, None),
            (an_l, kn_l, None),
            (el_r, sh_r, Some(Part::UpperArmR)),
            (kn_r, hip_r, None),
        ]);
        let parses = parse(&d, &lengths(), [0.0; 2], 8);
        assert!(!parses.is_empty());
        for p in &parses {
            assert!(same(
                &LineSegment {
                    a: p.torso.0,
                    b: p.torso.1,
                    part: None
                },
                pelvis,
                neck
            ));
            let mut kept = 0;
            for (arms, legs) in [(false, false), (true, true), (true, false), (false, true)] {
                let named = p.labelled(arms, legs);
                let arm_right = named
                    .iter()
                    .any(|s| s.part == Some(Part::UpperArmR) && same(s, sh_r, el_r));
                assert_eq!(p.keeps_labels(arms, legs), arm_right, "{named:?}");
                kept += usize::from(arm_right);
            }
            assert_eq!(kept, 2);
        }
        // The best reading is still the figure, part for part.
        let best = parses[0].labelled(false, false);
        let best = if parses[0].keeps_labels(false, false) {
            best
        } else {
            parses[0].labelled(true, false)
        };
        for (p, a, b) in [
            (Part::UpperArmR, sh_r, el_r),
            (Part::ForearmR, el_r, wr_r),
            (Part::Head, neck, head),
        ] {
            assert!(
                best.iter().any(|s| s.part == Some(p) && same(s, a, b)),
                "{best:?}"
            );
        }
    }

    #[test]
    fn fully_labelled_or_empty_drawings_are_not_parsed() {
        let d = Drawing {
            segments: vec![LineSegment {
                a: v(0.0, 0.0),
                b: v(0.0, 100.0),
                part: Some(Part::Torso),
            }],
            circles: vec![],
            extent_px: 100.0,
            joint_hints: vec![vec![]],
            tails: vec![],
        };
        assert!(parse(&d, &lengths(), [0.0; 2], 4).is_empty());
        let empty = Drawing {
            segments: vec![],
            circles: vec![],
            extent_px: 100.0,
            joint_hints: vec![],
            tails: vec![],
        };
        assert!(parse(&empty, &lengths(), [0.0; 2], 4).is_empty());
    }

    /// The torso lines are searched in parallel, each pruned against the cheapest readings all
    /// the searches have kept so far: the cheapest few must be those of a search that keeps
    /// many more (and so prunes far less), and the same on one thread as on several.
    #[test]
    fn the_cheapest_readings_are_those_of_a_wider_search_on_any_number_of_threads() {
        let f = girdled_view();
        let mut lines = part_lines(&f);
        lines.push((f[Joint::ShoulderL.index()], f[Joint::ShoulderR.index()]));
        lines.push((f[Joint::HipL.index()], f[Joint::HipR.index()]));
        // A ground line and a stray stroke: more lines that could be a torso.
        lines.push((v(300.0, 480.0), v(520.0, 480.0)));
        lines.push((v(560.0, 140.0), v(600.0, 260.0)));
        let d = drawing(&lines);
        let on = |threads: usize, max: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| parse(&d, &lengths(), [0.0; 2], max))
        };
        let few = on(1, 12);
        assert_eq!(few.len(), 12);
        assert!(few.windows(2).all(|w| w[0].cost <= w[1].cost));
        // The wider search reads other lines as the torso too (so several searches ran).
        let wide = on(1, 60);
        let (a, b) = wide[0].torso;
        let same_line = |t: &Seg| {
            let near = |p: Vector2<f64>, q: Vector2<f64>| (p - q).norm() < 1.0;
            (near(t.0, a) && near(t.1, b)) || (near(t.0, b) && near(t.1, a))
        };
        assert!(wide.iter().any(|p| !same_line(&p.torso)), "{wide:?}");
        assert_eq!(few, wide[..12]);
        for threads in [2, 3] {
            assert_eq!(few, on(threads, 12), "{threads} threads");
            assert_eq!(few, on(threads, 60)[..12], "{threads} threads, wider");
        }
    }
}
