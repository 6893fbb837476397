//! A 3D key pose from a stick-figure sketch, with ranked alternatives (ARCHITECTURE.md, "Pose
//! estimation from a line drawing"; JP4812063).
//!
//! 0. The library's poses stand in a level camera's view: the look-ups below turn them about its
//!    vertical only. A sketch whose camera looks down on the figure or up at it (its orientation
//!    given, as a panel's camera gives it) is first redrawn as a level camera at the same place
//!    would see it ([`Sketch::levelled`]: each point moves as its ray turns, exact for a
//!    pinhole), read from step 1 on, and its readings turned back into its own camera's space.
//! 1. The strokes become line segments and head circles ([`crate::segments`]).
//! 2. An unlabelled drawing is parsed as a joint graph ([`crate::parse`]): the cheapest readings of
//!    which line is which part, each named left/right four ways, are scored by how well the
//!    library draws them (the residual of [`PosePrior::nearest_by_joints_among`] over every yaw);
//!    the best few, and always the best one's mirror naming, are read as labelled drawings (step
//!    4). Every tolerance and spread is a share of the drawing's extent; when the best reading
//!    leaves a line unexplained (a ground line wider than the figure) and the lines it uses span
//!    less, the drawing is parsed again and read at their extent
//!    ([`Parse::extent`](crate::parse::Parse::extent)). A fully labelled drawing is its own
//!    reading once its lines are oriented; one whose limbs are labelled, with a line or two that
//!    are not (a ground line, a prop), is also read on its labelled parts alone, those lines
//!    left over at an unexplained line's cost. Only a drawing that does neither (partly
//!    labelled, or not parseable) takes hypotheses from the library views whose normalised
//!    projection best fits it, over yaw and scale ([`PosePrior::nearest_views`]), each placed
//!    in camera space from the drawing's size and position, and finds its parts by the filter's
//!    correspondence (step 3).
//! 3. Each hypothesis is refined part by part — torso, head, upper arms and thighs, forearms and
//!    shins, children attached to their parent's end — by the EKF of [`crate::filter`]. The drawn
//!    segment of a part is found by the overlap test on the image line ((c − q₁′)·(c − q₂′) < 0) and χ²
//!    gating on k = hᵀZ⁻¹h with Z = HΣHᵀ + (∂h/∂l) L (∂h/∂l)ᵀ (plus the position covariance carried
//!    from the parent's update), k < 9.21; the smallest k wins. A labelled stroke is trusted. Besides
//!    the design's rows (both end points in the segment's plane), each matched segment adds an
//!    end-point row: the distal joint in the plane through its drawn end point perpendicular to the
//!    segment's plane, so the drawn length (foreshortening) counts; the torso's update also takes
//!    the drawn start points of the upper arms and thighs as shoulder and hip rows, and when at
//!    least two are drawn its prior rotation spread opens from 0.3 to 0.7 rad on a clean drawing
//!    (the drawing, not the hypothesis's yaw step, says how the torso is turned). Before each
//!    limb's update the
//!    filter is re-linearised at the point of its drawn ray, at the bone's length, on the
//!    hypothesis's side (toward or away from the camera). The measurement noise B follows the
//!    drawing: its end-point noise is estimated from the gaps of its junctions and how far its
//!    arms' and legs' start points sit off symmetric about the spine
//!    ([`parse::Parse::noise_share`]) and, as it grows to 2 % of the figure, the end-point rows
//!    weigh less, the limbs' prior spread shrinks toward the library hypothesis and limbs are no
//!    longer snapped onto their drawn rays (a noisy drawn length is not a foreshortening).
//! 4. With the parts found, the drawing is read again as a labelled one from the library poses
//!    that best fit the drawn joints over every yaw ([`PosePrior::nearest_by_joints`]). On a
//!    clean drawing the best readings are refined again from their own answer (the filter's prior
//!    then sits there, not at the library pose they started from) and the best one also from its
//!    torso depth-reversed ([`necker_torso`]: a flat torso turned +θ or −θ, leaning toward or
//!    away, draws alike); the best readings are also tried nearer and farther.
//! 5. Each limb chain of the best readings takes the near/far reading of its upper and lower part
//!    (both intersections of the distal joint's ray with the bone's sphere) whose configuration in
//!    its torso frame is nearest the library's chains ([`PosePrior::chain_distance`]): a part-wise
//!    prior, which holds across performers and styles where whole poses do not.
//!    The best readings after that (and the best one's mirror below) are also polished on all
//!    their drawn joints at once ([`crate::polish`], Levenberg–Marquardt over the root shift and
//!    every part's rotation with a Gaussian prior on the change, bones kept at their lengths):
//!    the filter fixed the torso before any limb was read. Polished and unpolished readings both
//!    stay; the ranking decides. On a clean unlabelled drawing the best three readings are also
//!    read with only their legs, or only their arms, named the other way round
//!    ([`EstimatorConfig::pair_swaps`]:
//!    from the pose with that pair's two limbs exchanged, each hung from the other's hip or
//!    shoulder, refined, its chains settled and polished): which of two limbs is the left one is
//!    each pair's own doubt — from the side, which leg or arm is the nearer — while the body's
//!    mirror (step 6) swaps both pairs at once. A child's figure (fewer than two of its shoulders
//!    and hips drawn), whose torso's turn only its limbs show, is also read again from its best
//!    readings turned about the spine (the best two turned wider too) and tilted in depth, has
//!    its best forty readings' chains settled ([`EstimatorConfig::child_settled`]) and its best
//!    six polished and read with a pair swapped ([`EstimatorConfig::child_search`]).
//! 6. Ranking: fit to the drawing (joint reprojection error), likelihood under the library (mean
//!    joint distance to the nearest library pose; each chain's distance to the nearest of the
//!    library's chains and −2 ln of their kernel density there, [`PosePrior::chain_density`] —
//!    how often the library holds a limb so, not only whether it ever did), joint limits (knees
//!    do not bend forwards, hanging arms not backwards), and parts left unexplained. For an
//!    unlabelled drawing the best reading's mirror seen from the other side (depths reflected,
//!    left and right swapped — it draws alike) is refined too, and the reading nearest that
//!    mirror (counting its cost) is always kept as an alternative: from the front the figure
//!    facing the other way, from the side the other limb of each pair toward the camera. Where
//!    the drawing all but settles the doubt, that reading may be a cheap one no nearer the
//!    mirror than to the best, and the nearest reading that is nearer the mirror is offered as
//!    well, last. The alternatives are ranked by their cost, the mirror among them. The others
//!    are other hypotheses and single-limb flips (a limb toward or away from the camera,
//!    [`flip_limb`]) of the best ones, kept only when they are a genuinely different reading (a
//!    limb pointing the other way in depth by 3° or more, and the joints 1.2 cm apart on
//!    average, [`distinct_readings`]).
//!    On a drawing at most a little noisy ([`EstimatorConfig::perspective_max_noise`]) the facing
//!    is also tested by perspective ([`crate::facing`]): the best reading's body, facing its way and the other, is hung from its drawn shoulders and hips at
//!    the depths of its torso fitted to them, and each facing's readings pay the squared
//!    shortfall of its limbs to their drawn joints (a limb drawn at full length from the near
//!    shoulder cannot reach as far from the far one). On a clean drawing
//!    ([`EstimatorConfig::leg_pair_max_noise`]) the final ranking also weighs the two legs
//!    together: −2 ln of the library's kernel density of both legs' configurations at once
//!    ([`PosePrior::leg_pair_density`]), which tells a stride (one leg forward, the other back)
//!    from both legs forward where each leg alone reads alike. And every reading of such a
//!    drawing pays ln(z² + c²) for each drawn limb bone, z the cosine between the bone and its
//!    viewing ray ([`crate::facing::foreshortening`]): the prior weighs directions, the drawing
//!    shows their images, and a bone along its ray spreads its directions' image wider. Of a
//!    pose and its mirror, the one with its limbs nearer the camera must hold them more along
//!    their rays to draw alike, and pays for it.
//!    Everything so far reads the figure on the body's rigid torso. Once ranked, each returned
//!    reading of a drawing at most a little noisy ([`EstimatorConfig::reshape_max_noise`]) that
//!    shows a shoulder is polished once more with its neck and drawn shoulders free to move off
//!    that torso (a person shrugs; σ = 2 cm, [`EstimatorConfig::polish_shoulder`]), its limbs
//!    refitted from there. Then the best reading and its first alternative, in their final
//!    shape, are read with one limb part or more flipped toward or away from the camera: the
//!    cheapest such combinations of their chains' near/far readings by the library's chains and
//!    the joint limits ([`EstimatorConfig::alternative_flips`], [`EstimatorConfig::mirror_flips`]),
//!    half of them flipping only arms and the rest only legs where there are so many
//!    (`arm_and_leg_combinations`), are scored whole beside the kept readings. A flip of the
//!    best that costs less becomes the best; the mirror stays among the alternatives, the others
//!    are the cheapest distinct readings of the rest, and all are returned in the order of their
//!    cost.
//! 7. On a noisy drawing a drawn length off by the noise would read as foreshortening: each
//!    returned reading's drawn limb chains become their posterior mean over the library's chain
//!    configurations, each weighted by its share of the library's frames times the Gaussian
//!    likelihood of the drawn joints (σ² = noise² + a floor for the performer's proportions),
//!    among those with the reading's own near/far sides ([`PosePrior::chain_posterior`]): where
//!    the drawing cannot tell, the library's depth wins. The best reading then becomes the
//!    posterior mean of the best readings that face its way (weights exp(−Δcost / 2T), bones at
//!    its own lengths, [`blend`]): under squared error the Bayes estimate is the posterior mean,
//!    and at 2 % noise many readings — a limb toward or away from the camera, a pair named the
//!    other way, another library start — draw the drawing about as well. The readings facing the
//!    other way stay out (the mirror is an alternative of its own): on a figure and its mirror a
//!    mean is right for neither, and the facing is decided, not averaged. A reading no library
//!    pose comes near (its prior cost above [`EstimatorConfig::implausible`]), one with most
//!    parts missing, no torso, or a large reprojection error is flagged `low_confidence`.
//! 8. All of the above reads the drawing on the library's typical body ([`PosePrior::body`]),
//!    or on the body an [`Estimator::on_body`] is told. With [`EstimatorConfig::body_steps`]
//!    [`Estimator::estimate`] also reads the body: the whole estimate is made on the typical
//!    body reshaped ([`prior::TypicalBody::reshaped`]), one measure at a time scaled up or down,
//!    and the cheapest body's estimate, its ranking cost plus a prior on the factors, is
//!    returned ([`Estimator::estimate_reading_body`]).

use crate::camera::Camera;
use crate::filter::{self, Row};
use crate::parse;
use crate::polish;
use crate::prior::{self, PosePrior, Seg2};
use crate::segments::{self, Drawing, HeadCircle, LineSegment};
use crate::sketch::{Sketch, SketchError};
use ekonte_motion::{Joint, JointPositions, Part, JOINT_COUNT, PART_COUNT};
use nalgebra::{DMatrix, Matrix2, Matrix3, Rotation3, Unit, Vector2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// χ² gate for a rank-2 innovation at 99 %.
pub const CHI2_GATE: f64 = 9.21;
/// Mean joint distance (m) past which the best reading's mirror counts as another reading.
const MIRROR_DISTINCT: f64 = 0.03;
/// Share of a limb's length in depth past which two readings that point it opposite ways are
/// different readings ([`distinct_readings`]): 3°. A limb drawn nearly flat still ends 5–10 cm
/// nearer or farther, enough to be the reading within 30 mm PA-MPJPE or not (on the bench, a
/// fifth of the length kept too many of those out of the alternatives).
const DISTINCT_DEPTH: f64 = 0.05;
/// Mean joint distance (m, root-relative) within which two readings are one, whichever way
/// their limbs point ([`distinct_readings`]): a limb flipped that moves the joints 1.2 cm on
/// average (one wrist by under 18 cm) is the same reading shown twice, and the alternative's
/// place goes to one that differs more (on the bench's five seeds, the best of three within 30 mm
/// 89.1 → 89.9 % of labelled drawings, 82.3 → 83.0 % of unlabelled ones).
const DISTINCT_MIN: f64 = 0.012;

/// Ranking cost of a part no drawn line explains, and of a drawn line (over 5 % of the figure's
/// extent) or circle that explains no part.
const MISSING_PART_COST: f64 = 1.5;
const UNUSED_ITEM_COST: f64 = 1.5;

/// χ² gate for a rank-1 innovation at 99 %.
pub const CHI2_GATE_1: f64 = 6.63;

/// The joints a drawn torso places: pelvis, neck, head, shoulders and hips.
const TORSO_JOINTS: [Joint; 7] = [
    Joint::Pelvis,
    Joint::Neck,
    Joint::Head,
    Joint::ShoulderL,
    Joint::ShoulderR,
    Joint::HipL,
    Joint::HipR,
];

/// The torso end a child might draw an upper limb from: the neck for arms, the pelvis for legs.
fn torso_end(part: Part) -> Option<Joint> {
    match part {
        Part::UpperArmL | Part::UpperArmR => Some(Joint::Neck),
        Part::ThighL | Part::ThighR => Some(Joint::Pelvis),
        _ => None,
    }
}

/// Tunable settings of the estimator.
#[derive(Clone, Debug)]
pub struct EstimatorConfig {
    /// Library views nearest the drawing's distance field, each placed and refined (with its
    /// mirror) as a coarse reading, when neither the joint-graph parse ([`crate::parse`]) of an
    /// unlabelled drawing nor the labels of a labelled one give a reading of it. That is rare:
    /// with 20 instead of 12 (or `refined_readings` 6 instead of 4) the bench's unlabelled and
    /// child-style variants read to the digit as they do (session 44, seeds 42 and 7).
    /// `correspondences` and `refined_readings` act on these coarse readings too.
    pub hypotheses: usize,
    /// Noise of a drawn line's position, as a share of the figure's extent.
    pub line_sigma: f64,
    /// Noise of a drawn end point along its line, as a share of the figure's extent.
    pub end_sigma: f64,
    /// Prior spread of a limb's rotation, radians.
    pub limb_rotation_sd: f64,
    /// Prior spread of the torso's rotation, radians; `torso_drawn_sd` when at least two of the
    /// shoulders and hips are drawn (upper arms and thighs not drawn from the neck or pelvis), on
    /// a clean drawing (it fades to the former as the noise grows to 2 %).
    pub torso_rotation_sd: f64,
    pub torso_drawn_sd: f64,
    /// Iterations of each iterated-EKF update.
    pub iterations: usize,
    /// Scale (metres) of the library distance in the ranking cost.
    pub library_scale: f64,
    /// Scale of the reprojection error in the ranking cost, as a share of the figure's extent, on
    /// a clean drawing (tight: under perspective a reading and its mirror draw only nearly alike,
    /// and that is most of what tells them apart); `noisy_fit` is its factor at 2 % noise, and a
    /// drawing's own noise adds in quadrature.
    pub fit_sigma: f64,
    pub noisy_fit: f64,
    /// The clean scale of the reprojection error once every reading has been refined, settled,
    /// polished and flipped, for the final ranking of a clean drawing (0: `fit_sigma` throughout).
    /// A clean drawing's joints are good to about a pixel, and under perspective a reading and
    /// its mirror draw only nearly alike; but comparing the filter's raw readings that tightly
    /// would hand the later steps to whichever happens to fit best before they are polished,
    /// not to the best readings.
    pub final_fit_sigma: f64,
    /// Alternatives returned at most.
    pub max_alternatives: usize,
    /// Returned readings facing the same way and within this PA-MPJPE (metres) of a cheaper
    /// one read alike, and the dearer goes while three remain (`alike_out`): 0.02.
    pub alike_pa: f64,
    /// Coarse readings ([`EstimatorConfig::hypotheses`]) kept among the readings refined.
    pub refined_readings: usize,
    /// Distinct correspondences (which line is which part) of the coarse readings
    /// ([`EstimatorConfig::hypotheses`]) read again as labelled drawings.
    pub correspondences: usize,
    /// Best readings tried nearer and farther along the viewing rays.
    pub depth_searched: usize,
    /// Library poses refined per looked-up reading: 5 (4 until session 28; with 1,200 indexed
    /// poses to start from, over the bench's 20 runs unlabelled N-MPJPE 43.91 → 43.46 mm, noisy
    /// 125.81 → 124.69, child-style 71.15 → 70.02, each better in 15, labelled 25.12 → 25.15;
    /// 4 % more instructions. 6 read unlabelled 43.99).
    pub per_reading: usize,
    /// Yaw range (± radians) and steps of the joint look-up around a reading's yaw.
    pub yaw_spread: f64,
    pub yaw_steps: usize,
    /// Joint-graph readings of an unlabelled drawing ([`crate::parse`]) scored against the library.
    pub parses: usize,
    /// Of those readings × their four left/right namings, how many are refined by the filter.
    pub parse_sets: usize,
    /// Scale of a limb chain's distance to the library's chains in the ranking cost.
    pub chain_scale: f64,
    /// Weight of a limb chain's density under the library's chains in the ranking cost (0: off)
    /// and the kernel width, in [`prior::chain_point`]'s units (`Estimator::chain_cost`).
    pub chain_density: f64,
    pub chain_bandwidth: f64,
    /// Weight of the legs' joint configuration's density under the library's in the final
    /// ranking (0: off), the kernel width in [`prior::leg_pair_point`]'s units, and the estimated
    /// noise (share of the extent) up to which a drawing's readings pay it
    /// (`Estimator::leg_pair_cost`; above it, on the bench's noisy drawings, it made their
    /// blended readings 0.8 mm worse on the five seeds' mean).
    pub leg_pair_density: f64,
    pub leg_pair_bandwidth: f64,
    pub leg_pair_max_noise: f64,
    /// Settle the best readings' limb chains by the library's chains, and how many readings.
    pub settle: bool,
    pub settled: usize,
    /// On a child's figure (its best reading shows fewer than two of its shoulders and hips),
    /// at least this many best readings have their chains settled, in place of `settled`: its
    /// readings turned about the spine and tilted in depth come from the filter unsettled, and
    /// ranked so they hide cheaper readings. 40 (session 47; with `spine_turns` 14 → 8 to pay
    /// for part of it): over the bench's 20 runs child-style 63.74 → 62.85 mm N-MPJPE, 13 runs
    /// better, best of three within 30 mm 66.91 → 68.17 %, about 15 % more CPU a child's
    /// figure (51 chain settles a figure, not 17; 12 fewer filter passes); every other
    /// variant's rows the same.
    pub child_settled: usize,
    /// Weight of the whole-pose library distance in the ranking cost.
    pub library_weight: f64,
    /// Yaw steps and library poses of the cheap look-up that scores each naming of a reading.
    pub naming_yaw_steps: usize,
    pub naming_poses: usize,
    /// Scale of that look-up's residual (share of the extent) in a naming's score.
    pub naming_sigma: f64,
    /// Junction noise (share of the extent) below which a drawing counts as clean, and the factors
    /// on the line and end-point spreads and the limbs' rotation spread at 2 % noise.
    pub noise_floor: f64,
    pub noisy_line: f64,
    pub noisy_end: f64,
    pub noisy_limb: f64,
    /// Factor on the torso's rotation spread at 2 % noise.
    pub noisy_torso: f64,
    /// Weight of a joint-graph reading's own cost in the ranking.
    pub parse_weight: f64,
    /// Also try the distance-field hypotheses' own correspondence when the drawing parsed.
    pub coarse_with_parses: bool,
    /// Each returned reading's drawn limb chains become the posterior mean over the library's
    /// chains ([`PosePrior::chain_posterior`]): 0 off, 1 keeping each limb's near/far side,
    /// 2 the best reading over both sides (the alternatives keep theirs).
    pub soft_chains: u8,
    /// Spread (share of the extent) of a drawn joint about a library chain's image besides the
    /// drawing's own noise: the proportions of the person drawn are not the library's.
    pub soft_floor: f64,
    /// How many of the returned readings, and from what estimated noise (share of the extent).
    pub soft_readings: usize,
    pub soft_min_noise: f64,
    /// A best reading whose prior cost (library distance, chains, joint limits) is above this is
    /// flagged low-confidence.
    pub implausible: f64,
    /// Of the refined readings of a clean drawing, how many are refined again from their torso
    /// turned to its depth-reversed reading ([`necker_torso`]), and how many again from
    /// themselves (the filter's prior then sits at the first pass's answer, not at the library
    /// pose it started from).
    pub necker: usize,
    pub recentre: usize,
    /// Of the refined readings of a clean drawing that shows fewer than two of its shoulders and
    /// hips (a child's figure: arms from the neck, legs from the pelvis), how many are refined
    /// again from their pose turned each way about its spine by `spine_turn` radians
    /// ([`turned_about_spine`]), and how many of those again from their pose tilted each way
    /// toward the camera by `spine_tilt` radians ([`tilted_in_depth`]). Only the limbs then say
    /// how the torso is turned, and a single line how far it leans in depth; the filter holds
    /// it near where it started. 14 and 6 (6 and 2 until session 32: over the bench's 20 runs
    /// child-style 69.26 → 68.20 mm, 15 runs better, for about a tenth more time a child's
    /// figure; every other variant's rows the same; 20 and 8 read 68.09). Since session 47, 8
    /// and 6: with 40 of a child's readings settled (`child_settled`), 14 turned read 62.50 mm
    /// against 8's 62.85 over the 20 runs for 12 more filter passes a figure.
    pub spine_turns: usize,
    pub spine_turn: f64,
    /// Of those, how many are also turned each way by `spine_wide_turn` radians: 2 and 0.4
    /// (session 47, with `child_settled` 40: a child's misses had the torso turned 19–77°
    /// wrong about the spine; over the 20 runs child-style 62.85 → 62.19 mm, 14 runs better,
    /// best of three 68.17 → 68.42 %, for 4 more filter passes a child's figure; at 0.5 rad
    /// 62.35 mm, and 4 readings 62.32 mm and 68.67 % for 8 passes).
    pub spine_wide_turns: usize,
    pub spine_wide_turn: f64,
    pub spine_tilts: usize,
    pub spine_tilt: f64,
    /// Readings (after the chains are settled) polished on their drawn joints
    /// ([`crate::polish`]), and that step's settings: the drawn joints' spread floor (share of
    /// the extent, the drawing's own noise adds in quadrature), the bone-length factors' spread
    /// (0: bones keep their lengths), the spreads (metres) of the neck's shift and of each
    /// shoulder's off the body's rigid torso in the final polish of the returned readings, taken
    /// only where that joint is drawn (`polish_shoulder` 0: no final polish), the
    /// limbs' rotation spread (radians), the estimated noise (share of the extent) above which a
    /// drawing is not polished, and the steps.
    pub polished: usize,
    pub polish_floor: f64,
    pub polish_length: f64,
    pub polish_neck: f64,
    pub polish_shoulder: f64,
    pub polish_limb: f64,
    pub polish_max_noise: f64,
    pub polish_iterations: usize,
    /// Steps of the final polish that reshapes the returned readings (they start polished), and
    /// the estimated noise (share of the extent) up to which a drawing's shoulders are trusted
    /// for it: half [`EstimatorConfig::perspective_max_noise`], for at 1 % the drawn shoulders'
    /// noise is the size of the shrug the reshaping reads (on the bench, unlabelled 0.5 mm
    /// better on each of five seeds than at the noise floor; at 1 %, noisy 1.8 mm worse).
    pub reshape_iterations: usize,
    pub reshape_max_noise: f64,
    /// On a noisy drawing (estimated noise at least `soft_min_noise`) the best reading becomes
    /// the mean of the best `blend_pool` readings that face its way, each weighted by
    /// exp(−Δcost / 2T) at this temperature T (`Estimator::blend_best`; 0: off).
    pub blend_temperature: f64,
    pub blend_pool: usize,
    /// Best readings of a clean unlabelled drawing read again with only their legs, or only
    /// their arms, named the other way round (each pair's left/right is its own doubt).
    pub pair_swaps: usize,
    /// On a child's figure (its best reading shows fewer than two of its shoulders and hips:
    /// only the limbs say how the torso is turned), at least this many best readings are
    /// polished and read again with a pair named the other way round, in place of `polished`
    /// and `pair_swaps`.
    pub child_search: usize,
    /// Spread (share of the extent) of a clean drawing's joints in the reach test of
    /// [`crate::facing`]: on a drawing whose estimated noise is at most `perspective_max_noise`,
    /// every reading pays the squared shortfall by which its own limbs, hung from its torso fitted to
    /// the drawing, miss the joints it reads there, over σ² (the drawing's noise adds in
    /// quadrature; `Estimator::reach_cost`); 0: off.
    pub reach_sigma: f64,
    /// Weight of the foreshortening term of the final ranking ([`crate::facing::foreshortening`]):
    /// on a drawing whose estimated noise is at most `perspective_max_noise`, every reading pays
    /// this times Σ ln(z² + c²) over its drawn limb bones, z the cosine between a bone and its
    /// viewing ray, c `foreshortening_floor` (`Estimator::foreshortening_cost`). The prior's
    /// terms weigh a limb's directions per unit of solid angle, and the drawing shows them
    /// through their images, which a bone along its ray spreads wider; 1 is that change of
    /// measure as it is. 0: off.
    pub foreshortening_weight: f64,
    pub foreshortening_floor: f64,
    /// The estimated noise (share of the extent) up to which a drawing's readings are ranked on
    /// what perspective tells them apart by: they pay the reach test (`reach_sigma`) and take
    /// the final fit scale (`final_fit_sigma`). Above `noise_floor`, for a few pixels' gaps at
    /// the junctions (12 % of the bench's clean unlabelled drawings), the filter already weighs
    /// the drawing as a little noisy; its perspective still says more than that noise.
    pub perspective_max_noise: f64,
    /// Library starts of a clean labelled drawing looked up from its drawn torso alone (pelvis,
    /// neck, head, shoulders, hips) at a yaw none of the whole-figure starts has, their limb
    /// chains settled as soon as the filter has read them (`Estimator::torso_starts`): a pose
    /// the library lacks draws its limbs unlike any library pose, and the whole-figure look-up
    /// then turns the torso wrong. 0: off. Not on unlabelled drawings: there each of the parse's
    /// readings would take one (about 0.6 cpu ms a figure) for 0.1–1.3 mm on the bench.
    pub torso_starts: usize,
    /// Once the returned readings of a drawing under `perspective_max_noise` have taken their
    /// final shape, the best one's `alternative_flips` and its first alternative's (its
    /// mirror's) `mirror_flips` cheapest near/far readings of their limb chains (one part
    /// flipped or more, `Estimator::chain_combinations`; half of them flipping only arms, then
    /// only legs, since session 34: `arm_and_leg_combinations`) are scored whole, and the
    /// alternatives beside the mirror are the cheapest distinct readings of those and the kept
    /// ones; 0: off.
    pub alternative_flips: usize,
    pub mirror_flips: usize,
    /// On a drawing that could be its mirror (no labelled limb), the best reading is the cheaper
    /// of itself and its mirror once both took their final shape, not the one ranked first
    /// before: on the bench's held-out poses of three frame phases the tuning never saw, the
    /// cheaper faced the truth's way about twice as often (session 25). Off, the facing stays as
    /// the readings were ranked.
    pub final_facing: bool,
    /// A drawing whose best joint-graph reading leaves a line unexplained and uses lines
    /// spanning less than this share of the drawing's extent is parsed again and read at the
    /// extent of the lines it uses ([`Parse::extent`](crate::parse::Parse::extent)); 0: always
    /// at the drawing's. 0.99: a ground line 3 % of the figure's height under its feet widens
    /// the extent by 3 %. The bench's `ground` variant (seed 42 phase 0, seed 7 phase 15) read
    /// 41.3 and 45.5 mm N-MPJPE at the drawing's extent, 41.3 and 44.6 at 0.95, and 38.7 and
    /// 43.3 at 0.99, as without the line (39.7 and 43.4).
    pub figure_extent_share: f64,
    /// Read the body drawn, not only the pose: every reading is made on the library's typical
    /// body ([`PosePrior::body`]) reshaped ([`prior::TypicalBody::reshaped`]) by factors on the
    /// [`prior::BODY_SHAPE`] measures, found by a coordinate search that scales one measure at a
    /// time by 1 ± each step in turn, keeping a change when the drawing's whole estimate (its
    /// best reading's ranking cost) plus the factors' prior, Σ (ln f / `body_spread`)², costs
    /// less. Empty (the default): the drawing is read on the typical body. Each step costs
    /// 2 × 8 whole estimates, so `[0.06, 0.03]` reads a drawing 33 times. A drawing of another
    /// body read on the library's own goes wrong out of all proportion, for a bone drawn a few
    /// per cent shorter than the body's reads as one turned 20° in depth: on the bench's
    /// `other-body` variants (the held-out poses on bodies whose every measure is the typical
    /// body's times exp(0.06 z), z standard normal) labelled drawings read 57.2 mm N-MPJPE on
    /// the typical body, 20.3 told the body drawn ([`Estimator::on_body`]) and 39.2 with
    /// `[0.06, 0.03]`, and the same pose on the two bodies is 16.9 mm apart (seed 42, phase 0).
    /// On the issue's drawings, of the library's own body, it reads 23.5 → 26.2.
    pub body_steps: Vec<f64>,
    /// The spread of the log of each factor under the search's prior: at 0.1 the other bodies
    /// read closer (32.3 mm against 39.0, ten drawings a fold) and the library's own further
    /// (29.2 against 26.2).
    pub body_spread: f64,
}

/// A body's factors on the [`prior::BODY_SHAPE`] measures ([`prior::TypicalBody::reshaped`]).
pub type BodyFactors = [f64; prior::BODY_SHAPE.len()];

/// [`EstimatorConfig::body_steps`] as the CLI's `--read-body` and the bench's `-read` variants
/// take it.
pub const READ_BODY_STEPS: [f64; 2] = [0.06, 0.03];

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            hypotheses: 12,
            line_sigma: 0.015,
            end_sigma: 0.03,
            limb_rotation_sd: 0.6,
            torso_rotation_sd: 0.3,
            torso_drawn_sd: 0.7,
            iterations: 4,
            library_scale: 0.1,
            fit_sigma: 0.006,
            noisy_fit: 2.5,
            final_fit_sigma: 0.004,
            max_alternatives: 5,
            alike_pa: 0.02,
            refined_readings: 4,
            depth_searched: 1,
            correspondences: 3,
            per_reading: 5,
            yaw_spread: 0.7,
            yaw_steps: 24,
            parses: 3,
            parse_sets: 4,
            chain_scale: 0.25,
            chain_density: 0.25,
            chain_bandwidth: 0.2,
            leg_pair_density: 0.5,
            leg_pair_bandwidth: 0.5,
            leg_pair_max_noise: 0.005,
            settle: true,
            settled: 5,
            child_settled: 40,
            library_weight: 3.0,
            naming_yaw_steps: 16,
            naming_poses: 400,
            naming_sigma: 0.03,
            noise_floor: 0.002,
            noisy_line: 1.0,
            noisy_end: 2.0,
            noisy_limb: 0.5,
            noisy_torso: 1.0,
            parse_weight: 0.0,
            coarse_with_parses: false,
            soft_chains: 1,
            soft_floor: 0.02,
            soft_readings: 3,
            soft_min_noise: 0.01,
            implausible: 30.0,
            necker: 1,
            recentre: 3,
            spine_turns: 8,
            spine_turn: 0.21,
            spine_wide_turns: 2,
            spine_wide_turn: 0.4,
            spine_tilts: 6,
            spine_tilt: 0.35,
            polished: 3,
            polish_floor: 0.004,
            polish_length: 0.0,
            polish_neck: 0.02,
            polish_shoulder: 0.02,
            polish_limb: 0.5,
            polish_max_noise: 0.01,
            polish_iterations: 6,
            reshape_iterations: 3,
            reshape_max_noise: 0.005,
            blend_temperature: 2.0,
            blend_pool: 40,
            pair_swaps: 3,
            child_search: 6,
            reach_sigma: 0.007,
            foreshortening_weight: 1.0,
            foreshortening_floor: 0.6,
            perspective_max_noise: 0.01,
            torso_starts: 1,
            alternative_flips: 10,
            final_facing: true,
            mirror_flips: 4,
            figure_extent_share: 0.99,
            body_steps: Vec::new(),
            body_spread: 0.06,
        }
    }
}

/// The drawing's noise as the filter weighs it: line and end-point spreads (shares of the
/// figure's extent), the limbs' prior rotation spread, and whether a limb is first turned onto its
/// drawn ray (worth it only when the drawn end is to be trusted).
#[derive(Clone, Copy, Debug)]
struct Sigmas {
    line: f64,
    end: f64,
    limb_sd: f64,
    /// The torso's prior rotation spread (radians).
    torso_sd: f64,
    /// …and when at least two shoulders or hips are drawn (their start points fix its turn).
    torso_open_sd: f64,
    snap: bool,
    /// The reprojection error's scale in the ranking, relative to the clean drawing's.
    fit_scale: f64,
    /// The drawing's estimated end-point noise, σ per coordinate as a share of its extent.
    noise: f64,
    /// The drawing is noisy enough that limb chains are also taken whole from the library.
    noisy: bool,
}

/// One ranked reading of the drawing.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Alternative {
    pub joints: JointPositions,
    /// Share of belief among the returned readings (best plus alternatives sum to 1).
    pub score: f64,
    /// RMS distance, pixels, between this reading's projected joints and the drawn ones.
    #[serde(default)]
    pub reprojection_error_px: f64,
    /// Parts this reading found no line for, taken from the prior.
    #[serde(with = "part_names", default)]
    pub inferred: Vec<Part>,
}

/// The estimator's answer for one figure; serialises as the contract's pose JSON plus `inferred`,
/// `low_confidence` and the best reading's `score` (and reads back from it).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Estimate {
    /// Best reading, camera space (metres, Y up, camera looking down −Z).
    pub joints: JointPositions,
    /// Other readings, best first (the best one is not repeated here).
    pub alternatives: Vec<Alternative>,
    /// RMS distance, pixels, between the best reading's projected joints and the drawn ones.
    pub reprojection_error_px: f64,
    /// Parts not found in the drawing, taken from the prior.
    #[serde(with = "part_names", default)]
    pub inferred: Vec<Part>,
    /// The drawing was read poorly (large error, most parts missing, or no torso).
    #[serde(default)]
    pub low_confidence: bool,
    /// The best reading's share of belief among the returned readings: at least every
    /// alternative's.
    #[serde(default)]
    pub score: f64,
    /// The build the drawing was read on, when it was not the library's typical body: read from
    /// the drawing ([`EstimatorConfig::body_steps`]) or given ([`Estimator::on_factors`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<prior::Build>,
}

impl Estimate {
    /// The same readings of a figure `s` times the size, at `s` times the depth: scaled about the
    /// camera's centre, each draws exactly as before. A character's height (`height_m`, not the
    /// typical body's [`prior::TypicalBody::stature`]) reads so: the drawing cannot tell a child
    /// near the camera from an adult farther off, the character's height can.
    pub fn scaled(&self, s: f64) -> Estimate {
        let scale = |j: &JointPositions| JointPositions(j.0.map(|p| p * s));
        Estimate {
            joints: scale(&self.joints),
            alternatives: self
                .alternatives
                .iter()
                .map(|a| Alternative {
                    joints: scale(&a.joints),
                    ..a.clone()
                })
                .collect(),
            ..self.clone()
        }
    }

    /// The best reading as one of the readings on offer, beside [`Estimate::alternatives`]: what
    /// a figure lists first to pick from.
    pub fn best(&self) -> Alternative {
        Alternative {
            joints: self.joints,
            score: self.score,
            reprojection_error_px: self.reprojection_error_px,
            inferred: self.inferred.clone(),
        }
    }
}

/// Parts as the contract names them (`forearm_l`), for `#[serde(with)]`.
mod part_names {
    use super::*;

    pub fn serialize<S: Serializer>(parts: &[Part], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(parts.iter().map(|p| p.name()))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Part>, D::Error> {
        Vec::<String>::deserialize(d)?
            .iter()
            .map(|n| {
                Part::from_name(n)
                    .ok_or_else(|| serde::de::Error::custom(format!("unknown part `{n}`")))
            })
            .collect()
    }
}

/// A drawn item a part can be matched to.
#[derive(Clone, Copy, Debug)]
enum Item {
    Line(LineSegment),
    Circle(HeadCircle),
}

/// A matched observation, oriented proximal → distal in the image.
#[derive(Clone, Copy, Debug)]
struct Obs {
    item: usize,
    prox: Vector2<f64>,
    dist: Vector2<f64>,
    normal: Vector3<f64>,
    /// The proximal end is a real observation of the proximal joint (torso only).
    prox_observed: bool,
}

/// A pose as the estimator ranks it ([`Estimator::estimate_probed`]).
#[derive(Clone, Debug)]
pub struct Probe {
    /// The refined pose, camera space.
    pub joints: JointPositions,
    /// Ranking cost (lower is better), its prior part, and the reprojection error in pixels.
    pub cost: f64,
    pub implausibility: f64,
    pub reprojection_px: f64,
}

impl Probe {
    fn of(r: &Reading) -> Probe {
        Probe {
            joints: r.joints,
            cost: r.cost,
            implausibility: r.implausibility,
            reprojection_px: r.reproj_px,
        }
    }
}

/// A limb chain's ranking cost: its nearest-configuration term (part of a reading's
/// implausibility) and its density term ([`Estimator::chain_cost`]).
type ChainCost = (f64, f64);

/// One refined hypothesis.
#[derive(Clone, Debug)]
struct Reading {
    joints: JointPositions,
    matched: [Option<Obs>; PART_COUNT],
    unused_items: usize,
    reproj_px: f64,
    cost: f64,
    /// Which reading of the drawing's items (as drawn, as found, swapped) it was fitted to.
    set: usize,
    /// Cost of its set's reading of the drawing (the joint graph's and the library's 2D fit),
    /// part of `cost`.
    set_cost: f64,
    /// Scale of the reprojection error in its cost, relative to a clean drawing's.
    fit_scale: f64,
    /// The drawing's estimated end-point noise (share of the extent) it was fitted with.
    noise: f64,
    /// The prior's part of `cost`: library distance, limb chains and joint limits.
    implausibility: f64,
    /// The library pose nearest it when last scored (where the next search starts).
    nearest: Option<usize>,
    /// Each limb chain's configuration and ranking cost when last scored: a chain whose
    /// configuration has not changed (a flip of another limb) is not looked up again.
    chain_memo: [Option<(prior::ChainPoint, ChainCost)>; 4],
    /// The same for both legs together and their density term ([`Estimator::leg_pair_cost`]).
    leg_pair_memo: Option<(prior::LegPairPoint, f64)>,
}

/// Pose estimation from sketches against one prior. Cheap to share between threads.
#[derive(Clone, Debug)]
pub struct Estimator {
    prior: std::sync::Arc<PosePrior>,
    config: EstimatorConfig,
    /// The body the library's poses are put on before they are refined against a drawing:
    /// `None`, the library's own ([`PosePrior::body`]).
    body: Option<prior::TypicalBody>,
    /// The factors `body` is the typical body reshaped by, when it was given so
    /// ([`Estimator::on_factors`]): what its estimates say they were read on.
    build: Option<BodyFactors>,
}

fn part_index(p: Part) -> usize {
    Part::ALL.iter().position(|&q| q == p).unwrap_or(0)
}

/// The joints moved by a part's update: the distal joint and its descendants (all for the torso).
pub(crate) fn moving_joints(part: Part) -> &'static [Joint] {
    use Joint::*;
    match part {
        Part::Torso => &Joint::ALL,
        Part::Head => &[Head],
        Part::UpperArmL => &[ElbowL, WristL],
        Part::ForearmL => &[WristL],
        Part::UpperArmR => &[ElbowR, WristR],
        Part::ForearmR => &[WristR],
        Part::ThighL => &[KneeL, AnkleL],
        Part::ShinL => &[AnkleL],
        Part::ThighR => &[KneeR, AnkleR],
        Part::ShinR => &[AnkleR],
    }
}

/// The limbs whose near/far reading can flip.
pub const LIMBS: [Part; 8] = [
    Part::UpperArmL,
    Part::ForearmL,
    Part::UpperArmR,
    Part::ForearmR,
    Part::ThighL,
    Part::ShinL,
    Part::ThighR,
    Part::ShinR,
];

/// A limb chain read with flips `o` ([`flip_limb`]): bit 0 flips its upper part, bit 1 its lower
/// (the upper first, so the lower keeps its own near/far sense unless its bit is set).
fn flip_chain(j: &JointPositions, (upper, lower): (Part, Part), o: usize) -> JointPositions {
    let mut j = *j;
    if o & 1 != 0 {
        j = flip_limb(&j, upper);
    }
    if o & 2 != 0 {
        j = flip_limb(&j, lower);
    }
    j
}

/// Each limb chain's upper and lower part, in [`prior::CHAINS`]'s order.
const CHAIN_PARTS: [(Part, Part); 4] = [
    (Part::UpperArmL, Part::ForearmL),
    (Part::UpperArmR, Part::ForearmR),
    (Part::ThighL, Part::ShinL),
    (Part::ThighR, Part::ShinR),
];

/// The other end of a limb along the same viewing ray: the limb's distal joint moves to the second
/// intersection of its ray with the sphere of the bone's length about the proximal joint (a limb
/// toward the camera now points away, or the reverse); the joints below it keep their image
/// positions and their own near/far sense. The torso is returned unchanged.
pub fn flip_limb(joints: &JointPositions, part: Part) -> JointPositions {
    if part == Part::Torso {
        return *joints;
    }
    let mut out = *joints;
    let (prox, distal) = part.joints();
    let p = joints.get(prox);
    let d = joints.get(distal);
    let len = (d - p).norm();
    let dn = d.norm();
    if dn < 1e-9 {
        return out;
    }
    let ray = d / dn;
    let other = 2.0 * ray.dot(&p) - dn;
    let new_d = if other > 1e-6 { ray * other } else { d };
    let new_d = p + (new_d - p).normalize() * len;
    out.set(distal, new_d);
    // Descendants, parents first, keep image positions and their near/far sense.
    let moving = moving_joints(part);
    for j in Joint::ALL {
        let Some(parent) = j.parent() else { continue };
        if !moving.contains(&j) || j == distal {
            continue;
        }
        let old_parent = joints.get(parent);
        let new_parent = out.get(parent);
        let c = joints.get(j);
        let l = (c - old_parent).norm();
        let cn = c.norm();
        if cn < 1e-9 {
            continue;
        }
        let r = c / cn;
        let side = (cn - r.dot(&old_parent)).signum();
        let disc = r.dot(&new_parent).powi(2) - new_parent.norm_squared() + l * l;
        let s = r.dot(&new_parent) + side * disc.max(0.0).sqrt();
        let v = r * s - new_parent;
        let v = if v.norm() > 1e-9 {
            v.normalize()
        } else {
            (c - old_parent) / l.max(1e-9)
        };
        out.set(j, new_parent + v * l);
    }
    out
}

/// Of `readings` (a drawing's readings, the best first), the one that stands for `picked`: a
/// reading someone picked of the same drawing read before (through another camera, on another
/// build or at another height), perhaps with limbs flipped toward or away from the camera. Each
/// reading is taken with each limb chain as read, or with its upper part, its lower part or both
/// flipped ([`flip_limb`]; each such reading draws the drawing alike), and the one whose joints
/// are nearest `picked`'s about the pelvis ([`crate::metrics::mpjpe`]), `picked` at each
/// reading's size ([`resized`]; a flip keeps a reading's size), wins, the better-ranked reading
/// on a tie. About the pelvis, for the readings of one drawing are never alike but for their
/// depth ([`distinct_readings`] compares them so). Its index in `readings` and its joints; none
/// when there are no readings.
pub fn nearest_reading(
    picked: &JointPositions,
    readings: &[JointPositions],
) -> Option<(usize, JointPositions)> {
    let off = |j: &JointPositions| crate::metrics::mpjpe(j, &resized(picked, prior::bone_sum(j)));
    readings
        .iter()
        .map(|r| {
            // A chain's flips move only its own joints, so each chain is settled on its own.
            CHAIN_PARTS.iter().fold(*r, |j, &chain| {
                (0..4)
                    .map(|o| flip_chain(&j, chain, o))
                    .min_by(|a, b| off(a).total_cmp(&off(b)))
                    .unwrap_or(j)
            })
        })
        .enumerate()
        .min_by(|(i, a), (k, b)| off(a).total_cmp(&off(b)).then(i.cmp(k)))
}

/// The one scale about the camera's centre that takes each of `before`'s first readings to the
/// reading of `now` in its place, every joint to within a nanometre a metre: a drawing read as it
/// was, at another size (a character's height changed, nothing else). None when there is no such
/// scale, or fewer readings before than now, or none now.
pub fn common_scale(before: &[JointPositions], now: &[JointPositions]) -> Option<f64> {
    let (first_before, first_now) = (before.first()?, now.first()?);
    if before.len() < now.len() {
        return None;
    }
    let s = prior::bone_sum(first_now) / prior::bone_sum(first_before);
    let alike = |a: &JointPositions, b: &JointPositions| {
        (0..a.0.len()).all(|k| (a.0[k] * s - b.0[k]).norm() <= 1e-9 * (1.0 + b.0[k].norm()))
    };
    (s.is_finite() && s > 0.0 && before.iter().zip(now).all(|(a, b)| alike(a, b))).then_some(s)
}

/// `p` scaled about the camera's centre so that its bones sum to `bones` metres
/// ([`prior::bone_sum`]): the same drawing, of a figure that size. As it is when it has no size.
pub fn resized(p: &JointPositions, bones: f64) -> JointPositions {
    let own = prior::bone_sum(p);
    if own <= 1e-9 || !bones.is_finite() || bones <= 0.0 {
        return *p;
    }
    JointPositions(p.0.map(|q| q * (bones / own)))
}

fn overlap(c: &Vector2<f64>, q1: &Vector2<f64>, q2: &Vector2<f64>) -> bool {
    // Project c onto the line q1q2; it overlaps when it falls strictly between the ends.
    let d = q2 - q1;
    let len2 = d.norm_squared();
    if len2 <= 0.0 {
        return false;
    }
    let t = (c - q1).dot(&d) / len2;
    let cp = q1 + d * t;
    (cp - q1).dot(&(cp - q2)) < 0.0
}

impl Estimator {
    pub fn new(prior: PosePrior) -> Self {
        Estimator::with_config(prior, EstimatorConfig::default())
    }

    pub fn with_config(prior: PosePrior, config: EstimatorConfig) -> Self {
        Estimator {
            prior: std::sync::Arc::new(prior),
            config,
            body: None,
            build: None,
        }
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The same estimator (sharing its prior) with another configuration.
    pub fn configured(&self, config: EstimatorConfig) -> Estimator {
        Estimator {
            prior: self.prior.clone(),
            config,
            body: self.body.clone(),
            build: self.build,
        }
    }

    /// The same estimator (sharing its prior) reading every drawing on `body`: the library's
    /// poses are put on it ([`prior::TypicalBody::pose`]) before they are refined, so the
    /// readings have its bones and torso; a reading's likelihood is still scored on the
    /// library's own body. No body search of its own ([`EstimatorConfig::body_steps`]).
    pub fn on_body(&self, body: prior::TypicalBody) -> Estimator {
        Estimator {
            prior: self.prior.clone(),
            config: EstimatorConfig {
                body_steps: Vec::new(),
                ..self.config.clone()
            },
            body: Some(body),
            build: None,
        }
    }

    /// [`Estimator::on_body`] on the typical body reshaped by `factors`; all of them 1, this
    /// estimator as it is (a character of the typical build reads as any drawing does).
    pub fn on_factors(&self, factors: &BodyFactors) -> Estimator {
        if factors.iter().all(|&f| f == 1.0) {
            return self.clone();
        }
        Estimator {
            build: Some(*factors),
            ..self.on_body(self.prior.body.reshaped(factors))
        }
    }

    /// The same estimator reading each drawing's body too, at [`READ_BODY_STEPS`]: what
    /// [`Estimator::read_body_of`] searches with for a character's body.
    pub fn reading_bodies(&self) -> Estimator {
        self.configured(EstimatorConfig {
            body_steps: READ_BODY_STEPS.to_vec(),
            ..self.config.clone()
        })
    }

    /// A library pose on the body the drawings are read on.
    fn on_drawn_body(&self, p: JointPositions) -> JointPositions {
        match &self.body {
            Some(b) => b.pose(&p),
            None => p,
        }
    }

    /// [`EstimatorConfig::body_steps`]: the drawing read on the body, of the typical one
    /// reshaped, whose estimate plus the factors' prior costs least; that estimate, and the
    /// factors. The first step's first trial is the typical body itself.
    pub fn estimate_reading_body(
        &self,
        sketch: &Sketch,
    ) -> Result<(Estimate, BodyFactors), SketchError> {
        let (factors, estimate) = self.cheapest_body(|f| {
            let (e, probed) = self
                .on_body(self.prior.body.reshaped(f))
                .estimate_probed(sketch, &[])?;
            Ok((probed.first().map_or(f64::INFINITY, |p| p.cost), e))
        })?;
        let estimate = Estimate {
            body: Some(prior::Build(factors)),
            ..estimate
        };
        Ok((estimate, factors))
    }

    /// The one body several drawings of a figure draw (a character on a storyboard's panels):
    /// the search of [`Estimator::estimate_reading_body`] with each body scored by the sum of
    /// its readings' costs over the drawings, at this estimator's
    /// [`EstimatorConfig::body_steps`] (none: the typical body). A drawing that cannot be read
    /// says nothing of the body; none that can is the first one's error. Read each drawing on it
    /// with [`Estimator::on_body`].
    pub fn read_body_of(&self, sketches: &[Sketch]) -> Result<BodyFactors, SketchError> {
        let readable: Vec<&Sketch> = sketches
            .iter()
            .filter(|s| self.estimate_probed(s, &[]).is_ok())
            .collect();
        if readable.is_empty() {
            let Some(first) = sketches.first() else {
                return Ok([1.0; prior::BODY_SHAPE.len()]);
            };
            self.estimate_probed(first, &[])?;
        }
        let (factors, ()) = self.cheapest_body(|f| {
            let on = self.on_body(self.prior.body.reshaped(f));
            let costs: Vec<f64> = readable
                .par_iter()
                .map(|s| {
                    on.estimate_probed(s, &[])
                        .ok()
                        .and_then(|(_, probed)| probed.first().map(|p| p.cost))
                        .unwrap_or(f64::INFINITY)
                })
                .collect();
            Ok((costs.iter().sum(), ()))
        })?;
        Ok(factors)
    }

    /// The coordinate search of [`EstimatorConfig::body_steps`]: `read` scores a body's factors
    /// (the prior Σ (ln f / `body_spread`)² is added here) and gives what that reading made;
    /// the cheapest factors and their reading. A trial that fails is passed over.
    fn cheapest_body<T>(
        &self,
        read: impl Fn(&BodyFactors) -> Result<(f64, T), SketchError>,
    ) -> Result<(BodyFactors, T), SketchError> {
        let spread = self.config.body_spread.max(1e-6);
        let scored = |f: &BodyFactors| {
            let (cost, made) = read(f)?;
            let shape: f64 = f.iter().map(|x| (x.ln() / spread).powi(2)).sum();
            Ok::<_, SketchError>((cost + shape, made))
        };
        let mut factors = [1.0; prior::BODY_SHAPE.len()];
        let (mut cost, mut best) = scored(&factors)?;
        for &step in &self.config.body_steps {
            for k in 0..factors.len() {
                for m in [1.0 - step, 1.0 + step] {
                    let mut trial = factors;
                    trial[k] *= m;
                    if let Ok((c, made)) = scored(&trial) {
                        if c < cost {
                            (cost, best, factors) = (c, made, trial);
                        }
                    }
                }
            }
        }
        Ok((factors, best))
    }

    pub fn prior(&self) -> &PosePrior {
        &self.prior
    }

    /// The body drawings are read on: the one [`Estimator::on_body`] was told, else the library's
    /// typical body.
    pub fn body(&self) -> &prior::TypicalBody {
        self.body.as_ref().unwrap_or(&self.prior.body)
    }

    /// [`Estimator::estimate_probed`] of a figure `height_m` tall: read on this estimator's body
    /// (or on the body it reads from the drawing, [`EstimatorConfig::body_steps`]) and
    /// [`Estimate::scaled`] to that height ([`prior::TypicalBody::stature`]); the probes
    /// (readings of the figure at any size) are read at that body's size ([`resized`]) and
    /// returned at the figure's.
    pub fn estimate_at_height(
        &self,
        sketch: &Sketch,
        height_m: f64,
        probes: &[JointPositions],
    ) -> Result<(Estimate, Vec<Probe>), SketchError> {
        if !self.config.body_steps.is_empty() && self.body.is_none() {
            // The body read, the drawing is read on it again (as its search did, so alike) with
            // the probes, at its stature: one reading more than the search's.
            let (_, factors) = self.estimate_reading_body(sketch)?;
            let (estimate, probed) = self
                .on_body(self.prior.body.reshaped(&factors))
                .estimate_at_height(sketch, height_m, probes)?;
            let body = Some(prior::Build(factors));
            return Ok((Estimate { body, ..estimate }, probed));
        }
        let body = self.body();
        let s = height_m / body.stature();
        let probes: Vec<JointPositions> =
            probes.iter().map(|p| resized(p, body.bone_sum())).collect();
        let (estimate, mut probed) = self.estimate_probed(sketch, &probes)?;
        if !s.is_finite() || (s - 1.0).abs() < 1e-9 {
            return Ok((estimate, probed));
        }
        for p in &mut probed {
            p.joints = JointPositions(p.joints.0.map(|q| q * s));
        }
        Ok((estimate.scaled(s), probed))
    }

    /// [`Estimator::estimate`], of a figure `height_m` tall when that is given
    /// ([`Estimator::estimate_at_height`]).
    pub fn estimate_at(
        &self,
        sketch: &Sketch,
        height_m: Option<f64>,
    ) -> Result<Estimate, SketchError> {
        match height_m {
            Some(h) => Ok(self.estimate_at_height(sketch, h, &[])?.0),
            None => self.estimate(sketch),
        }
    }

    /// The baseline: the single nearest library view, placed in camera space, no refinement.
    pub fn nearest_pose(&self, sketch: &Sketch) -> Result<JointPositions, SketchError> {
        if let Some((level, turn)) = sketch.levelled() {
            segments::extract(sketch)?;
            return Ok(turned_back(&self.nearest_pose(&level)?, &turn));
        }
        let cam = sketch.camera();
        let drawing = segments::extract(sketch)?;
        let (centre, radius, field) = Self::describe(&drawing)?;
        let best = self.prior.nearest_views(&field, 1);
        let (vi, _) = best
            .first()
            .copied()
            .ok_or_else(|| SketchError::Unreadable("the prior is empty".into()))?;
        Ok(self.place(&cam, vi, &centre, radius))
    }

    /// Centroid, RMS radius (pixels, y up) and distance field of a drawing.
    fn describe(
        drawing: &Drawing,
    ) -> Result<(Vector2<f64>, f64, [f32; prior::GRID * prior::GRID]), SketchError> {
        let up = |p: &Vector2<f64>| Vector2::new(p.x, -p.y);
        let mut segs: Vec<Seg2> = drawing
            .segments
            .iter()
            .map(|s| (up(&s.a), up(&s.b)))
            .collect();
        for c in &drawing.circles {
            segs.push((up(&c.centre), up(&(c.centre + Vector2::new(0.0, c.radius)))));
        }
        let (centre, radius) = prior::centroid_and_radius(&segs).ok_or_else(|| {
            SketchError::Unreadable("the strokes contain no line long enough to read".into())
        })?;
        Ok((
            centre,
            radius,
            prior::distance_field(&segs, &centre, radius),
        ))
    }

    /// A library view in camera space: scaled by the drawing's size, centred on its centroid.
    fn place(
        &self,
        cam: &Camera,
        view: usize,
        centre_up: &Vector2<f64>,
        radius_px: f64,
    ) -> JointPositions {
        let v = &self.prior.views[view];
        let pose = self.on_drawn_body(prior::turned(&self.prior.poses[v.pose], v.yaw));
        let depth = (cam.focal_px * v.radius / radius_px.max(1e-6)).clamp(0.3, 1e4);
        let img = Vector2::new(centre_up.x, -centre_up.y);
        let target = cam.back_project(&img, depth);
        let t = Vector3::new(target.x - v.centre.x, target.y - v.centre.y, -depth);
        JointPositions(pose.0.map(|p| p + t))
    }

    /// A library pose at a yaw placed so its orthographic image is `scale`·(x, y) + `shift` (up
    /// coordinates): depth f / scale.
    fn place_fit(
        &self,
        cam: &Camera,
        pose: usize,
        yaw: f64,
        scale: f64,
        shift: &Vector2<f64>,
    ) -> JointPositions {
        let p = self.on_drawn_body(prior::turned(&self.prior.poses[pose], yaw));
        let depth = (cam.focal_px / scale.max(1e-6)).clamp(0.3, 1e4);
        let t = Vector3::new(
            (shift.x - cam.cx) / scale,
            (shift.y + cam.cy) / scale,
            -depth,
        );
        JointPositions(p.0.map(|x| x + t))
    }

    /// Up to [`EstimatorConfig::torso_starts`] library starts looked up from the drawn torso's
    /// joints alone (at least five of pelvis, neck, head, shoulders and hips), each at a yaw more
    /// than 20° from every start in `found` (the whole-figure look-up's), best fit first.
    fn torso_starts(
        &self,
        observed: &[(Joint, Vector2<f64>)],
        found: &[(usize, f64, f64, Vector2<f64>, f64)],
    ) -> Vec<(usize, f64, f64, Vector2<f64>, f64)> {
        let torso: Vec<(Joint, Vector2<f64>)> = observed
            .iter()
            .copied()
            .filter(|(j, _)| TORSO_JOINTS.contains(j))
            .collect();
        if self.config.torso_starts == 0 || torso.len() < 5 {
            return Vec::new();
        }
        let apart = |a: f64, b: f64| {
            let d = (a - b).rem_euclid(std::f64::consts::TAU);
            d.min(std::f64::consts::TAU - d) > 20f64.to_radians()
        };
        self.prior
            .nearest_by_joints(
                &torso,
                0.0,
                std::f64::consts::PI,
                self.config.yaw_steps,
                4 * self.config.per_reading,
            )
            .into_iter()
            .filter(|t| found.iter().all(|f| apart(f.1, t.1)))
            .take(self.config.torso_starts)
            .collect()
    }

    /// The joint-graph readings of a drawing with unlabelled lines ([`parse::parse`]), at the
    /// figure's own extent: every tolerance and spread is a share of the drawing's extent, and a
    /// line the best reading leaves unexplained (a ground line under the feet, a prop) is no part
    /// of the figure. When the lines the best reading uses span less than
    /// [`EstimatorConfig::figure_extent_share`] of the drawing, the drawing takes their extent
    /// and is parsed again at it; not when they span less than a sketch may
    /// ([`crate::sketch::MIN_FIGURE_PX`]: a dot beside a long line is no figure to read at its
    /// own size), nor when nothing reads at their extent.
    fn parse_figure(&self, drawing: &mut Drawing) -> Vec<parse::Parse> {
        // Parsed on the body it is read on: its limbs' proportions split a limb drawn straight.
        let body = self.body();
        let lengths = &Joint::ALL.map(|j| body.length(j));
        let off_spine = body.off_spine();
        let parses = parse::parse(drawing, lengths, off_spine, self.config.parses);
        let own = match parses.first() {
            Some(best) if best.unexplained > 0 => best.extent(drawing),
            _ => return parses,
        };
        if own < crate::sketch::MIN_FIGURE_PX
            || own >= self.config.figure_extent_share * drawing.extent_px
        {
            return parses;
        }
        let whole = std::mem::replace(&mut drawing.extent_px, own);
        let again = parse::parse(drawing, lengths, off_spine, self.config.parses);
        if again.is_empty() {
            drawing.extent_px = whole;
            return parses;
        }
        again
    }

    /// Estimates the figure's 3D pose with ranked alternatives; with
    /// [`EstimatorConfig::body_steps`], on the body it reads from the drawing.
    pub fn estimate(&self, sketch: &Sketch) -> Result<Estimate, SketchError> {
        if !self.config.body_steps.is_empty() && self.body.is_none() {
            return Ok(self.estimate_reading_body(sketch)?.0);
        }
        Ok(self.estimate_probed(sketch, &[])?.0)
    }

    /// [`Estimator::estimate`], and how a given pose would have ranked: each probe (camera space,
    /// say the true pose of a test drawing) refined by the filter against the best reading's
    /// correspondence, named either way round (and, unlabelled, with only its legs or only its
    /// arms the other way round), the naming whose refit ends nearest the probe in shape
    /// (PA-MPJPE) kept. The first [`Probe`] is the returned best reading's own. For diagnosis: a
    /// probe cheaper than the best reading is a search failure, a dearer one a failure of the
    /// ranking. On the estimator's own body only: the search of [`EstimatorConfig::body_steps`]
    /// is [`Estimator::estimate`]'s.
    pub fn estimate_probed(
        &self,
        sketch: &Sketch,
        probes: &[JointPositions],
    ) -> Result<(Estimate, Vec<Probe>), SketchError> {
        // Called from outside rayon's pool (the server's blocking threads, the CLI, the bench),
        // the whole estimate moves onto one of its threads: its dozen parallel stages then
        // queue their work where the pool's other thread steals it, instead of each one
        // handing it over from outside and sleeping until it is done. Medians of six runs
        // of the bench (seed 42) in ms a figure, wall clock: labelled 5.94 → 5.04, unlabelled
        // 10.11 → 9.64, noisy 7.32 → 6.85; child-style 13.21 → 13.37 within the runs' spread.
        if rayon::current_thread_index().is_none() {
            return rayon::scope(|_| self.estimate_probed(sketch, probes));
        }
        // The library look-ups and the prior turn the library's poses about a level camera's
        // vertical only: the drawing of a camera looking down on the figure or up at it (its
        // orientation given) is read as a level camera at the same place would have drawn it,
        // and the readings are turned back. On the bench (seed 42) with the cameras' own tilts
        // (10° up to 15° down) given, unlabelled drawings read 43.1 → 38.4 mm N-MPJPE; with
        // cameras turned up to 29° either way, 46.5 → 34.9, and child-style 77.3 → 47.2.
        if let Some((level, turn)) = sketch.levelled() {
            // What can be read is settled as drawn: turned, a scribble's zigzags can straighten
            // into fewer lines than the drawing has.
            segments::extract(sketch)?;
            let probes: Vec<JointPositions> = probes
                .iter()
                .map(|p| JointPositions(p.0.map(|q| turn * q)))
                .collect();
            let (mut e, mut probed) = self.estimate_probed(&level, &probes)?;
            e.joints = turned_back(&e.joints, &turn);
            for a in &mut e.alternatives {
                a.joints = turned_back(&a.joints, &turn);
            }
            for p in &mut probed {
                p.joints = turned_back(&p.joints, &turn);
            }
            return Ok((e, probed));
        }
        let mut probed = Vec::new();
        let cam = sketch.camera();
        let mut drawing = segments::extract(sketch)?;
        let (centre, radius, field) = Self::describe(&drawing)?;
        let mut items: Vec<Item> = drawing.segments.iter().copied().map(Item::Line).collect();
        items.extend(drawing.circles.iter().copied().map(Item::Circle));
        // The joint-graph readings of an unlabelled drawing, each named left/right four ways,
        // scored by how well the library can draw them; the best few are read as labelled.
        let any_unlabelled = items
            .iter()
            .any(|it| matches!(it, Item::Line(s) if s.part.is_none()));
        let parses = if any_unlabelled {
            self.parse_figure(&mut drawing)
        } else {
            Vec::new()
        };
        let extent = drawing.extent_px;
        // A limb drawn with a label says which side its pair's limbs are on: that pair is not
        // read the other way round, nor the figure from its other side.
        let sided = |legs: bool| {
            items
                .iter()
                .any(|it| matches!(it, Item::Line(s) if s.part.is_some_and(|p| in_pair(p, legs))))
        };
        let (arms_sided, legs_sided) = (sided(false), sided(true));
        let mirrorable = any_unlabelled && !arms_sided && !legs_sided;
        let mut parse_sets: Vec<(f64, Vec<Item>, f64)> = Vec::new();
        let clean = self.sigmas(0.0);
        if any_unlabelled {
            // (cost, set, noise, parse, naming)
            type Named = (f64, Vec<Item>, f64, usize, (bool, bool));
            let namings = [(false, false), (true, true), (true, false), (false, true)];
            // Each parse named each way is looked up on its own, in parallel, in this order.
            let mut named: Vec<Named> = parses
                .par_iter()
                .enumerate()
                .flat_map_iter(|(pi, p)| namings.into_iter().map(move |naming| (pi, p, naming)))
                .filter_map(|(pi, p, naming)| {
                    if !p.keeps_labels(naming.0, naming.1) {
                        return None;
                    }
                    let mut set: Vec<Item> = p
                        .labelled(naming.0, naming.1)
                        .into_iter()
                        .map(Item::Line)
                        .collect();
                    if let Some(parse::Head::Circle(c)) = p.head {
                        set.push(Item::Circle(c));
                    }
                    let observed = observed_joints(&set, extent);
                    let &(_, _, _, _, resid) = self
                        .prior
                        .nearest_by_joints_among(
                            &observed,
                            0.0,
                            std::f64::consts::PI,
                            self.config.naming_yaw_steps,
                            1,
                            self.config.naming_poses,
                        )
                        .first()?;
                    let sigma = self.config.naming_sigma * extent;
                    let cost = p.cost + resid / (sigma * sigma);
                    Some((cost, set, p.noise_share(extent), pi, naming))
                })
                .collect();
            named.sort_by(|a, b| a.0.total_cmp(&b.0));
            // The best naming's mirror (left and right swapped throughout: the figure seen from
            // the other side) always goes on, so both facings are read.
            let mirror = named.first().map(|b| (b.3, (!b.4 .0, !b.4 .1)));
            // Two parses may name the same lines the same way (a hip line read as a girdle or
            // left over): such a set is refined once.
            let mut kept: Vec<(f64, Vec<Item>, f64)> = Vec::new();
            for (k, n) in named.into_iter().enumerate() {
                let wanted = k < self.config.parse_sets || Some((n.3, n.4)) == mirror;
                if wanted && !kept.iter().any(|o| same_items(&o.1, &n.1)) {
                    kept.push((n.0, n.1, n.2));
                }
            }
            parse_sets.extend(kept);
        } else if let Some(set) = oriented_labels(&items) {
            // Every line labelled: the drawing is its own reading, once each line is oriented.
            let noise = labelled_noise(&set, extent);
            parse_sets.push((0.0, set, noise));
        }
        if self.prior.views.is_empty() {
            return Err(SketchError::Unreadable("the prior is empty".into()));
        }
        // Without a joint-graph reading (a labelled or unparseable drawing), the library views
        // nearest the drawing's distance field are the hypotheses whose correspondence is tried.
        let views = if parse_sets.is_empty() || self.config.coarse_with_parses {
            self.prior.nearest_views(&field, self.config.hypotheses)
        } else {
            Vec::new()
        };
        let mut coarse: Vec<Reading> = views
            .par_iter()
            .flat_map_iter(|&(vi, _)| {
                let placed = self.place(&cam, vi, &centre, radius);
                let hint = Some(self.prior.views[vi].pose);
                // A stick figure seen from the front and its mirror seen from the back draw
                // alike: try both readings.
                [placed, crate::facing::mirrored(&placed)]
                    .map(|start| self.filter_pass(&cam, &items, extent, &start, true, &clean, hint))
            })
            .collect();
        coarse.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // With the parts found, the drawing is read again as a labelled one: once with the parts
        // as found and, when nothing was labelled, once with left and right swapped (the mirror
        // seen from behind draws alike, so both facings get an equally careful reading). The drawn
        // joints are looked up in the library over every yaw, and the best fits are refined.
        let mut sets: Vec<Vec<Item>> = vec![items.clone()];
        let mut readings: Vec<Reading> = Vec::new();
        // The best few coarse readings that disagree on which drawn line is which part.
        let mut seen: Vec<Vec<Option<usize>>> = Vec::new();
        for r in &coarse {
            if seen.len()
                >= if any_unlabelled {
                    self.config.correspondences
                } else {
                    1
                }
            {
                break;
            }
            let key: Vec<Option<usize>> = r.matched.iter().map(|m| m.map(|o| o.item)).collect();
            if seen.contains(&key) {
                continue;
            }
            seen.push(key);
            let found_set = labelled_items(r, &items);
            if mirrorable {
                sets.push(swap_sides(&found_set));
            }
            sets.push(found_set);
        }
        let mut set_costs = vec![0.0; sets.len()];
        let mut set_sigmas = vec![clean; sets.len()];
        for (c, set, noise) in parse_sets {
            sets.push(set);
            set_costs.push(c * self.config.parse_weight);
            set_sigmas.push(self.sigmas(noise));
        }
        // A drawing whose limbs are labelled, with a line or two that are not (a ground line, a
        // prop), is also read on its labelled parts alone, those lines left over at an
        // unexplained line's cost: the joint graph explains every line it can, and a line under
        // a figure drawn without legs passes for its legs (the labelled upper body then read at
        // the wrong depth to fit them). Not when only the torso or head is labelled, nor with
        // more lines unlabelled: those are the figure's own limbs (the bench's partly-labelled
        // drawings read 43.5 → 48.0 mm with them left over on offer; of 40 generated poses
        // drawn with their legs' four lines unlabelled, one read 96.5 → 132.9 mm).
        let unlabelled_lines = items
            .iter()
            .filter(
                |it| matches!(it, Item::Line(s) if s.part.is_none() && s.length() > 0.05 * extent),
            )
            .count();
        if any_unlabelled && (arms_sided || legs_sided) && unlabelled_lines <= 2 {
            if let Some(set) = oriented_labels(&items) {
                let noise = labelled_noise(&set, extent);
                sets.push(set);
                set_costs.push(UNUSED_ITEM_COST * unlabelled_lines as f64);
                set_sigmas.push(self.sigmas(noise));
            }
        }
        let labelled: Vec<(usize, &Vec<Item>)> = sets
            .iter()
            .enumerate()
            .skip(1)
            // A fully labelled drawing is its own labelled reading.
            .chain((sets.len() == 1).then_some((0, &sets[0])))
            .collect();
        let per_set: Vec<Vec<Reading>> = labelled
            .into_par_iter()
            .map(|(si, set)| {
                let observed = observed_joints(set, extent);
                let mut found = self.prior.nearest_by_joints(
                    &observed,
                    0.0,
                    std::f64::consts::PI,
                    self.config.yaw_steps,
                    self.config.per_reading,
                );
                // A pose the library lacks (a kick, a punch) draws its limbs unlike any
                // library pose, and the whole-figure look-up may then turn the torso wrong: the
                // drawn torso alone proposes its own yaw, whose reading has its limb chains
                // settled at once (its limbs start as the library pose's, read again from the
                // drawing by the filter).
                let whole_figure = found.len();
                if !set_sigmas[si].noisy && !any_unlabelled {
                    found.extend(self.torso_starts(&observed, &found));
                }
                found
                    .into_par_iter()
                    .enumerate()
                    .map(|(k, (pi, yaw, scale, shift, _))| {
                        let start = self.place_fit(&cam, pi, yaw, scale, &shift);
                        // The indexed poses are the library's first ones: the start is its own
                        // hint.
                        let sig = &set_sigmas[si];
                        let mut r =
                            self.filter_pass(&cam, set, extent, &start, false, sig, Some(pi));
                        r.set = si;
                        r.set_cost = set_costs[si];
                        r.cost += r.set_cost;
                        if k >= whole_figure && self.config.settle {
                            self.settle_chains(&cam, extent, &mut r);
                        }
                        r
                    })
                    .collect()
            })
            .collect();
        readings.extend(per_set.into_iter().flatten());
        readings.extend(coarse.into_iter().take(self.config.refined_readings));
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // The filter's answer leans toward the library pose it started from (the prior's mean):
        // on a clean drawing the best few are refined again from themselves, and from their torso
        // depth-reversed (the turn a drawn torso cannot tell from its mirror in depth).
        // Refines a reading again from another start, keeping its parse and that parse's cost.
        let refine_from = |r: &Reading, start: &JointPositions| {
            let sig = &set_sigmas[r.set];
            let mut again =
                self.filter_pass(&cam, &sets[r.set], extent, start, false, sig, r.nearest);
            again.set = r.set;
            again.set_cost = r.set_cost;
            again.cost += again.set_cost;
            again
        };
        let mut starts: Vec<(&Reading, JointPositions)> = Vec::new();
        for (k, r) in readings.iter().enumerate() {
            if set_sigmas[r.set].noisy {
                continue;
            }
            let mut from = Vec::new();
            if k < self.config.necker {
                from.push(necker_torso(&r.joints));
            }
            if k < self.config.recentre {
                from.push(r.joints);
            }
            if k < self.config.spine_turns && drawn_roots(r, extent) < 2 {
                let wide = k < self.config.spine_wide_turns;
                let angles = std::iter::once(self.config.spine_turn)
                    .chain(wide.then_some(self.config.spine_wide_turn));
                for angle in angles {
                    from.extend([-angle, angle].map(|turn| turned_about_spine(&r.joints, turn)));
                }
                if k < self.config.spine_tilts {
                    for tilt in [-self.config.spine_tilt, self.config.spine_tilt] {
                        from.push(tilted_in_depth(&r.joints, tilt));
                    }
                }
            }
            starts.extend(from.into_iter().map(|start| (r, start)));
        }
        let extra: Vec<Reading> = starts
            .into_par_iter()
            .map(|(r, start)| refine_from(r, &start))
            .collect();
        readings.extend(extra);
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // Depth is weakly seen (bone lengths differ between people): the best readings are tried
        // nearer and farther along the viewing rays, which keeps the drawing's image.
        let mut starts: Vec<(&Reading, JointPositions)> = Vec::new();
        for r in readings.iter().take(self.config.depth_searched) {
            // A noisy drawing's depth is no better seen than within the coarser steps (on the
            // bench two steps read as well as four, and two filter passes fewer pay for step 7's
            // blend).
            let scales: &[f64] = if set_sigmas[r.set].noisy {
                &[0.94, 1.06]
            } else {
                &[0.92, 0.96, 1.04, 1.08]
            };
            for &s in scales {
                let shift = r.joints.get(Joint::Pelvis) * (s - 1.0);
                starts.push((r, JointPositions(r.joints.0.map(|p| p + shift))));
            }
        }
        let rescaled: Vec<Reading> = starts
            .into_par_iter()
            .map(|(r, start)| refine_from(r, &start))
            .collect();
        readings.extend(rescaled);
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // A noisy drawing's limb lengths say little about depth: the best readings are also
        // refined from their limb chains taken whole from the library (the configurations that
        // draw nearest the drawn joints), trusting the drawing only as far as its noise allows.
        let whole: Vec<Reading> = readings
            .par_iter()
            .take(self.config.depth_searched)
            .filter(|r| set_sigmas[r.set].noisy)
            .map(|r| refine_from(r, &self.library_chains(&cam, r)))
            .collect();
        readings.extend(whole);
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // Each limb chain of the best readings takes the near/far reading (of its upper and
        // lower part) that the library's chains find likeliest: of a child's figure, of more of
        // them (its readings turned about the spine and tilted above come unsettled, and a
        // turn's limbs may read likeliest the other way).
        if self.config.settle {
            let settled = if readings.first().is_some_and(|r| drawn_roots(r, extent) < 2) {
                self.config.settled.max(self.config.child_settled)
            } else {
                self.config.settled
            };
            readings
                .par_iter_mut()
                .take(settled)
                .for_each(|r| self.settle_chains(&cam, extent, r));
            readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        }
        // The best readings are polished on their drawn joints, all parts at once (the filter
        // fixed the torso before any limb was read); the polished reading stands beside the
        // original and the cost decides.
        // A child's figure says how its torso is turned only through its limbs: more of its best
        // readings are polished, and read with a pair swapped.
        let child = readings.first().is_some_and(|r| drawn_roots(r, extent) < 2);
        let wider = |n: usize| {
            if child && n > 0 {
                n.max(self.config.child_search)
            } else {
                n
            }
        };
        let polished: Vec<Reading> = readings
            .par_iter()
            .take(wider(self.config.polished))
            .filter_map(|r| self.polish_reading(&cam, extent, r, false))
            .collect();
        readings.extend(polished);
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // Which arm of the two (or which leg) is the left one is each pair's own doubt — from the
        // side, which is the nearer; the whole body's mirror (below) swaps both pairs at once.
        // The best clean readings of an unlabelled drawing are read again with only their legs,
        // or only their arms, named the other way round, from the pose with those two limbs
        // exchanged, and their chains settled and polished as the best readings' were.
        let pairs: Vec<(&Reading, bool)> = readings
            .iter()
            .take(wider(self.config.pair_swaps))
            .filter(|r| any_unlabelled && !set_sigmas[r.set].noisy)
            .flat_map(|r| [(r, true), (r, false)])
            .filter(|&(_, legs)| !if legs { legs_sided } else { arms_sided })
            .collect();
        let swapped: Vec<Vec<Reading>> = pairs
            .into_par_iter()
            .map(|(r, legs)| {
                let set = swap_pair(&sets[r.set], legs);
                let sig = set_sigmas[r.set];
                let start = swapped_pair(&r.joints, legs);
                let mut s = self.filter_pass(&cam, &set, extent, &start, false, &sig, r.nearest);
                s.set = r.set;
                s.set_cost = r.set_cost;
                s.cost += s.set_cost;
                if self.config.settle {
                    self.settle_chains(&cam, extent, &mut s);
                }
                let mut out: Vec<Reading> = Vec::with_capacity(2);
                if self.config.polished > 0 {
                    out.extend(self.polish_reading(&cam, extent, &s, false));
                }
                out.push(s);
                out
            })
            .collect();
        readings.extend(swapped.into_iter().flatten());
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        if let Some(best) = readings.first() {
            for p in probes {
                let sig = set_sigmas[best.set];
                let mut top: Option<Reading> = None;
                // Named as the best reading is, the other way round, and on an unlabelled
                // drawing with only its legs or only its arms the other way round (which of two
                // limbs is the left one is each pair's own doubt, read by `pair_swaps` above).
                let mut namings = vec![sets[best.set].clone(), swap_sides(&sets[best.set])];
                if any_unlabelled {
                    namings.extend(
                        [(true, legs_sided), (false, arms_sided)]
                            .into_iter()
                            .filter(|&(_, sided)| !sided)
                            .map(|(legs, _)| swap_pair(&sets[best.set], legs)),
                    );
                }
                // The probe is read under the naming that holds it best: the refit nearest it
                // in shape (PA-MPJPE).
                let mut nearest = f64::INFINITY;
                for set in namings {
                    let mut r = self.filter_pass(&cam, &set, extent, p, false, &sig, None);
                    r.set = best.set;
                    r.set_cost = best.set_cost;
                    r.cost += r.set_cost;
                    let d = crate::metrics::pa_mpjpe(&r.joints, p);
                    if d < nearest {
                        nearest = d;
                        top = Some(r);
                    }
                }
                if let Some(t) = top {
                    let mut t = match self.polish_reading(&cam, extent, &t, false) {
                        Some(p) if p.cost < t.cost && self.config.polished > 0 => p,
                        _ => t,
                    };
                    // Ranked as the readings are below: with the final ranking's own terms.
                    t.cost += self.final_terms(&cam, extent, &mut t);
                    probed.push(Probe::of(&t));
                }
            }
        }
        // Single-limb flips of the best reading.
        let limb_flips = |r: &Reading| -> Vec<Reading> {
            LIMBS
                .par_iter()
                .filter(|&&limb| r.matched[part_index(limb)].is_some())
                .map(|&limb| {
                    let mut f = r.clone();
                    f.joints = flip_limb(&r.joints, limb);
                    self.score(&cam, extent, &mut f);
                    f
                })
                .collect()
        };
        // The best reading's mirror seen from the other side, refined against the drawing named
        // the other way round (under perspective it draws only nearly alike). A drawing with a
        // labelled limb says which side is which: no mirror.
        let refit_mirror = |best: &Reading| -> Vec<Reading> {
            let set = swap_sides(&sets[best.set]);
            let sig = set_sigmas[best.set];
            let mirrored = crate::facing::mirrored(&best.joints);
            let mut m = self.filter_pass(&cam, &set, extent, &mirrored, false, &sig, None);
            m.set = best.set;
            m.set_cost = best.set_cost;
            m.cost += m.set_cost;
            // The best reading was polished on its drawn joints: so is its mirror, or the
            // polish alone would decide the facing.
            let mut out = Vec::with_capacity(3);
            if self.config.polished > 0 {
                out.extend(self.polish_reading(&cam, extent, &m, false));
            }
            out.push(m);
            out
        };
        // The mirror itself as well, each part matched to its mirror part's line: the filter's
        // refit may drift from it to another reading, and this one doubt should always be
        // offered.
        let raw_mirror = |best: &Reading| -> Reading {
            let mut raw = best.clone();
            raw.joints = crate::facing::mirrored(&best.joints);
            for p in Part::ALL {
                raw.matched[part_index(mirror_part(p))] = best.matched[part_index(p)];
            }
            raw.nearest = None;
            self.score(&cam, extent, &mut raw);
            raw
        };
        let flips: Vec<Reading> = match readings.first() {
            Some(best) if mirrorable => {
                let (mut flips, (mut refit, raw)) = rayon::join(
                    || limb_flips(best),
                    || rayon::join(|| refit_mirror(best), || raw_mirror(best)),
                );
                refit.push(raw);
                flips.extend(refit);
                flips
            }
            Some(best) => limb_flips(best),
            None => Vec::new(),
        };
        readings.extend(flips);
        readings
            .par_iter_mut()
            .for_each(|r| r.cost += self.final_terms(&cam, extent, r));
        readings.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        // The readings the best one may be blended with on a noisy drawing (step 7).
        let pool: Vec<(JointPositions, f64)> = readings
            .iter()
            .take(self.config.blend_pool)
            .map(|r| (r.joints, r.cost))
            .collect();
        let mut kept: Vec<Reading> = Vec::new();
        // One alternative is always the best reading's mirror seen from the other side (depths
        // reflected, left and right swapped: it draws alike, so this is the one doubt the drawing
        // cannot settle) — the refined reading nearest it, kept second until the end. From the
        // front, that is the figure facing the other way; from the side, the other limb of each
        // pair toward the camera.
        let mut toward_mirror: Option<Reading> = None;
        if let Some(first) = readings.first() {
            let mirror = crate::facing::mirrored(&first.joints).root_relative();
            let nearest = |a: &&Reading, b: &&Reading| {
                let da = a.joints.root_relative().mean_distance(&mirror) + 0.01 * a.cost;
                let db = b.joints.root_relative().mean_distance(&mirror) + 0.01 * b.cost;
                da.total_cmp(&db)
            };
            let offered = || {
                readings
                    .iter()
                    .skip(1)
                    .filter(|r| offered_as_mirror(&first.joints, &r.joints))
            };
            if let Some(other) = offered().min_by(nearest) {
                kept.push(first.clone());
                kept.push(other.clone());
            }
            // The reading kept second is the nearest the mirror counting its cost (a unit of
            // cost weighs as a centimetre), and where the drawing all but settles the doubt that
            // is a cheap reading no nearer the mirror than to the best. The nearest of those
            // nearer the mirror than to the best is then offered as well, last: the mirror
            // reading stays on offer, however unlikely.
            let toward = |r: &Reading| toward_mirror_of(&first.joints, &r.joints);
            if mirrorable && !kept.get(1).is_some_and(toward) {
                toward_mirror = offered().filter(|r| toward(r)).min_by(nearest).cloned();
            }
        }
        for r in readings {
            if kept.len() > self.config.max_alternatives {
                break;
            }
            if kept.iter().all(|k| distinct_readings(&k.joints, &r.joints)) {
                kept.push(r);
            }
        }
        // The ranking is done on the body's rigid torso: each returned reading of a clean drawing
        // now takes its drawn neck and shoulders (the person drawn shrugs, and their shoulders
        // are not the library's), its limbs polished again from there. Its cost stays the one it
        // was ranked by.
        kept.par_iter_mut().for_each(|r| {
            if let Some(p) = self.polish_reading(&cam, extent, r, true) {
                r.joints = p.joints;
                r.reproj_px = p.reproj_px;
            }
        });
        if self.config.soft_chains > 0 {
            kept.par_iter_mut()
                .enumerate()
                .take(self.config.soft_readings)
                .filter(|(_, r)| r.noise >= self.config.soft_min_noise)
                .for_each(|(k, r)| {
                    let either_side = k == 0 && self.config.soft_chains == 2;
                    self.soft_chains(&cam, extent, r, either_side);
                });
        }
        self.flipped_alternatives(&cam, extent, &mut kept, mirrorable);
        if let Some(best) = kept.first_mut() {
            self.blend_best(&cam, extent, best, &pool);
        }
        // Reshaped, softened or blended, two readings may have come to read alike: the later
        // goes (but the mirror, offered whenever it is not the best reading itself).
        let mut distinct: Vec<Reading> = Vec::with_capacity(kept.len());
        for (k, r) in kept.into_iter().enumerate() {
            let differs = |o: &Reading| {
                if mirrorable && k == 1 {
                    offered_as_mirror(&o.joints, &r.joints)
                } else {
                    distinct_readings(&o.joints, &r.joints)
                }
            };
            if distinct.iter().all(differs) {
                distinct.push(r);
            }
        }
        // The alternatives are ranked by what they cost, the mirror among them: it was kept
        // whatever it costs (the one doubt the drawing cannot settle), but where the drawing
        // settles it well, a cheaper flip of a limb is the likelier second reading.
        let mut kept = distinct;
        // The mirror reading put aside above joins them in its final shape, unless the best
        // reading changed so that it is no nearer the new best's mirror, or another alternative
        // is, or one already reads as it does (then the mirror is on offer through that one).
        if let (Some(mut m), Some(best)) = (toward_mirror, kept.first()) {
            let toward = |r: &Reading| toward_mirror_of(&best.joints, &r.joints);
            if !kept[1..].iter().any(toward) && toward(&m) {
                if let Some(p) = self.polish_reading(&cam, extent, &m, true) {
                    m.joints = p.joints;
                    m.reproj_px = p.reproj_px;
                }
                if kept[1..]
                    .iter()
                    .all(|k| distinct_readings(&k.joints, &m.joints))
                {
                    kept.push(m);
                }
            }
        }
        if kept.len() > 2 {
            kept[1..].sort_by(|a, b| a.cost.total_cmp(&b.cost));
        }
        // Of those, one within 2 cm PA of a cheaper one (a forearm turned a little, a shoulder
        // shrugged) is the same reading to whoever picks among the first three: it goes while
        // three remain, and a genuinely different one moves up.
        if self.config.alike_pa > 0.0 {
            kept = alike_out(kept, self.config.alike_pa, |r| &r.joints, |r| r.cost);
        }
        let best = kept
            .first()
            .cloned()
            .ok_or_else(|| SketchError::Unreadable("no hypothesis survived".into()))?;
        probed.insert(0, Probe::of(&best));
        // The best reading is the cheaper of itself and its mirror once both took their final
        // shape; a flip that costs less still (an alternative beside the mirror) scores as the
        // best one does, never more.
        let min_cost = best.cost;
        let weights: Vec<f64> = kept
            .iter()
            .map(|r| (-(r.cost - min_cost).max(0.0) / 2.0).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let inferred_of = |r: &Reading| -> Vec<Part> {
            Part::ALL
                .into_iter()
                .filter(|&p| r.matched[part_index(p)].is_none())
                .collect()
        };
        let inferred = inferred_of(&best);
        let low_confidence = best.matched[part_index(Part::Torso)].is_none()
            || inferred.len() > 5
            || best.reproj_px > 0.08 * extent
            // A body no library pose comes near (a square read as a torso, an arm and a leg): on
            // drawn figures this stays under 15 in 99 % of the bench's drawings.
            || best.implausibility > self.config.implausible
            || !best.joints.is_finite();
        if !best.joints.is_finite() {
            return Err(SketchError::Unreadable("the fit diverged".into()));
        }
        Ok((
            Estimate {
                joints: best.joints,
                alternatives: kept
                    .iter()
                    .zip(&weights)
                    .skip(1)
                    .map(|(r, w)| Alternative {
                        joints: r.joints,
                        score: w / total,
                        reprojection_error_px: r.reproj_px,
                        inferred: inferred_of(r),
                    })
                    .collect(),
                reprojection_error_px: best.reproj_px,
                inferred,
                low_confidence,
                score: weights[0] / total,
                body: self.build.map(prior::Build),
            },
            probed,
        ))
    }

    /// On a noisy drawing the best reading becomes the posterior mean of the readings that face
    /// its way: each is a reading the drawing cannot tell from it (a limb toward or away from the
    /// camera, a limb pair named the other way, another library start), and under squared error
    /// the Bayes estimate is the posterior mean, not the single likeliest reading. The weights are
    /// exp(−Δcost / 2T) at [`EstimatorConfig::blend_temperature`] T (the ranking cost is a
    /// negative log-posterior up to its loose fit scale; T > 1 widens it), the best reading itself
    /// weighted 1; the mean is taken root-relative and put back at the best reading's pelvis with
    /// its bone lengths ([`blend`]). Re-scores it. Readings facing the other way (more than 90°
    /// off) are left out: the mirror is an alternative of its own, and half a figure facing each
    /// way is neither reading.
    fn blend_best(
        &self,
        cam: &Camera,
        extent: f64,
        best: &mut Reading,
        pool: &[(JointPositions, f64)],
    ) {
        let t = self.config.blend_temperature;
        if t <= 0.0 || best.noise < self.config.soft_min_noise {
            return;
        }
        let same_facing = |j: &JointPositions| crate::facing::faces_alike(j, &best.joints);
        let mut group: Vec<(JointPositions, f64)> = vec![(best.joints, 1.0)];
        // The pool's first reading is the best one before its chains were made soft.
        for (j, c) in pool.iter().skip(1) {
            if same_facing(j) {
                group.push((*j, (-(c - best.cost).max(0.0) / (2.0 * t)).exp()));
            }
        }
        if group.len() < 2 {
            return;
        }
        let mean = blend(&best.joints, &group);
        if mean.is_finite() {
            best.joints = mean;
            self.score(cam, extent, best);
        }
    }

    /// What a clean drawing's reading adds to its cost for its limbs' reach under perspective
    /// ([`crate::facing::shortfall`]): its own body, its torso fitted rigidly to the drawn pelvis,
    /// shoulders and hips, hung from its drawn shoulders and hips at that torso's depths, pays the
    /// squared pixels by which its limbs fall short of the joints it reads in the drawing, over σ²
    /// ([`EstimatorConfig::reach_sigma`] of the extent, the drawing's noise in quadrature). The
    /// reading facing the wrong way, or with the wrong leg of a pair toward the camera, hangs a
    /// limb drawn at nearly its full length from the farther shoulder or hip, where it is drawn
    /// smaller, and pays; under weak perspective every reading reaches alike. 0 on a drawing
    /// noisier than [`EstimatorConfig::perspective_max_noise`] (there the noise says more than
    /// perspective does), when the test is off, or when the shoulders or hips are not drawn (a
    /// child's drawing starts the limbs at the neck and pelvis).
    fn reach_cost(&self, cam: &Camera, extent: f64, r: &Reading) -> f64 {
        let s = self.config.reach_sigma;
        if s <= 0.0 || r.noise > self.config.perspective_max_noise {
            return 0.0;
        }
        let sigma2 = (s * s + r.noise * r.noise) * extent * extent;
        crate::facing::shortfall(cam, &r.joints, &drawn_joints(r, extent))
            .map_or(0.0, |e| e / sigma2)
    }

    /// What a clean drawing's reading adds to its cost for its drawn limbs' directions seen
    /// along their rays: [`EstimatorConfig::foreshortening_weight`] times
    /// [`crate::facing::foreshortening`] over the limb parts it matched to the drawing. 0 on a
    /// drawing noisier than [`EstimatorConfig::perspective_max_noise`] (there it made the noisy
    /// variant's best of three worse: 11.7 → 6.9 % at the bench's seed 42), or when off.
    fn foreshortening_cost(&self, r: &Reading) -> f64 {
        let w = self.config.foreshortening_weight;
        if w <= 0.0 || r.noise > self.config.perspective_max_noise {
            return 0.0;
        }
        let drawn = LIMBS
            .into_iter()
            .filter(|&p| r.matched[part_index(p)].is_some());
        w * crate::facing::foreshortening(&r.joints, drawn, self.config.foreshortening_floor)
    }

    /// What the final ranking adds to a reading's cost once every reading has been refined:
    /// [`Estimator::final_fit`], [`Estimator::reach_cost`], [`Estimator::leg_pair_cost`] and
    /// [`Estimator::foreshortening_cost`].
    fn final_terms(&self, cam: &Camera, extent: f64, r: &mut Reading) -> f64 {
        self.final_fit(extent, r)
            + self.reach_cost(cam, extent, r)
            + self.leg_pair_cost(r)
            + self.foreshortening_cost(r)
    }

    /// What a clean drawing's reading adds to its cost when its fit is counted at
    /// [`EstimatorConfig::final_fit_sigma`] instead of `fit_sigma` (0 on a drawing noisier than
    /// [`EstimatorConfig::perspective_max_noise`], or when that scale is off or not tighter).
    fn final_fit(&self, extent: f64, r: &Reading) -> f64 {
        let f = self.config.final_fit_sigma;
        if f <= 0.0 || r.noise > self.config.perspective_max_noise || !r.reproj_px.is_finite() {
            return 0.0;
        }
        let fit = |clean: f64| (r.reproj_px / (clean * extent * r.fit_scale)).powi(2);
        (fit(f) - fit(self.config.fit_sigma)).max(0.0)
    }

    /// Rows of a matched observation for the update and for translation refitting.
    fn rows(
        &self,
        cam: &Camera,
        part: Part,
        obs: &Obs,
        joints: &JointPositions,
        extent: f64,
        sig: &Sigmas,
    ) -> Vec<Row> {
        let (prox, distal) = part.joints();
        let var = |j: Joint, sigma: f64| {
            let depth = -joints.get(j).z;
            (sigma * extent * cam.metres_per_px(depth)).powi(2)
        };
        let end_normal = |q: &Vector2<f64>| {
            let m = obs.normal.cross(&cam.ray(q));
            let n = m.norm();
            (n > 1e-9).then(|| m / n)
        };
        let mut rows = vec![Row {
            joint: distal,
            normal: obs.normal,
            var: var(distal, sig.line),
        }];
        if let Some(m) = end_normal(&obs.dist) {
            rows.push(Row {
                joint: distal,
                normal: m,
                var: var(distal, sig.end),
            });
        }
        if obs.prox_observed {
            rows.push(Row {
                joint: prox,
                normal: obs.normal,
                var: var(prox, sig.line),
            });
            if let Some(m) = end_normal(&obs.prox) {
                rows.push(Row {
                    joint: prox,
                    normal: m,
                    var: var(prox, sig.end),
                });
            }
        }
        rows
    }

    /// Finds the drawn item for `part` (a trusted label, or the overlap test and χ² gating).
    #[allow(clippy::too_many_arguments)]
    fn correspond(
        &self,
        cam: &Camera,
        items: &[Item],
        used: &[bool],
        part: Part,
        joints: &JointPositions,
        carried: &[Matrix3<f64>; JOINT_COUNT],
        cov: &DMatrix<f64>,
        extent: f64,
        sig: &Sigmas,
    ) -> Option<Obs> {
        let (prox, distal) = part.joints();
        let p1 = cam.project(&joints.get(prox));
        let p2 = cam.project(&joints.get(distal));
        let is_torso = part == Part::Torso;
        let orient = |a: Vector2<f64>, b: Vector2<f64>| {
            if (a - p1).norm() + (b - p2).norm() <= (b - p1).norm() + (a - p2).norm() {
                (a, b)
            } else {
                (b, a)
            }
        };
        // A trusted label wins outright.
        for (i, it) in items.iter().enumerate() {
            if let Item::Line(s) = it {
                if s.part == Some(part) && !used[i] {
                    let (a, b) = orient(s.a, s.b);
                    let normal = cam.plane_normal(&a, &b)?;
                    return Some(Obs {
                        item: i,
                        prox: a,
                        dist: b,
                        normal,
                        prox_observed: is_torso,
                    });
                }
            }
        }
        if part == Part::Head {
            let best = items
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .filter_map(|(i, it)| match it {
                    Item::Circle(c) => Some((i, *c)),
                    Item::Line(_) => None,
                })
                .min_by(|a, b| {
                    (a.1.centre - p2)
                        .norm()
                        .total_cmp(&(b.1.centre - p2).norm())
                });
            if let Some((i, c)) = best {
                if (c.centre - p2).norm() < 0.35 * extent {
                    let dir = c.centre - p1;
                    if dir.norm() > 1e-6 {
                        let dir = dir.normalize();
                        let dist = c.centre - dir * c.radius;
                        let normal = cam.plane_normal(&p1, &c.centre)?;
                        return Some(Obs {
                            item: i,
                            prox: p1,
                            dist,
                            normal,
                            prox_observed: false,
                        });
                    }
                }
            }
        }
        let pivot = joints.get(prox);
        let moving: &[Joint] = if is_torso { &Joint::ALL } else { &[distal] };
        let mut best: Option<(f64, Obs)> = None;
        let sigma_l = sig.line * extent;
        for (i, it) in items.iter().enumerate() {
            let Item::Line(s) = it else { continue };
            if used[i] || s.part.is_some() {
                continue;
            }
            // Far from the projected part in the image: no need for the gating algebra.
            let near = segments::point_segment_distance(&p1, &s.a, &s.b)
                .min(segments::point_segment_distance(&p2, &s.a, &s.b))
                .min(s.distance_to(&((p1 + p2) / 2.0)));
            if near > 0.35 * extent {
                continue;
            }
            let (a, b) = orient(s.a, s.b);
            // Overlap on the image line, either way round.
            let mid = (p1 + p2) / 2.0;
            let overlaps = overlap(&p1, &a, &b)
                || overlap(&p2, &a, &b)
                || overlap(&mid, &a, &b)
                || overlap(&a, &p1, &p2)
                || overlap(&b, &p1, &p2);
            if !overlaps {
                continue;
            }
            let Some(normal) = cam.plane_normal(&a, &b) else {
                continue;
            };
            let design_rows = [
                Row {
                    joint: prox,
                    normal,
                    var: 0.0,
                },
                Row {
                    joint: distal,
                    normal,
                    var: 0.0,
                },
            ];
            let (h, jac) = filter::linearise(joints, moving, &pivot, cov.nrows(), &design_rows);
            let mut z = &jac * cov * jac.transpose();
            // Carried position covariance of each end point from earlier updates.
            for (r, row) in design_rows.iter().enumerate() {
                z[(r, r)] += row.normal.dot(&(carried[row.joint.index()] * row.normal));
            }
            // Drawing noise: (∂h/∂l) L (∂h/∂l)ᵀ by finite differences over the four end coordinates.
            let mut g = DMatrix::<f64>::zeros(2, 4);
            let step = 0.5;
            for k in 0..4 {
                let (mut qa, mut qb) = (a, b);
                match k {
                    0 => qa.x += step,
                    1 => qa.y += step,
                    2 => qb.x += step,
                    _ => qb.y += step,
                }
                let Some(n2) = cam.plane_normal(&qa, &qb) else {
                    continue;
                };
                for (r, row) in design_rows.iter().enumerate() {
                    g[(r, k)] = (joints.get(row.joint).dot(&n2) - h[r]) / step;
                }
            }
            z += &g * g.transpose() * (sigma_l * sigma_l);
            let z2 = Matrix2::new(z[(0, 0)], z[(0, 1)], z[(1, 0)], z[(1, 1)]);
            let Some(zi) = z2.try_inverse() else { continue };
            let hv = Vector2::new(h[0], h[1]);
            // A limb drawn from the neck or the pelvis (a child's drawing) does not pass through
            // the shoulder or hip: gate on its distal end alone (rank 1, χ² 6.63 at 99 %), scaled
            // to the rank-2 gate so the two compare.
            let from_centre = torso_end(part).is_some_and(|centre| {
                let c = cam.project(&joints.get(centre));
                (a - c).norm() < 0.5 * (a - p1).norm()
            });
            let k = if from_centre {
                h[1] * h[1] / z[(1, 1)].max(1e-12) * (CHI2_GATE / CHI2_GATE_1)
            } else {
                hv.dot(&(zi * hv))
            };
            if k < CHI2_GATE && best.as_ref().is_none_or(|(bk, _)| k < *bk) {
                best = Some((
                    k,
                    Obs {
                        item: i,
                        prox: a,
                        dist: b,
                        normal,
                        prox_observed: is_torso,
                    },
                ));
            }
        }
        best.map(|(_, o)| o)
    }

    /// One pass of correspondence and EKF updates over the parts in the design's order; `coarse`
    /// passes (there to find which line is which part) iterate each update less.
    #[allow(clippy::too_many_arguments)]
    fn filter_pass(
        &self,
        cam: &Camera,
        items: &[Item],
        extent: f64,
        start: &JointPositions,
        coarse: bool,
        sig: &Sigmas,
        hint: Option<usize>,
    ) -> Reading {
        // A line split below adds its rest as an item: at most twice a part (once in each round)
        // and once more for the torso's run-on below the pelvis.
        let room = items.len() + 2 * PART_COUNT + 1;
        let mut items = {
            let mut own = Vec::with_capacity(room);
            own.extend_from_slice(items);
            own
        };
        let mut used = Vec::with_capacity(room);
        used.resize(items.len(), false);
        let mut joints = *start;
        let mut carried = [Matrix3::<f64>::zeros(); JOINT_COUNT];
        let mut matched: [Option<Obs>; PART_COUNT] = [None; PART_COUNT];
        let depth = (-start.get(Joint::Pelvis).z).max(0.1);
        // Round 0: the design's correspondence. Round 1: a part still unmatched whose parent is
        // matched takes the unused drawn line that starts at the parent's end (a stick figure is
        // connected, even where the hypothesis pointed the limb elsewhere).
        for (round, part) in [0, 1]
            .into_iter()
            .flat_map(|r| Part::ALL.into_iter().map(move |p| (r, p)))
        {
            if round == 1
                && (part == Part::Torso
                    || matched[part_index(part)].is_some()
                    || part
                        .parent()
                        .is_some_and(|p| matched[part_index(p)].is_none()))
            {
                continue;
            }
            let (prox, distal) = part.joints();
            let cov = if part == Part::Torso {
                let r = sig.torso_sd.powi(2);
                let lateral = (0.1f64).powi(2);
                let along = (0.15 * depth).powi(2);
                DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
                    r, r, r, lateral, lateral, along,
                ]))
            } else {
                DMatrix::identity(3, 3) * sig.limb_sd.powi(2)
            };
            let found = if round == 0 {
                self.correspond(
                    cam, &items, &used, part, &joints, &carried, &cov, extent, sig,
                )
            } else {
                attached(cam, &items, &used, part, &joints, extent).or_else(|| {
                    // Nothing starts at the parent's end: the parent's line was a straight limb
                    // drawn in one (parent and child collinear). Split it at the bone ratio.
                    let parent = part.parent()?;
                    let pobs = matched[part_index(parent)]?;
                    let Some(Item::Line(seg)) = items.get(pobs.item) else {
                        return None;
                    };
                    if seg.part.is_some() || parent == Part::Torso {
                        return None;
                    }
                    let (pprox, _) = parent.joints();
                    let l1 = (joints.get(prox) - joints.get(pprox)).norm();
                    let l2 = (joints.get(distal) - joints.get(prox)).norm();
                    let split = pobs.prox + (pobs.dist - pobs.prox) * (l1 / (l1 + l2).max(1e-9));
                    let rest = LineSegment {
                        a: split,
                        b: pobs.dist,
                        part: None,
                    };
                    let mut shortened = pobs;
                    shortened.dist = split;
                    matched[part_index(parent)] = Some(shortened);
                    snap_to_ray(
                        &mut joints,
                        moving_joints(parent),
                        pprox,
                        prox,
                        &cam.ray(&split),
                    );
                    items.push(Item::Line(rest));
                    used.push(false);
                    Some(Obs {
                        item: items.len() - 1,
                        prox: split,
                        dist: rest.b,
                        normal: cam.plane_normal(&rest.a, &rest.b)?,
                        prox_observed: false,
                    })
                })
            };
            let Some(mut obs) = found else {
                continue;
            };
            used[obs.item] = true;
            // A stroke running on past this part (a straight limb drawn in one line) is split at
            // the bone-length ratio; the rest is left for the child part.
            if let (Item::Line(seg), Some(child)) = (items[obs.item], child_of(part)) {
                let (_, child_end) = child.joints();
                // The hypothesis's own proportions (it is a whole library body).
                let l1 = (joints.get(distal) - joints.get(prox)).norm();
                let l2 = (joints.get(child_end) - joints.get(distal)).norm();
                let mid_depth = -(joints.get(prox).z + joints.get(distal).z) / 2.0;
                let max_len = cam.focal_px * l1 / mid_depth.max(0.1);
                let child_img = cam.project(&joints.get(child_end));
                let elbow_img = cam.project(&joints.get(distal));
                let prox_img = cam.project(&joints.get(prox));
                // The hypothesis says the line runs on into the child only when the child is long
                // in the image and continues the drawn line.
                let child_vec = child_img - elbow_img;
                let drawn_dir = (obs.dist - obs.prox).normalize();
                let reaches_child = part != Part::Torso
                    && child_vec.norm() > 0.6 * (elbow_img - prox_img).norm()
                    && child_vec.normalize().dot(&drawn_dir) > 0.9
                    && (obs.dist - child_img).norm() < (obs.dist - elbow_img).norm();
                // …and only when nothing drawn goes on from the drawn end already.
                let continued = items.iter().zip(&used).any(|(it, &u)| {
                    !u && matches!(it, Item::Line(o) if o.part.is_none()
                        && ((o.a - obs.dist).norm().min((o.b - obs.dist).norm()) < 0.04 * extent))
                });
                let too_long = if part == Part::Torso { 1.12 } else { 1.3 } * max_len;
                if seg.part.is_none() && (seg.length() > too_long || (reaches_child && !continued))
                {
                    let split = obs.prox + (obs.dist - obs.prox) * (l1 / (l1 + l2));
                    items.push(Item::Line(LineSegment {
                        a: split,
                        b: obs.dist,
                        part: None,
                    }));
                    used.push(false);
                    obs.dist = split;
                }
            }
            // A torso line that runs on below the pelvis (a straight leg drawn on from it) gives
            // the part beyond the projected pelvis back to the pool.
            if let (Part::Torso, Item::Line(seg)) = (part, items[obs.item]) {
                let d = obs.dist - obs.prox;
                let len2 = d.norm_squared();
                if seg.part.is_none() && len2 > 0.0 {
                    let u = (cam.project(&joints.get(prox)) - obs.prox).dot(&d) / len2;
                    if u > 0.15 && u < 0.7 && u * len2.sqrt() > 0.06 * extent {
                        let cut = obs.prox + d * u;
                        items.push(Item::Line(LineSegment {
                            a: obs.prox,
                            b: cut,
                            part: None,
                        }));
                        used.push(false);
                        obs.prox = cut;
                    }
                }
            }
            let mut rows = self.rows(cam, part, &obs, &joints, extent, sig);
            let mut cov = cov;
            if part == Part::Torso {
                let mut roots_seen = 0;
                // The torso's twist is seen in where the arms and legs start: tentative matches of
                // the upper arms and thighs add their drawn start points as shoulder and hip rows,
                // unless they start at the neck or pelvis (a child's drawing).
                for limb in [Part::UpperArmL, Part::UpperArmR, Part::ThighL, Part::ThighR] {
                    let Some(o) = self.correspond(
                        cam, &items, &used, limb, &joints, &carried, &cov, extent, sig,
                    ) else {
                        continue;
                    };
                    let (root_joint, _) = limb.joints();
                    let centre = if matches!(limb, Part::UpperArmL | Part::UpperArmR) {
                        Joint::Neck
                    } else {
                        Joint::Pelvis
                    };
                    let at_root = (cam.project(&joints.get(root_joint)) - o.prox).norm();
                    let at_centre = (cam.project(&joints.get(centre)) - o.prox).norm();
                    if at_root < at_centre {
                        roots_seen += 1;
                        let var = (sig.end * extent * cam.metres_per_px(-joints.get(root_joint).z))
                            .powi(2);
                        rows.push(Row {
                            joint: root_joint,
                            normal: o.normal,
                            var,
                        });
                        let m = o.normal.cross(&cam.ray(&o.prox));
                        if m.norm() > 1e-9 {
                            rows.push(Row {
                                joint: root_joint,
                                normal: m.normalize(),
                                var,
                            });
                        }
                    }
                }
                // With shoulders or hips drawn, the drawing itself says how the torso is turned:
                // the hypothesis's turn need not hold it back (from the side a library pose a
                // yaw step off is still the nearest fit).
                if roots_seen >= 2 {
                    let r = sig.torso_open_sd.powi(2);
                    for k in 0..3 {
                        cov[(k, k)] = r;
                    }
                }
            }
            let moving = moving_joints(part);
            let pivot = joints.get(prox);
            if part != Part::Torso && sig.snap {
                // Re-linearise at the reading the hypothesis suggests: the distal joint on its
                // drawn ray, on the hypothesis's side (toward or away from the camera).
                snap_to_ray(&mut joints, moving, prox, distal, &cam.ray(&obs.dist));
            }
            let Some(up) = filter::update_part(
                &mut joints,
                moving,
                pivot,
                &rows,
                &cov,
                if coarse { 2 } else { self.config.iterations },
            ) else {
                continue;
            };
            // Carry each moved joint's position covariance to the parts that hang from it.
            let pivot_now = joints.get(prox);
            for &j in moving {
                let p3 = up.position_cov(&(joints.get(j) - pivot_now));
                carried[j.index()] = if part == Part::Torso {
                    p3
                } else {
                    carried[prox.index()] + p3
                };
            }
            matched[part_index(part)] = Some(obs);
        }
        let unused_items = items
            .iter()
            .zip(&used)
            .filter(|(it, u)| {
                !**u && match it {
                    Item::Line(s) => s.length() > 0.05 * extent,
                    Item::Circle(_) => true,
                }
            })
            .count();
        let mut r = Reading {
            joints,
            matched,
            unused_items,
            reproj_px: 0.0,
            cost: 0.0,
            set: 0,
            set_cost: 0.0,
            fit_scale: sig.fit_scale,
            noise: sig.noise,
            implausibility: 0.0,
            nearest: hint,
            chain_memo: [None; 4],
            leg_pair_memo: None,
        };
        self.score(cam, extent, &mut r);
        r
    }

    /// The reading after [`polish::polish`] on its drawn joints, re-scored; `None` on a noisy
    /// drawing (its drawn joints are not worth bending the bones to) or when nothing moved.
    /// Polished to `reshape` it, the neck and each drawn shoulder also move off the body's rigid
    /// torso ([`EstimatorConfig::polish_shoulder`]) and only its reprojection error is new (its
    /// cost stays the one it was ranked by); `None` then as well unless the drawing is clean and
    /// shows a shoulder.
    fn polish_reading(
        &self,
        cam: &Camera,
        extent: f64,
        r: &Reading,
        reshape: bool,
    ) -> Option<Reading> {
        if r.noise > self.config.polish_max_noise {
            return None;
        }
        let mut targets = Vec::new();
        for part in Part::ALL {
            let Some(obs) = r.matched[part_index(part)] else {
                continue;
            };
            let (prox, distal) = part.joints();
            targets.push((distal, obs.dist));
            if obs.prox_observed {
                targets.push((prox, obs.prox));
            }
            // The drawn start of an upper arm or thigh is its shoulder or hip unless drawn from
            // the neck or pelvis.
            if let Some(centre) = torso_end(part) {
                let at_root = (cam.project(&r.joints.get(prox)) - obs.prox).norm();
                let at_centre = (cam.project(&r.joints.get(centre)) - obs.prox).norm();
                if at_root < at_centre {
                    targets.push((prox, obs.prox));
                }
            }
        }
        let depth = (-r.joints.get(Joint::Pelvis).z).max(0.1);
        // A shoulder moves off the body's rigid torso only where drawn, and the neck only with a
        // drawn shoulder (arms drawn from the neck say nothing of where the shoulders are).
        let drawn = |j: Joint| reshape && targets.iter().any(|(t, _)| *t == j);
        let shoulder_drawn = drawn(Joint::ShoulderL) || drawn(Joint::ShoulderR);
        let neck_free = drawn(Joint::Neck) && shoulder_drawn;
        let trusted = r.noise <= self.config.reshape_max_noise;
        if reshape && !(trusted && shoulder_drawn && self.config.polish_shoulder > 0.0) {
            return None;
        }
        let sp = polish::Spreads {
            pixel: extent * (r.noise.powi(2) + self.config.polish_floor.powi(2)).sqrt(),
            torso: self.config.torso_rotation_sd,
            limb: self.config.polish_limb,
            length: self.config.polish_length,
            neck: if neck_free {
                self.config.polish_neck
            } else {
                0.0
            },
            shoulders: [Joint::ShoulderL, Joint::ShoulderR].map(|j| {
                if drawn(j) {
                    self.config.polish_shoulder
                } else {
                    0.0
                }
            }),
            lateral: 0.1,
            depth: 0.15 * depth,
            iterations: if reshape {
                self.config.reshape_iterations
            } else {
                self.config.polish_iterations
            },
        };
        let joints = polish::polish(cam, &r.joints, &targets, &sp)?;
        let mut out = r.clone();
        out.joints = joints;
        if reshape {
            // Its rank stays: only its fit to the drawing is new.
            out.reproj_px = reprojection_px(cam, &out).0;
        } else {
            self.score(cam, extent, &mut out);
        }
        Some(out)
    }

    /// A reading with each drawn limb chain replaced by the library chain configuration whose
    /// middle and end joints project nearest the drawn ones (in its torso frame, with its bone
    /// lengths).
    fn library_chains(&self, cam: &Camera, r: &Reading) -> JointPositions {
        replace_chains(r, |c, _, u, l| {
            self.prior.best_library_chain(&r.joints, c, |m, e| {
                let mut k = (cam.project(m) - u.dist).norm_squared();
                if let Some(l) = l {
                    k += (cam.project(e) - l.dist).norm_squared();
                }
                k
            })
        })
    }

    /// Replaces each drawn limb chain of a reading by its posterior mean over the library's
    /// chains given the drawn middle and end joints ([`PosePrior::chain_posterior`]): image error
    /// Gaussian with σ² = (noise² + floor²)·extent² per coordinate, where noise is the drawing's
    /// estimated end-point noise. Unless `either_side`, only configurations with each drawn part
    /// on the reading's own near/far side count (an alternative stays the reading it is).
    /// Re-scores it.
    fn soft_chains(&self, cam: &Camera, extent: f64, r: &mut Reading, either_side: bool) {
        let sigma = extent * (r.noise.powi(2) + self.config.soft_floor.powi(2)).sqrt();
        let inv = 1.0 / (2.0 * sigma * sigma).max(1e-12);
        let joints = replace_chains(r, |c, (upper, lower), u, l| {
            let root_p = r.joints.get(upper.joints().0);
            let side_u = near_far(&r.joints, upper);
            let side_l = near_far(&r.joints, lower);
            let same_side = |v: Vector3<f64>, side: i8| {
                side == 0 || (v.z > 0.0) == (side > 0) || v.z.abs() < 0.2 * v.norm()
            };
            self.prior.chain_posterior(
                &r.joints,
                c,
                |m| (cam.project(m) - u.dist).norm_squared() * inv,
                |e| l.map_or(0.0, |l| (cam.project(e) - l.dist).norm_squared() * inv),
                |m, e| {
                    either_side
                        || (same_side(m - root_p, side_u)
                            && (l.is_none() || same_side(e - m, side_l)))
                },
            )
        });
        r.joints = joints;
        self.score(cam, extent, r);
    }

    /// Turns each limb chain of a reading to the near/far reading of its drawn parts (both
    /// intersections of each distal joint's ray with its bone's sphere, [`flip_limb`]) whose
    /// configuration is nearest the library's chains; the image stays the same. Re-scores it.
    fn settle_chains(&self, cam: &Camera, extent: f64, r: &mut Reading) {
        for (c, (upper, lower)) in CHAIN_PARTS.into_iter().enumerate() {
            let drawn = |p: Part| r.matched[part_index(p)].is_some();
            let total = |k: ChainCost| k.0 + k.1;
            let mut best = (
                self.chain_cost_memo(&mut r.chain_memo[c], &r.joints, c),
                r.joints,
            );
            for o in 1..4 {
                if (o & 1 != 0 && !drawn(upper)) || (o & 2 != 0 && !drawn(lower)) {
                    continue;
                }
                let j = flip_chain(&r.joints, (upper, lower), o);
                if let Some(d) = prior::chain_point(&j, c).and_then(|q| self.chain_cost(&q, c)) {
                    if best.0.is_none_or(|b| total(d) < total(b)) {
                        best = (Some(d), j);
                    }
                }
            }
            r.joints = best.1;
            // Flipping another chain's limbs leaves this chain's configuration as it is.
            r.chain_memo[c] =
                prior::chain_point(&r.joints, c).zip(best.0.filter(|&b| total(b).is_finite()));
        }
        self.score(cam, extent, r);
    }

    /// The next likeliest near/far readings of `r`'s limb chains taken together. Each chain has
    /// four readings (its upper and its lower part each toward or away from the camera, both
    /// drawn where they were, [`flip_limb`]); each costs what the library's chains say of it
    /// ([`Estimator::chain_cost`]) plus its joint limits, and those costs add over the chains.
    /// Of the combinations that change `min_parts` parts or more, the `k` cheapest are scored
    /// whole. They ask which limbs are the other way, one or several at once, as an arm and a
    /// leg drawn foreshortened both may be.
    fn chain_combinations(
        &self,
        cam: &Camera,
        extent: f64,
        r: &Reading,
        k: usize,
        min_parts: u32,
    ) -> Vec<Reading> {
        if k == 0 {
            return Vec::new();
        }
        let base_limits = joint_limit_penalty(&r.joints);
        let drawn = |p: Part| r.matched[part_index(p)].is_some();
        let mut costs = [[None::<f64>; 4]; 4];
        // Each chain's flipped configurations and their costs, for the combinations' memos.
        let mut memos = [[None::<(prior::ChainPoint, ChainCost)>; 4]; 4];
        for (c, chain) in CHAIN_PARTS.into_iter().enumerate() {
            for o in 0..4 {
                if (o & 1 != 0 && !drawn(chain.0)) || (o & 2 != 0 && !drawn(chain.1)) {
                    continue;
                }
                let j = flip_chain(&r.joints, chain, o);
                let q = prior::chain_point(&j, c);
                let cost = q.and_then(|q| self.chain_cost(&q, c));
                memos[c][o] = q.zip(cost);
                costs[c][o] =
                    cost.map(|(near, dens)| near + dens + joint_limit_penalty(&j) - base_limits);
            }
        }
        arm_and_leg_combinations(&costs, k, min_parts)
            .into_par_iter()
            .map(|o| {
                let mut f = r.clone();
                for (c, chain) in CHAIN_PARTS.into_iter().enumerate() {
                    f.joints = flip_chain(&f.joints, chain, o[c]);
                    // Flipping one chain leaves the others' configurations as they were.
                    f.chain_memo[c] = memos[c][o[c]];
                }
                self.score(cam, extent, &mut f);
                f
            })
            .collect()
    }

    /// The alternatives once the returned readings have taken their final shape: the best
    /// reading's `alternative_flips` and its first alternative's (its mirror's) `mirror_flips`
    /// cheapest near/far readings of their limb chains ([`Estimator::chain_combinations`], one part
    /// flipped or more: a drawing says nothing of which way a limb points but for perspective,
    /// the library and the joint limits) join the kept alternatives, all scored as the final
    /// ranking scores, and the cheapest distinct ones are kept. A flip of the best reading that
    /// costs less than it becomes the best. The mirror, the one doubt the drawing cannot
    /// settle, stays an alternative whatever it costs (kept second here; the estimate ranks the
    /// alternatives by cost at the end).
    fn flipped_alternatives(
        &self,
        cam: &Camera,
        extent: f64,
        kept: &mut Vec<Reading>,
        mirrorable: bool,
    ) {
        let k = self.config.alternative_flips;
        if k == 0
            || kept
                .first()
                .is_none_or(|b| b.noise >= self.config.perspective_max_noise)
        {
            return;
        }
        let rescored = |mut r: Reading| {
            self.score(cam, extent, &mut r);
            r.cost += self.final_terms(cam, extent, &mut r);
            r
        };
        // The best reading and its mirror each take their own cheapest flip when it costs less
        // than they do (once in their final shape, a flip may read the drawing better); the
        // rest join the pool. On a drawing that could be its mirror the two stay first, the one
        // doubt the drawing cannot settle, and the cheaper of them in its final shape is the
        // best reading; on one whose labels say which side is which, the first alternative is
        // only the reading nearest the mirror, and it takes its place by cost.
        let mut pool: Vec<Reading> = Vec::new();
        let mut rest = std::mem::take(kept)
            .into_par_iter()
            .map(rescored)
            .collect::<Vec<_>>()
            .into_iter();
        let sides: Vec<(Reading, usize)> = rest
            .next()
            .map(|b| (b, k))
            .into_iter()
            .chain(rest.next().map(|m| (m, self.config.mirror_flips)))
            .collect();
        let shaped: Vec<(Reading, Vec<Reading>)> = sides
            .into_par_iter()
            .map(|(side, k)| {
                let mut flips: Vec<Reading> = self
                    .chain_combinations(cam, extent, &side, k, 1)
                    .into_par_iter()
                    .map(|mut f| {
                        f.cost += self.final_terms(cam, extent, &mut f);
                        f
                    })
                    .collect();
                flips.sort_by(|a, b| a.cost.total_cmp(&b.cost));
                match flips.first() {
                    Some(f) if f.cost < side.cost => {
                        let f = flips.remove(0);
                        flips.push(side);
                        (f, flips)
                    }
                    _ => (side, flips),
                }
            })
            .collect();
        for (i, (side, flips)) in shaped.into_iter().enumerate() {
            if i == 0 || mirrorable {
                kept.push(side);
            } else {
                pool.push(side);
            }
            pool.extend(flips);
        }
        // The facing by the final cost: on the bench's held-out poses of three frame phases the
        // tuning never saw, the mirror that costs less once shaped faces the truth's way about
        // twice as often as the reading ranked first before (session 25).
        if self.config.final_facing && mirrorable && kept.len() == 2 && kept[1].cost < kept[0].cost
        {
            kept.swap(0, 1);
        }
        pool.extend(rest);
        pool.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        for r in pool {
            if kept.len() > self.config.max_alternatives {
                break;
            }
            if kept.iter().all(|o| distinct_readings(&o.joints, &r.joints)) {
                kept.push(r);
            }
        }
    }

    /// The filter's weights for a drawing whose end points are off by `noise` (σ per coordinate,
    /// as a share of the figure's extent, estimated from its junctions): from the configured
    /// clean-drawing spreads, blended toward trusting the library's limb directions more than the
    /// drawn lengths as the noise grows to 2 %.
    fn sigmas(&self, noise: f64) -> Sigmas {
        let w =
            ((noise - self.config.noise_floor) / (0.02 - self.config.noise_floor)).clamp(0.0, 1.0);
        Sigmas {
            line: self.config.line_sigma * (1.0 + w * (self.config.noisy_line - 1.0)),
            end: self.config.end_sigma * (1.0 + w * (self.config.noisy_end - 1.0)),
            limb_sd: self.config.limb_rotation_sd * (1.0 + w * (self.config.noisy_limb - 1.0)),
            torso_sd: self.config.torso_rotation_sd * (1.0 + w * (self.config.noisy_torso - 1.0)),
            // Fading to the tight spread as the noise grows: noisy start points fix little.
            torso_open_sd: self.config.torso_drawn_sd
                + w * (self.config.torso_rotation_sd * self.config.noisy_torso
                    - self.config.torso_drawn_sd),
            snap: w < 0.5,
            fit_scale: {
                let fs = self.config.fit_sigma * (1.0 + w * (self.config.noisy_fit - 1.0));
                fs / self.config.fit_sigma * (1.0 + (noise / fs).powi(2)).sqrt()
            },
            noise,
            noisy: w >= 0.5,
        }
    }

    /// Ranking cost of a pose's limb chain `c`, read once as its configuration `q`
    /// ([`prior::chain_point`]), under the library's chains: its distance d to the nearest
    /// configuration, (d / `chain_scale`)² (part of a reading's implausibility), and, weighted by
    /// `chain_density`, −2 ln ρ of the chains' kernel density there
    /// ([`PosePrior::chain_density`], bandwidth `chain_bandwidth`). The nearest distance says
    /// whether the library ever held the limb so; the density says how often — a forearm
    /// pointing back beside the body is in the library, yet far less common than in front of it,
    /// and that is much of what tells a reading from its mirror.
    fn chain_cost(&self, q: &prior::ChainPoint, c: usize) -> Option<ChainCost> {
        let d = self.prior.chain_distance_at(q, c)?;
        let near = (d / self.config.chain_scale).powi(2);
        if self.config.chain_density <= 0.0 {
            return Some((near, 0.0));
        }
        let rho = self
            .prior
            .chain_density_at(q, c, self.config.chain_bandwidth);
        Some((near, -2.0 * self.config.chain_density * rho.max(1e-12).ln()))
    }

    /// [`Estimator::chain_cost`] through a reading's memo of that chain: looked up only when the
    /// chain's configuration differs from the remembered one.
    fn chain_cost_memo(
        &self,
        memo: &mut Option<(prior::ChainPoint, ChainCost)>,
        j: &JointPositions,
        c: usize,
    ) -> Option<ChainCost> {
        memoised(memo, prior::chain_point(j, c), |q| self.chain_cost(q, c))
    }

    /// What a clean drawing's reading adds to its cost for its legs together: weighted by
    /// `leg_pair_density`, −2 ln ρ of the library's legs' kernel density there
    /// ([`PosePrior::leg_pair_density`], bandwidth `leg_pair_bandwidth`), through the reading's
    /// memo. Each leg read toward or away from the camera draws alike, and the chains' own
    /// densities weigh each leg alone; the two together tell a stride from both legs forward.
    /// 0 when off, on a drawing noisier than [`EstimatorConfig::leg_pair_max_noise`], or for a
    /// degenerate leg. Only in the final ranking: in every score, the filter's raw readings
    /// and their namings too, it made unlabelled drawings read 9 mm worse on the bench.
    fn leg_pair_cost(&self, r: &mut Reading) -> f64 {
        let w = self.config.leg_pair_density;
        if w <= 0.0 || r.noise > self.config.leg_pair_max_noise {
            return 0.0;
        }
        // The memo's key is the density's query ([`PosePrior::leg_pair_density`] at `q`).
        let key = prior::leg_pair_point(&r.joints, false);
        memoised(&mut r.leg_pair_memo, key, |q| {
            let rho = self
                .prior
                .leg_pairs
                .density(q, self.config.leg_pair_bandwidth);
            Some(-2.0 * w * rho.max(1e-12).ln())
        })
        .unwrap_or(0.0)
    }

    /// Reprojection error and ranking cost of a reading.
    fn score(&self, cam: &Camera, extent: f64, r: &mut Reading) {
        let (reproj, sq, n) = reprojection_px(cam, r);
        r.reproj_px = reproj;
        let sigma = self.config.fit_sigma * extent * r.fit_scale;
        let fit = if n > 0 {
            sq / n as f64 / (sigma * sigma)
        } else {
            100.0
        };
        // The library's poses are on its own body: a reading on another is put on it first.
        let (lib, nearest) = match &self.body {
            Some(_) => self
                .prior
                .nearest_in_library(&self.prior.body.pose(&r.joints), r.nearest),
            None => self.prior.nearest_in_library(&r.joints, r.nearest),
        };
        r.nearest = Some(nearest);
        let lib = lib / self.config.library_scale;
        let (mut chains, mut density) = (0.0, 0.0);
        for c in 0..4 {
            if let Some((near, dens)) = self.chain_cost_memo(&mut r.chain_memo[c], &r.joints, c) {
                chains += near;
                density += dens;
            }
        }
        let missing = r.matched.iter().filter(|m| m.is_none()).count() as f64;
        r.implausibility =
            self.config.library_weight * lib * lib + chains + joint_limit_penalty(&r.joints);
        r.cost = r.set_cost
            + fit
            + r.implausibility
            + density
            + MISSING_PART_COST * missing
            + UNUSED_ITEM_COST * r.unused_items as f64;
        if !r.cost.is_finite() {
            r.cost = f64::MAX;
        }
    }
}

/// The value at `key` through a one-entry memo: `compute` runs only when the key differs from
/// the remembered one; no key (a degenerate configuration) forgets the memo.
fn memoised<K: Copy + PartialEq, V: Copy>(
    memo: &mut Option<(K, V)>,
    key: Option<K>,
    compute: impl FnOnce(&K) -> Option<V>,
) -> Option<V> {
    let Some(k) = key else {
        *memo = None;
        return None;
    };
    if let Some((was, v)) = *memo {
        if was == k {
            return Some(v);
        }
    }
    let v = compute(&k);
    *memo = v.map(|v| (k, v));
    v
}

/// `r`'s joints with each drawn limb chain's middle and end joints put where `chain` says
/// (given the chain's index, its upper and lower part, and their matched lines, the lower one's
/// when drawn); a chain it says nothing for, or whose upper part is not drawn, stays. Each chain
/// is worked out on its own, in parallel, from `r`'s own joints.
fn replace_chains<F>(r: &Reading, chain: F) -> JointPositions
where
    F: Fn(usize, (Part, Part), Obs, Option<Obs>) -> Option<(Vector3<f64>, Vector3<f64>)> + Sync,
{
    let found: Vec<_> = CHAIN_PARTS
        .into_par_iter()
        .enumerate()
        .filter_map(|(c, (upper, lower))| {
            let u = r.matched[part_index(upper)]?;
            let l = r.matched[part_index(lower)];
            Some((
                upper.joints().1,
                lower.joints().1,
                chain(c, (upper, lower), u, l)?,
            ))
        })
        .collect();
    let mut out = r.joints;
    for (mid, end, (m, e)) in found {
        out.set(mid, m);
        out.set(end, e);
    }
    out
}

/// Turns a part (its `moving` joints, about `prox`) so that `distal` lies on `ray` at the bone's
/// length, keeping its near/far sense; the nearest point of the ray when the bone cannot reach it.
fn snap_to_ray(
    joints: &mut JointPositions,
    moving: &[Joint],
    prox: Joint,
    distal: Joint,
    ray: &Vector3<f64>,
) {
    let p = joints.get(prox);
    let d = joints.get(distal);
    let v = d - p;
    let len = v.norm();
    if len < 1e-9 {
        return;
    }
    let rp = ray.dot(&p);
    let side = if ray.dot(&d) >= rp { 1.0 } else { -1.0 };
    let disc = rp * rp - p.norm_squared() + len * len;
    let s = rp + side * disc.max(0.0).sqrt();
    let target = ray * s - p;
    if target.norm() < 1e-9 {
        return;
    }
    // (nalgebra takes the acos of the unit vectors' dot product, which rounding can push past
    // 1 when they are nearly parallel: a limb already on its ray would become NaN.)
    let Some(rot) = nalgebra::Rotation3::rotation_between(&v, &target)
        .filter(|r| r.matrix().iter().all(|x| x.is_finite()))
    else {
        return;
    };
    for &j in moving {
        joints.set(j, p + rot * (joints.get(j) - p));
    }
}

/// The unused unlabelled line that starts nearest the projected proximal joint of `part` (or, for
/// an upper limb, the neck or pelvis), within 8 % of the figure's extent, oriented from there.
fn attached(
    cam: &Camera,
    items: &[Item],
    used: &[bool],
    part: Part,
    joints: &JointPositions,
    extent: f64,
) -> Option<Obs> {
    let (prox, _) = part.joints();
    let p1 = cam.project(&joints.get(prox));
    // An upper limb may also start at the neck or the pelvis (a child's drawing).
    let centre = torso_end(part).map(|j| cam.project(&joints.get(j)));
    let mut best: Option<(f64, usize, Vector2<f64>, Vector2<f64>)> = None;
    for (i, it) in items.iter().enumerate() {
        let Item::Line(s) = it else { continue };
        if used[i] || s.part.is_some() {
            continue;
        }
        for (a, b) in [(s.a, s.b), (s.b, s.a)] {
            let d = centre.map_or((a - p1).norm(), |c| (a - p1).norm().min((a - c).norm()));
            if d < 0.08 * extent && best.as_ref().is_none_or(|x| d < x.0) {
                best = Some((d, i, a, b));
            }
        }
    }
    let (_, item, a, b) = best?;
    Some(Obs {
        item,
        prox: a,
        dist: b,
        normal: cam.plane_normal(&a, &b)?,
        prox_observed: false,
    })
}

/// The drawing's items with the parts a reading found as labels (proximal end first); items it
/// left unmatched stay as they were.
fn labelled_items(r: &Reading, items: &[Item]) -> Vec<Item> {
    let mut used = vec![false; items.len()];
    let mut out = Vec::new();
    for part in Part::ALL {
        let Some(obs) = r.matched[part_index(part)] else {
            continue;
        };
        if obs.item < used.len() {
            used[obs.item] = true;
        }
        match items.get(obs.item) {
            Some(Item::Circle(c)) => out.push(Item::Circle(*c)),
            _ => out.push(Item::Line(LineSegment {
                a: obs.prox,
                b: obs.dist,
                part: Some(part),
            })),
        }
    }
    for (it, u) in items.iter().zip(used) {
        if !u {
            out.push(*it);
        }
    }
    out
}

/// How many of a reading's shoulders and hips are drawn ([`drawn_joints`]): none on a child's
/// figure, whose arms start at the neck and legs at the pelvis.
fn drawn_roots(r: &Reading, extent: f64) -> usize {
    let drawn = drawn_joints(r, extent);
    [Joint::ShoulderL, Joint::ShoulderR, Joint::HipL, Joint::HipR]
        .iter()
        .filter(|j| drawn[j.index()].is_some())
        .count()
}

/// The drawn image points of a reading's joints, from its matched lines: the torso's two ends (its
/// pelvis end when drawn), each limb line's distal end, and each upper arm's or thigh's start when
/// it is drawn from a shoulder or hip (more than 1 % of the extent from the drawn neck or pelvis;
/// a child's drawing starts them there).
fn drawn_joints(r: &Reading, extent: f64) -> crate::facing::Drawn {
    let mut out: crate::facing::Drawn = [None; JOINT_COUNT];
    let torso = r.matched[part_index(Part::Torso)];
    if let Some(t) = torso {
        out[Joint::Neck.index()] = Some(t.dist);
        if t.prox_observed {
            out[Joint::Pelvis.index()] = Some(t.prox);
        }
    }
    for part in Part::ALL {
        if part == Part::Torso || part == Part::Head {
            continue;
        }
        let Some(obs) = r.matched[part_index(part)] else {
            continue;
        };
        let (prox, distal) = part.joints();
        out[distal.index()] = Some(obs.dist);
        let root = match (torso_end(part), torso) {
            (Some(Joint::Neck), Some(t)) => Some(t.dist),
            (Some(_), Some(t)) if t.prox_observed => Some(t.prox),
            _ => None,
        };
        if let Some(root) = root {
            if (obs.prox - root).norm() > 0.01 * extent {
                out[prox.index()] = Some(obs.prox);
            }
        }
    }
    out
}

/// The drawn joints of a labelled reading (image points in "up" coordinates, x right, y up) for a
/// library look-up: each labelled line's distal joint, the torso's pelvis, a head circle's head
/// joint (where the circle meets the neck→centre line), and a shoulder or hip where an upper limb
/// is drawn from it rather than from the neck or pelvis (a child's drawing). Lines are taken
/// proximal end first.
fn observed_joints(set: &[Item], extent: f64) -> Vec<(Joint, Vector2<f64>)> {
    let up = |q: &Vector2<f64>| Vector2::new(q.x, -q.y);
    let torso = set.iter().find_map(|it| match it {
        Item::Line(s) if s.part == Some(Part::Torso) => Some(*s),
        _ => None,
    });
    let mut out = Vec::with_capacity(JOINT_COUNT);
    for it in set {
        match it {
            Item::Line(s) => {
                let Some(part) = s.part else { continue };
                let (prox, distal) = part.joints();
                out.push((distal, up(&s.b)));
                let root = match (part, torso) {
                    (Part::Torso, _) => {
                        out.push((prox, up(&s.a)));
                        None
                    }
                    (Part::UpperArmL | Part::UpperArmR, Some(t)) => Some(t.b),
                    (Part::ThighL | Part::ThighR, Some(t)) => Some(t.a),
                    _ => None,
                };
                if let Some(r) = root {
                    if (s.a - r).norm() > 0.04 * extent {
                        out.push((prox, up(&s.a)));
                    }
                }
            }
            Item::Circle(c) => {
                let Some(t) = torso else { continue };
                let has_head_line = set
                    .iter()
                    .any(|i| matches!(i, Item::Line(s) if s.part == Some(Part::Head)));
                let d = c.centre - t.b;
                if !has_head_line && d.norm() > 1e-9 {
                    out.push((Joint::Head, up(&(c.centre - d.normalize() * c.radius))));
                }
            }
        }
    }
    out
}

/// A fully labelled drawing's items with every line oriented proximal end first: the torso's neck
/// end is the one nearer the head (its line or circle), else nearer the upper arms, else the upper
/// one; every other part starts at the end nearer where it hangs from (the neck for the head and
/// the arms, the pelvis for the legs, the upper limb's far end for a lower limb). `None` without a
/// torso line.
fn oriented_labels(items: &[Item]) -> Option<Vec<Item>> {
    let line = |p: Part| {
        items.iter().find_map(|it| match it {
            Item::Line(s) if s.part == Some(p) => Some(*s),
            _ => None,
        })
    };
    let torso = line(Part::Torso)?;
    let dist_to = |q: &Vector2<f64>, s: &LineSegment| (q - s.a).norm().min((q - s.b).norm());
    let head_hint: Option<(Vector2<f64>, Vector2<f64>)> = line(Part::Head)
        .map(|h| (h.a, h.b))
        .or_else(|| {
            items.iter().find_map(|it| match it {
                Item::Circle(c) => Some((c.centre, c.centre)),
                _ => None,
            })
        })
        .or_else(|| {
            line(Part::UpperArmL)
                .or(line(Part::UpperArmR))
                .map(|u| (u.a, u.b))
        });
    let neck_is_b = match head_hint {
        Some((a, b)) => {
            let hint = LineSegment { a, b, part: None };
            dist_to(&torso.b, &hint) <= dist_to(&torso.a, &hint)
        }
        None => torso.b.y <= torso.a.y,
    };
    let (pelvis, neck) = if neck_is_b {
        (torso.a, torso.b)
    } else {
        (torso.b, torso.a)
    };
    let mut oriented: Vec<LineSegment> = vec![LineSegment {
        a: pelvis,
        b: neck,
        part: Some(Part::Torso),
    }];
    let orient = |s: LineSegment, anchor: Vector2<f64>| {
        if (s.a - anchor).norm() <= (s.b - anchor).norm() {
            s
        } else {
            LineSegment {
                a: s.b,
                b: s.a,
                part: s.part,
            }
        }
    };
    for (p, anchor) in [
        (Part::Head, neck),
        (Part::UpperArmL, neck),
        (Part::UpperArmR, neck),
        (Part::ThighL, pelvis),
        (Part::ThighR, pelvis),
    ] {
        if let Some(s) = line(p) {
            oriented.push(orient(s, anchor));
        }
    }
    for (p, upper, fallback) in [
        (Part::ForearmL, Part::UpperArmL, neck),
        (Part::ForearmR, Part::UpperArmR, neck),
        (Part::ShinL, Part::ThighL, pelvis),
        (Part::ShinR, Part::ThighR, pelvis),
    ] {
        let anchor = oriented
            .iter()
            .find(|s| s.part == Some(upper))
            .map_or(fallback, |u| u.b);
        if let Some(s) = line(p) {
            oriented.push(orient(s, anchor));
        }
    }
    let mut out: Vec<Item> = oriented.into_iter().map(Item::Line).collect();
    out.extend(
        items
            .iter()
            .filter(|it| matches!(it, Item::Circle(_)))
            .copied(),
    );
    Some(out)
}

/// End-point noise of an oriented labelled drawing (σ per coordinate as a share of `extent`), as
/// [`parse::Parse::noise_share`] reads it: from the gaps where the head meets the torso's neck
/// end and where each lower limb meets its upper limb, those that meet exactly left out.
fn labelled_noise(set: &[Item], extent: f64) -> f64 {
    let line = |p: Part| {
        set.iter().find_map(|it| match it {
            Item::Line(s) if s.part == Some(p) => Some(*s),
            _ => None,
        })
    };
    let pairs = [
        (Part::Torso, Part::Head),
        (Part::UpperArmL, Part::ForearmL),
        (Part::UpperArmR, Part::ForearmR),
        (Part::ThighL, Part::ShinL),
        (Part::ThighR, Part::ShinR),
    ];
    let gaps: Vec<f64> = pairs
        .iter()
        .filter_map(|&(a, b)| Some((line(b)?.a - line(a)?.b).norm_squared()))
        .filter(|&g| g > 1e-6)
        .collect();
    if gaps.is_empty() || extent <= 0.0 {
        return 0.0;
    }
    (gaps.iter().sum::<f64>() / gaps.len() as f64 / 4.0).sqrt() / extent
}

/// Whether two readings of a drawing's items are the same: each line of one is in the other with
/// the same part and ends (to half a pixel), each circle too.
fn same_items(a: &[Item], b: &[Item]) -> bool {
    let same = |x: &Item, y: &Item| match (x, y) {
        (Item::Line(p), Item::Line(q)) => {
            p.part == q.part && (p.a - q.a).norm() < 0.5 && (p.b - q.b).norm() < 0.5
        }
        (Item::Circle(p), Item::Circle(q)) => p == q,
        _ => false,
    };
    a.len() == b.len()
        && a.iter().all(|x| b.iter().any(|y| same(x, y)))
        && b.iter().all(|y| a.iter().any(|x| same(x, y)))
}

/// The weighted mean of `poses` (root-relative, each with its weight), placed at `like`'s pelvis
/// with `like`'s bone lengths: each bone, parents first, along the mean's direction from its
/// parent joint.
pub fn blend(like: &JointPositions, poses: &[(JointPositions, f64)]) -> JointPositions {
    let total: f64 = poses.iter().map(|(_, w)| w).sum();
    if poses.is_empty() || total.is_nan() || total <= 0.0 {
        return *like;
    }
    let mut mean = [Vector3::zeros(); JOINT_COUNT];
    for (p, w) in poses {
        let r = p.root_relative();
        for (m, q) in mean.iter_mut().zip(r.0.iter()) {
            *m += q * (w / total);
        }
    }
    let mut out = *like;
    for j in Joint::ALL {
        let Some(parent) = j.parent() else { continue };
        let len = (like.get(j) - like.get(parent)).norm();
        let dir = (mean[j.index()] - mean[parent.index()])
            .try_normalize(1e-9)
            .unwrap_or_else(|| (like.get(j) - like.get(parent)) / len.max(1e-9));
        out.set(j, out.get(parent) + dir * len);
    }
    out
}

/// The part on the other side of the body (itself for torso and head).
pub fn mirror_part(p: Part) -> Part {
    match p {
        Part::UpperArmL => Part::UpperArmR,
        Part::UpperArmR => Part::UpperArmL,
        Part::ForearmL => Part::ForearmR,
        Part::ForearmR => Part::ForearmL,
        Part::ThighL => Part::ThighR,
        Part::ThighR => Part::ThighL,
        Part::ShinL => Part::ShinR,
        Part::ShinR => Part::ShinL,
        p => p,
    }
}

/// Whether `p` is a leg's part (`legs`) or an arm's.
fn in_pair(p: Part, legs: bool) -> bool {
    if legs {
        matches!(p, Part::ThighL | Part::ThighR | Part::ShinL | Part::ShinR)
    } else {
        matches!(
            p,
            Part::UpperArmL | Part::UpperArmR | Part::ForearmL | Part::ForearmR
        )
    }
}

/// The legs' labels (or the arms') swapped left for right, the other parts' kept.
fn swap_pair(items: &[Item], legs: bool) -> Vec<Item> {
    items
        .iter()
        .map(|it| match it {
            Item::Line(s) => Item::Line(LineSegment {
                part: s
                    .part
                    .map(|p| if in_pair(p, legs) { mirror_part(p) } else { p }),
                ..*s
            }),
            c => *c,
        })
        .collect()
}

/// A pose with its two legs (or arms) exchanged: each chain's knee and ankle (elbow and wrist)
/// take the other chain's, moved by the offset between the two hips (shoulders).
fn swapped_pair(j: &JointPositions, legs: bool) -> JointPositions {
    use Joint::*;
    let (rl, rr, chain) = if legs {
        (HipL, HipR, [(KneeL, KneeR), (AnkleL, AnkleR)])
    } else {
        (ShoulderL, ShoulderR, [(ElbowL, ElbowR), (WristL, WristR)])
    };
    let off = j.get(rl) - j.get(rr);
    let mut out = *j;
    for (l, r) in chain {
        out.set(l, j.get(r) + off);
        out.set(r, j.get(l) - off);
    }
    out
}

/// Labels swapped left for right.
fn swap_sides(items: &[Item]) -> Vec<Item> {
    items
        .iter()
        .map(|it| match it {
            Item::Line(s) => Item::Line(LineSegment {
                part: s.part.map(mirror_part),
                ..*s
            }),
            c => *c,
        })
        .collect()
}

/// The whole body turned about the pelvis so that its torso frame (spine and lateral axis) is
/// the torso's depth-reversed reading: both axes reflected in the plane through the pelvis
/// perpendicular to its viewing ray, M = I − 2ddᵀ, and the frame completed by their cross
/// product (a proper rotation). A flat, symmetric torso and its depth reversal draw alike under
/// orthographic projection (a torso turned by +θ from the camera and by −θ; leaning toward it and
/// away), with left and right where they were — the Necker cube's ambiguity.
pub fn necker_torso(j: &JointPositions) -> JointPositions {
    let p = j.get(Joint::Pelvis);
    let Some(d) = p.try_normalize(1e-9) else {
        return *j;
    };
    let Some(y) = (j.get(Joint::Neck) - p).try_normalize(1e-9) else {
        return *j;
    };
    let lat = (j.get(Joint::ShoulderL) - j.get(Joint::ShoulderR))
        + (j.get(Joint::HipL) - j.get(Joint::HipR));
    let Some(x) = (lat - y * lat.dot(&y)).try_normalize(1e-9) else {
        return *j;
    };
    let z = x.cross(&y);
    let m = |v: Vector3<f64>| v - d * (2.0 * v.dot(&d));
    let (x2, y2) = (m(x), m(y));
    let z2 = x2.cross(&y2);
    let from = Matrix3::from_columns(&[x, y, z]);
    let to = Matrix3::from_columns(&[x2, y2, z2]);
    about_pelvis(j, &(to * from.transpose()))
}

/// The pose turned by `angle` (radians, right-handed) about its spine, the line from its pelvis
/// to its neck: both stay where they are, and so does the drawn torso line.
pub fn turned_about_spine(j: &JointPositions, angle: f64) -> JointPositions {
    let spine = j.get(Joint::Neck) - j.get(Joint::Pelvis);
    rotated_about_pelvis(j, spine, angle)
}

/// The pose tilted by `angle` (radians, right-handed) about the axis through its pelvis across
/// both its spine and the pelvis's viewing ray (the camera at the origin): the neck swings toward
/// or away from the camera, its image staying on the drawn torso line's direction.
pub fn tilted_in_depth(j: &JointPositions, angle: f64) -> JointPositions {
    let p = j.get(Joint::Pelvis);
    rotated_about_pelvis(j, (j.get(Joint::Neck) - p).cross(&p), angle)
}

/// The pose rotated by `angle` (radians, right-handed) about `axis` through its pelvis; as it was
/// when the axis is degenerate.
fn rotated_about_pelvis(j: &JointPositions, axis: Vector3<f64>, angle: f64) -> JointPositions {
    match Unit::try_new(axis, 1e-9) {
        Some(axis) => about_pelvis(j, Rotation3::from_axis_angle(&axis, angle).matrix()),
        None => *j,
    }
}

/// The pose with `rot` applied about its pelvis.
fn about_pelvis(j: &JointPositions, rot: &Matrix3<f64>) -> JointPositions {
    let p = j.get(Joint::Pelvis);
    JointPositions(j.0.map(|q| p + rot * (q - p)))
}

/// A pose read in a levelled camera's space ([`Sketch::levelled`]) in the drawing camera's: `turn`
/// undone.
fn turned_back(j: &JointPositions, turn: &Rotation3<f64>) -> JointPositions {
    JointPositions(j.0.map(|q| turn.inverse_transform_vector(&q)))
}

/// The part a drawn line may run on into (a straight limb, or the head line going on from the
/// torso).
fn child_of(part: Part) -> Option<Part> {
    match part {
        Part::Torso => Some(Part::Head),
        Part::UpperArmL => Some(Part::ForearmL),
        Part::UpperArmR => Some(Part::ForearmR),
        Part::ThighL => Some(Part::ShinL),
        Part::ThighR => Some(Part::ShinR),
        _ => None,
    }
}

/// Joint limits, in the body's own frame: knees bent forwards, hanging arms bent backwards.
fn joint_limit_penalty(j: &JointPositions) -> f64 {
    let c = prior::canonical(j);
    let mut pen = 0.0;
    for (h, k, a) in [
        (Joint::HipL, Joint::KneeL, Joint::AnkleL),
        (Joint::HipR, Joint::KneeR, Joint::AnkleR),
    ] {
        let thigh = c.get(k) - c.get(h);
        let shin = c.get(a) - c.get(k);
        let s = thigh.cross(&shin).x / (thigh.norm() * shin.norm()).max(1e-9);
        if s < -0.15 {
            pen += 40.0 * (s + 0.15).powi(2);
        }
    }
    // An arm hanging down bends at the elbow toward the front, not backwards.
    for (sh, el, wr) in [
        (Joint::ShoulderL, Joint::ElbowL, Joint::WristL),
        (Joint::ShoulderR, Joint::ElbowR, Joint::WristR),
    ] {
        let upper = c.get(el) - c.get(sh);
        let fore = c.get(wr) - c.get(el);
        let norm = (upper.norm() * fore.norm()).max(1e-9);
        if upper.y < -0.6 * upper.norm() {
            let s = upper.cross(&fore).x / norm;
            if s > 0.2 {
                pen += 40.0 * (s - 0.2).powi(2);
            }
        }
    }
    pen
}

/// `k` ways of reading the four limb chains together that flip `min_parts` parts or more, chosen
/// from [`cheapest_combinations`] (in its order): the cheapest half of `k` of those that flip only
/// arms, then the cheapest of those that flip only legs up to `k`, then the cheapest of the rest.
/// The chains' flips are costed apart, by the library's chains and the joint limits; where it is
/// all but indifferent to which way one pair points (legs drawn nearly the same either way, every
/// reading of them within a few tenths of the others), the `k` cheapest overall would all be that
/// pair's, and the other pair's — both forearms toward the camera, say — would never be scored.
fn arm_and_leg_combinations(
    costs: &[[Option<f64>; 4]; 4],
    k: usize,
    min_parts: u32,
) -> Vec<[usize; 4]> {
    let all = cheapest_combinations(costs, usize::MAX, min_parts);
    let arms_only = |o: &[usize; 4]| o[2] == 0 && o[3] == 0;
    let legs_only = |o: &[usize; 4]| o[0] == 0 && o[1] == 0;
    let mut chosen: Vec<[usize; 4]> = all.iter().copied().filter(arms_only).take(k / 2).collect();
    let legs = k - chosen.len();
    chosen.extend(all.iter().copied().filter(legs_only).take(legs));
    for o in all {
        if chosen.len() >= k {
            break;
        }
        if !chosen.contains(&o) {
            chosen.push(o);
        }
    }
    chosen
}

/// The `k` cheapest ways of reading the four limb chains together that flip `min_parts` parts or
/// more, cheapest first: `costs[c][o]` is chain c's cost read with flips `o` (bit 0 its upper part,
/// bit 1 its lower; `None`: not to be had), and a combination costs the sum of its chains'.
fn cheapest_combinations(
    costs: &[[Option<f64>; 4]; 4],
    k: usize,
    min_parts: u32,
) -> Vec<[usize; 4]> {
    let mut combos: Vec<(f64, [usize; 4])> = (0..256usize)
        .map(|code| std::array::from_fn(|c| (code >> (2 * c)) & 3))
        .filter(|o: &[usize; 4]| o.iter().map(|x| x.count_ones()).sum::<u32>() >= min_parts)
        .filter_map(|o| {
            let total: f64 = (0..4).map(|c| costs[c][o[c]]).sum::<Option<f64>>()?;
            total.is_finite().then_some((total, o))
        })
        .collect();
    combos.sort_by(|a, b| a.0.total_cmp(&b.0));
    combos.into_iter().take(k).map(|(_, o)| o).collect()
}

/// The returned readings (best first, the rest by cost) without those that read alike: a reading
/// within `within` (metres, PA-MPJPE: joints apart once the two are aligned by a similarity) of a
/// cheaper one kept, and facing the same way as the best, goes; while fewer than three readings
/// (or all there are) remain, the cheapest that went come back. Two such readings are one
/// reading to an animator choosing among three; a reading facing the other way is the doubt the
/// drawing cannot settle and always stays.
fn alike_out<T>(
    kept: Vec<T>,
    within: f64,
    joints: impl Fn(&T) -> &JointPositions,
    cost: impl Fn(&T) -> f64,
) -> Vec<T> {
    let wanted = kept.len().min(3);
    let mut out: Vec<T> = Vec::with_capacity(kept.len());
    let mut gone: Vec<T> = Vec::new();
    for r in kept {
        let alike = out
            .first()
            .is_some_and(|b| crate::facing::faces_alike(joints(b), joints(&r)))
            && out
                .iter()
                .any(|o| crate::metrics::pa_mpjpe(joints(o), joints(&r)) <= within);
        if alike {
            gone.push(r);
        } else {
            out.push(r);
        }
    }
    if out.len() < wanted {
        let need = wanted - out.len();
        out.extend(gone.into_iter().take(need));
        out[1..].sort_by(|a, b| cost(a).total_cmp(&cost(b)));
    }
    out
}

/// The mirror alternative is offered as the best reading's mirror whenever it is not the same
/// reading: a figure seen from the side is nearly its own mirror, yet which leg is nearer still
/// differs ([`MIRROR_DISTINCT`]).
fn offered_as_mirror(best: &JointPositions, r: &JointPositions) -> bool {
    distinct_readings(best, r)
        || best.root_relative().mean_distance(&r.root_relative()) > MIRROR_DISTINCT
}

/// Whether reading `r` lies nearer the mirror of `best` (seen from the other side, left and
/// right swapped) than `best` itself, root-relative mean joint distance: a reading of the other
/// facing, not another of the best's own.
fn toward_mirror_of(best: &JointPositions, r: &JointPositions) -> bool {
    let j = r.root_relative();
    j.mean_distance(&crate::facing::mirrored(best).root_relative())
        < j.mean_distance(&best.root_relative())
}

/// Two readings differ when their joints are far apart on average, or when some limb points
/// toward the camera in one and away in the other and their joints are more than 1.2 cm apart on
/// average (`DISTINCT_MIN`).
pub fn distinct_readings(a: &JointPositions, b: &JointPositions) -> bool {
    let ra = a.root_relative();
    let rb = b.root_relative();
    let md = ra.mean_distance(&rb);
    if md > 0.12 {
        return true;
    }
    if md <= DISTINCT_MIN {
        return false;
    }
    LIMBS.iter().any(|&limb| {
        let sa = side(a, limb, DISTINCT_DEPTH);
        let sb = side(b, limb, DISTINCT_DEPTH);
        sa != 0 && sb != 0 && sa != sb
    })
}

/// The RMS image distance (px) of a reading's matched joints from their drawn places (∞ with none
/// matched), with the sum of squares and the count it is of.
fn reprojection_px(cam: &Camera, r: &Reading) -> (f64, f64, usize) {
    let mut sq = 0.0;
    let mut n = 0usize;
    for part in Part::ALL {
        let Some(obs) = r.matched[part_index(part)] else {
            continue;
        };
        let (prox, distal) = part.joints();
        let d = (cam.project(&r.joints.get(distal)) - obs.dist).norm();
        sq += d * d;
        n += 1;
        if obs.prox_observed {
            let d = (cam.project(&r.joints.get(prox)) - obs.prox).norm();
            sq += d * d;
            n += 1;
        }
    }
    let rms = if n > 0 {
        (sq / n as f64).sqrt()
    } else {
        f64::INFINITY
    };
    (rms, sq, n)
}

/// +1 when the limb's distal end is nearer the camera than its proximal end, −1 when farther, 0
/// when the limb is nearly parallel to the image plane (within a fifth of its length in depth).
pub fn near_far(j: &JointPositions, limb: Part) -> i8 {
    side(j, limb, 0.2)
}

/// [`near_far`] with the limb counted as parallel to the image plane only within `share` of its
/// length in depth.
fn side(j: &JointPositions, limb: Part, share: f64) -> i8 {
    let (p, d) = limb.joints();
    let v = j.get(d) - j.get(p);
    let len = v.norm();
    if len < 1e-9 || v.z.abs() < share * len {
        return 0;
    }
    if v.z > 0.0 {
        1
    } else {
        -1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::synthetic::flat_body;

    fn placed(p: &JointPositions, yaw: f64) -> JointPositions {
        let t = Vector3::new(0.0, 0.0, -5.0);
        JointPositions(prior::turned(p, yaw).0.map(|x| x + t))
    }

    #[test]
    fn the_cheapest_combinations_of_chain_readings_flip_as_many_parts_as_asked_cheapest_first() {
        // Known answer, by hand: each chain's reading as it is costs 0; flipping the left arm's
        // forearm (o = 2) costs 1, both its parts (3) 2.5; the right leg's thigh (1) 0.5, its
        // shin (2) 4; everything else 10, and the right arm's upper-arm flip cannot be had.
        let mut costs = [[Some(10.0); 4]; 4];
        for c in &mut costs {
            c[0] = Some(0.0);
        }
        costs[0][2] = Some(1.0);
        costs[0][3] = Some(2.5);
        costs[3][1] = Some(0.5);
        costs[3][2] = Some(4.0);
        costs[1][1] = None;
        let got = cheapest_combinations(&costs, 4, 2);
        // Two parts or more: the forearm with the thigh (1.5), both arm parts (2.5), both arm
        // parts with the thigh (3.0; three parts), the forearm with the shin (5.0). A single
        // flip (the thigh alone, 0.5) is not among them.
        assert_eq!(
            got,
            vec![[2, 0, 0, 1], [3, 0, 0, 0], [3, 0, 0, 1], [2, 0, 0, 2]]
        );
        // Asked for all, every combination of two or more flips is there but those with the
        // right arm's upper part alone flipped (o = 1 for chain 1), cheapest first.
        let all = cheapest_combinations(&costs, 1000, 2);
        let expect = (0..256usize)
            .filter(|code| {
                let o: [usize; 4] = std::array::from_fn(|c| (code >> (2 * c)) & 3);
                o.iter().map(|x| x.count_ones()).sum::<u32>() >= 2 && o[1] != 1
            })
            .count();
        assert_eq!(all.len(), expect);
        assert!(all.iter().all(|o| o[1] != 1));
        let total = |o: &[usize; 4]| (0..4).map(|c| costs[c][o[c]].unwrap()).sum::<f64>();
        assert!(all.windows(2).all(|w| total(&w[0]) <= total(&w[1])));
        // One part or more: the thigh alone (0.5), the forearm alone (1.0), then both (1.5).
        assert_eq!(
            cheapest_combinations(&costs, 3, 1),
            vec![[0, 0, 0, 1], [2, 0, 0, 0], [2, 0, 0, 1]]
        );
    }

    #[test]
    fn the_flips_scored_are_the_cheapest_of_the_arms_and_of_the_legs_apart() {
        // Known answer, by hand: every leg reading costs within 0.3 of the legs as they are
        // (0.1 a part flipped, 0.05 both), the left forearm flipped 1.0, the right 1.2, either
        // upper arm 5. The 4 cheapest overall flip only legs; chosen apart, they are the two
        // cheapest arm flips (a forearm alone, 1.0 and 1.2) and the two cheapest leg flips.
        let mut costs = [[Some(0.0), Some(5.0), Some(1.0), Some(6.0)]; 4];
        costs[1][2] = Some(1.2);
        costs[2] = [Some(0.0), Some(0.1), Some(0.1), Some(0.05)];
        costs[3] = [Some(0.0), Some(0.1), Some(0.1), Some(0.05)];
        let cheapest = cheapest_combinations(&costs, 4, 1);
        assert!(
            cheapest.iter().all(|o| o[0] == 0 && o[1] == 0),
            "{cheapest:?}"
        );
        assert_eq!(
            arm_and_leg_combinations(&costs, 4, 1),
            vec![[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 3]]
        );
        // Both forearms together (2.2) come in once half of 6 is the arms'.
        assert_eq!(arm_and_leg_combinations(&costs, 6, 1)[2], [2, 2, 0, 0]);
        // With no arm drawn (no arm flip to be had), all k are the legs', cheapest first, as
        // the cheapest overall; with fewer arm and leg flips than asked, the rest fill in (here
        // none: every combination is the legs' alone).
        for c in &mut costs[..2] {
            *c = [Some(0.0), None, None, None];
        }
        assert_eq!(
            arm_and_leg_combinations(&costs, 4, 1),
            cheapest_combinations(&costs, 4, 1)
        );
        assert_eq!(arm_and_leg_combinations(&costs, 100, 1).len(), 15);
        // Fewer leg readings than half: after the arms' half and the one leg flip, the rest
        // fill in cheapest first (the arms' others and those flipping both).
        let mut costs = [[Some(0.0), Some(5.0), Some(1.0), Some(6.0)]; 4];
        costs[2] = [Some(0.0), Some(0.1), None, None];
        costs[3] = [Some(0.0), None, None, None];
        let got = arm_and_leg_combinations(&costs, 18, 1);
        let legs_only = got.iter().filter(|o| o[0] == 0 && o[1] == 0).count();
        assert_eq!((got.len(), legs_only), (18, 1));
        assert_eq!(
            &got[..9],
            &cheapest_combinations(&costs, 100, 1)
                .into_iter()
                .filter(|o| o[2] == 0 && o[3] == 0)
                .take(9)
                .collect::<Vec<_>>()[..]
        );
        assert_eq!(got[9], [0, 0, 1, 0]);
    }

    #[test]
    fn two_readings_are_the_same_only_with_the_same_parts_on_the_same_lines() {
        let line = |ax: f64, bx: f64, part: Part| {
            Item::Line(LineSegment {
                a: Vector2::new(ax, 0.0),
                b: Vector2::new(bx, 10.0),
                part: Some(part),
            })
        };
        let a = [line(0.0, 5.0, Part::Torso), line(5.0, 9.0, Part::Head)];
        // The same lines in another order, one a fifth of a pixel off.
        let b = [line(5.2, 9.0, Part::Head), line(0.0, 5.0, Part::Torso)];
        assert!(same_items(&a, &b));
        // A line named as another part; a line moved by two pixels; a line fewer.
        assert!(!same_items(
            &a,
            &[line(0.0, 5.0, Part::Torso), line(5.0, 9.0, Part::UpperArmL)]
        ));
        assert!(!same_items(
            &a,
            &[line(0.0, 5.0, Part::Torso), line(7.0, 9.0, Part::Head)]
        ));
        assert!(!same_items(&a, &a[..1]));
        // The same count, one line twice: not the same.
        assert!(!same_items(&a, &[a[0], a[0]]));
    }

    /// The flat body facing the camera, hanging its arms, and a turn of its left forearm by `a`
    /// toward the camera (away for a < 0) about the elbow.
    fn forearm_turned() -> (JointPositions, impl Fn(f64) -> JointPositions) {
        let body = placed(&flat_body(), 0.0);
        let turned = move |a: f64| {
            let elbow = body.get(Joint::ElbowL);
            let mut j = body;
            j.set(
                Joint::WristL,
                elbow + Vector3::new(0.0, -a.cos(), a.sin()) * forearm(&body),
            );
            j
        };
        (body, turned)
    }

    /// The left forearm's length.
    fn forearm(j: &JointPositions) -> f64 {
        (j.get(Joint::WristL) - j.get(Joint::ElbowL)).norm()
    }

    #[test]
    fn readings_scaled_about_the_camera_draw_alike_at_their_new_size() {
        // Known answer: every joint of a reading and of its alternative, scaled by 0.6 about the
        // camera's centre, projects where it did, and the bones are 0.6 times as long.
        let body = placed(&flat_body(), 0.3);
        let other = flip_limb(&turned_forearm(&body, 0.5), Part::ForearmL);
        let e = Estimate {
            joints: body,
            alternatives: vec![Alternative {
                joints: other,
                score: 0.2,
                reprojection_error_px: 2.5,
                inferred: vec![Part::Head],
            }],
            reprojection_error_px: 1.5,
            inferred: vec![Part::Head],
            low_confidence: false,
            score: 0.8,
            body: None,
        };
        let small = e.scaled(0.6);
        let cam = Camera::new(1280.0, 720.0, 40.0);
        for (a, b) in [
            (&body, &small.joints),
            (&other, &small.alternatives[0].joints),
        ] {
            for k in 0..JOINT_COUNT {
                assert!((cam.project(&a.0[k]) - cam.project(&b.0[k])).norm() < 1e-9);
            }
            assert!((prior::bone_sum(b) - 0.6 * prior::bone_sum(a)).abs() < 1e-9);
            // Resized back, it is the reading as it was.
            let back = resized(b, prior::bone_sum(a));
            assert!((0..JOINT_COUNT).all(|k| (back.0[k] - a.0[k]).norm() < 1e-9));
        }
        assert_eq!(small.alternatives[0].score, 0.2);
        assert_eq!(small.alternatives[0].reprojection_error_px, 2.5);
        assert_eq!(small.best().joints, small.joints);
        assert_eq!(
            (small.best().score, small.best().inferred),
            (0.8, vec![Part::Head])
        );
        assert_eq!((small.score, small.reprojection_error_px), (0.8, 1.5));
        assert_eq!(small.inferred, vec![Part::Head]);
    }

    #[test]
    fn readings_read_again_at_another_size_share_one_scale() {
        // Known answer: a drawing's readings scaled by 0.8 about the camera's centre are the
        // same readings at 0.8 the size; one joint a millimetre off, or another reading in a
        // reading's place, is not. The readings before may run on (a pick read again, kept last).
        let body = placed(&flat_body(), 0.3);
        let other = flip_limb(&turned_forearm(&body, 0.5), Part::ForearmL);
        let scaled = |j: &JointPositions, s: f64| JointPositions(j.0.map(|p| p * s));
        let before = [body, other, turned_forearm(&body, 0.9)];
        let now = [scaled(&body, 0.8), scaled(&other, 0.8)];
        let s = common_scale(&before, &now).expect("one scale");
        assert!((s - 0.8).abs() < 1e-12, "{s}");
        assert_eq!(common_scale(&before, &before), Some(1.0));
        let mut off = now;
        off[1].0[5].x += 1e-3;
        assert_eq!(common_scale(&before, &off), None);
        assert_eq!(common_scale(&before, &[now[1], now[0]]), None);
        assert_eq!(common_scale(&before[..1], &now), None);
        assert_eq!(common_scale(&before, &[]), None);
    }

    /// `body` with its left forearm turned `a` rad toward the camera from hanging straight down.
    fn turned_forearm(body: &JointPositions, a: f64) -> JointPositions {
        let elbow = body.get(Joint::ElbowL);
        let mut j = *body;
        j.set(
            Joint::WristL,
            elbow + Vector3::new(0.0, -a.cos(), a.sin()) * forearm(body),
        );
        j
    }

    #[test]
    fn the_reading_that_stands_for_one_picked_is_the_nearest_with_its_limbs_flipped_as_picked() {
        // Known answer: readings of one drawing with the left forearm turned 0.4 rad toward the
        // camera, and 0.4 away; picked, the second with its left forearm and right shin flipped
        // and its head 2 cm to the side (read again through another camera, say). The second
        // reading stands for it, with the same two parts flipped: only the head is off. The
        // first, its forearm already toward the camera, misses the flipped wrist by the
        // perspective (the two ends of a ray are not mirror images), so it comes second.
        let (_, turned) = forearm_turned();
        let (toward, away) = (turned(0.4), turned(-0.4));
        let as_picked = flip_limb(&flip_limb(&away, Part::ForearmL), Part::ShinR);
        let mut picked = as_picked;
        picked.set(
            Joint::Head,
            picked.get(Joint::Head) + Vector3::new(0.02, 0.0, 0.0),
        );
        let exact =
            |j: &JointPositions| (0..JOINT_COUNT).all(|k| (j.0[k] - as_picked.0[k]).norm() < 1e-9);
        let (i, joints) = nearest_reading(&picked, &[toward, away]).expect("a reading");
        assert_eq!(i, 1);
        assert!(exact(&joints), "{joints:?}");
        // A third reading with the right thigh the other way: it too is flipped back as picked.
        let third = flip_limb(&away, Part::ThighR);
        let (i, joints) = nearest_reading(&picked, &[toward, third]).expect("a reading");
        assert_eq!(i, 1);
        assert!(exact(&joints), "{joints:?}");
        // A pose picked as read is its own reading; of two alike, the better ranked.
        assert_eq!(nearest_reading(&away, &[toward, away]), Some((1, away)));
        assert_eq!(nearest_reading(&away, &[away, away]).map(|r| r.0), Some(0));
        // Read again at 0.7 times the height (every reading scaled about the camera's centre):
        // the picked reading at that size, flipped as picked, exactly.
        let small = |j: &JointPositions| JointPositions(j.0.map(|q| q * 0.7));
        let (i, joints) =
            nearest_reading(&as_picked, &[small(&toward), small(&away)]).expect("a reading");
        assert_eq!(i, 1);
        assert!((0..JOINT_COUNT).all(|k| (joints.0[k] - small(&as_picked).0[k]).norm() < 1e-9));
        assert!(nearest_reading(&away, &[]).is_none());
    }

    #[test]
    fn a_limb_flipped_in_depth_is_another_reading_only_when_it_moves_the_joints_enough() {
        // Known answer: the left forearm turned by a toward the camera, and by a away. Flipping
        // it moves only the wrist, by 2 sin a times the forearm's length, so the joints move
        // that over 15 on average: another reading once that passes 1.2 cm (and the forearm
        // points 3° or more out of the image), the same one shown twice below it.
        let (body, turned) = forearm_turned();
        let len = forearm(&body);
        let mean_moved = |a: f64| 2.0 * a.sin() * len / JOINT_COUNT as f64;
        // Just past the limit and just short of it, by the angle that moves the joints so.
        let at = |d: f64| (d * JOINT_COUNT as f64 / (2.0 * len)).asin();
        let (past, short) = (at(DISTINCT_MIN * 1.05), at(DISTINCT_MIN * 0.95));
        assert!(mean_moved(past) > DISTINCT_MIN && mean_moved(short) < DISTINCT_MIN);
        assert!(past.sin() > DISTINCT_DEPTH && short.sin() > DISTINCT_DEPTH);
        assert!(distinct_readings(&turned(past), &turned(-past)));
        assert!(!distinct_readings(&turned(short), &turned(-short)));
        // A reading is never another reading of itself; 12 cm apart on average (the head moved
        // 1.9 m), two always are, whichever way their limbs point.
        assert!(!distinct_readings(&body, &body));
        let mut moved = body;
        moved.set(
            Joint::Head,
            body.get(Joint::Head) + Vector3::new(1.9, 0.0, 0.0),
        );
        assert!(distinct_readings(&body, &moved));
    }

    #[test]
    fn blending_a_limb_read_toward_and_away_from_the_camera_gives_their_mean_direction() {
        // Known answer: the left forearm turned 0.5 rad toward the camera in one reading and
        // 0.5 rad away in the other, weighted alike: the mean direction is straight down, at the
        // forearm's length; the rest of the body is where both readings put it.
        let (body, turned) = forearm_turned();
        let (elbow, len) = (body.get(Joint::ElbowL), forearm(&body));
        let (toward, away) = (turned(0.5), turned(-0.5));
        let mean = blend(&toward, &[(toward, 1.0), (away, 1.0)]);
        let want = elbow + Vector3::new(0.0, -len, 0.0);
        assert!(
            (mean.get(Joint::WristL) - want).norm() < 1e-9,
            "{:?}",
            mean.get(Joint::WristL)
        );
        for k in Joint::ALL.into_iter().filter(|&k| k != Joint::WristL) {
            assert!((mean.get(k) - body.get(k)).norm() < 1e-9, "{k:?}");
        }
        // Weighted 3 : 1, the direction is the weighted mean's: atan(0.5 sin 0.5 / cos 0.5).
        let mean = blend(&toward, &[(toward, 3.0), (away, 1.0)]);
        let v = mean.get(Joint::WristL) - elbow;
        assert!((v.norm() - len).abs() < 1e-9);
        let want = (0.5 * 0.5f64.sin()).atan2(0.5f64.cos());
        assert!((v.z.atan2(-v.y) - want).abs() < 1e-9, "{}", v.z.atan2(-v.y));
        // Each bone keeps the first pose's length, whatever the others' lengths and places.
        let mut stretched = away;
        for k in Joint::ALL {
            stretched.set(k, stretched.get(k) * 1.3 + Vector3::new(2.0, 0.0, 0.0));
        }
        let mean = blend(&toward, &[(toward, 1.0), (stretched, 2.0)]);
        for k in Joint::ALL {
            let Some(p) = k.parent() else { continue };
            let want = (toward.get(k) - toward.get(p)).norm();
            assert!(
                ((mean.get(k) - mean.get(p)).norm() - want).abs() < 1e-9,
                "{k:?}"
            );
        }
        assert!((mean.get(Joint::Pelvis) - toward.get(Joint::Pelvis)).norm() < 1e-12);
        // Nothing to blend, or no weight: the pose itself.
        assert!(blend(&toward, &[]).mean_distance(&toward) < 1e-12);
        assert!(blend(&toward, &[(away, 0.0)]).mean_distance(&toward) < 1e-12);
    }

    #[test]
    fn exchanging_a_pair_moves_each_limb_onto_the_other_side_and_undoes_itself() {
        use Joint::*;
        // A figure with its left leg stepping forward and its right arm raised.
        let mut body = flat_body();
        body.set(KneeL, Vector3::new(0.12, -0.4, 0.2));
        body.set(AnkleL, Vector3::new(0.12, -0.8, 0.1));
        body.set(ElbowR, Vector3::new(-0.3, 0.7, 0.0));
        body.set(WristR, Vector3::new(-0.3, 0.95, 0.1));
        let legs = swapped_pair(&body, true);
        // The left leg now hangs from the left hip as the right one hung from the right: hips
        // 0.2 m apart along x.
        let off = Vector3::new(0.2, 0.0, 0.0);
        for (l, r) in [(KneeL, KneeR), (AnkleL, AnkleR)] {
            assert!((legs.get(l) - (body.get(r) + off)).norm() < 1e-12, "{l:?}");
            assert!((legs.get(r) - (body.get(l) - off)).norm() < 1e-12, "{r:?}");
        }
        // Everything else stays, the bones keep their lengths, and twice is the identity.
        for j in [
            Pelvis, Neck, Head, HipL, HipR, ElbowR, WristR, ElbowL, WristL,
        ] {
            assert!((legs.get(j) - body.get(j)).norm() < 1e-12, "{j:?}");
        }
        let len = |p: &JointPositions, a: Joint, b: Joint| (p.get(a) - p.get(b)).norm();
        assert!((len(&legs, KneeL, HipL) - len(&body, KneeR, HipR)).abs() < 1e-12);
        assert!((len(&legs, AnkleL, KneeL) - len(&body, AnkleR, KneeR)).abs() < 1e-12);
        assert!(swapped_pair(&legs, true).mean_distance(&body) < 1e-12);
        // The arms: the raised arm is now the left one, from the left shoulder.
        let arms = swapped_pair(&body, false);
        let off = body.get(ShoulderL) - body.get(ShoulderR);
        assert!((arms.get(WristL) - (body.get(WristR) + off)).norm() < 1e-12);
        assert!((arms.get(KneeL) - body.get(KneeL)).norm() < 1e-12);
        // The labels: only the pair's own lines change sides.
        let line = |p: Part| {
            Item::Line(LineSegment {
                a: Vector2::new(0.0, 0.0),
                b: Vector2::new(1.0, 0.0),
                part: Some(p),
            })
        };
        let items: Vec<Item> = Part::ALL.into_iter().map(line).collect();
        let parts = |items: &[Item]| -> Vec<Option<Part>> {
            items
                .iter()
                .map(|it| match it {
                    Item::Line(s) => s.part,
                    Item::Circle(_) => None,
                })
                .collect()
        };
        let want = |legs: bool| -> Vec<Option<Part>> {
            Part::ALL
                .into_iter()
                .map(|p| {
                    let leg = matches!(p, Part::ThighL | Part::ThighR | Part::ShinL | Part::ShinR);
                    let arm = !leg && p != Part::Torso && p != Part::Head;
                    Some(if (legs && leg) || (!legs && arm) {
                        mirror_part(p)
                    } else {
                        p
                    })
                })
                .collect()
        };
        assert_eq!(parts(&swap_pair(&items, true)), want(true));
        assert_eq!(parts(&swap_pair(&items, false)), want(false));
        assert_ne!(want(true), want(false));
    }

    #[test]
    fn a_reading_within_two_centimetres_of_a_cheaper_one_goes_while_three_remain() {
        // Known answer, by construction: the best reading (cost 0); a copy of it with the left
        // forearm turned 10° (its wrist moves 4 cm: about 1 cm PA over the 15 joints; cost 1);
        // the best turned and moved (PA 0, cost 2: the same reading elsewhere); the left forearm
        // turned 90° (cost 3) and the right one (cost 4), each several cm PA from the others; and
        // the best reading's mirror, which faces the other way (cost 5) and stays whatever its
        // distance.
        let body = placed(&flat_body(), 0.3);
        let forearm = |p: &JointPositions, wrist: Joint, angle: f64| {
            let elbow = wrist.parent().expect("a wrist hangs from its elbow");
            let r = Rotation3::from_axis_angle(&Vector3::x_axis(), angle);
            let mut out = *p;
            out.set(wrist, p.get(elbow) + r * (p.get(wrist) - p.get(elbow)));
            out
        };
        let nudged = forearm(&body, Joint::WristL, 0.17);
        assert!(crate::metrics::pa_mpjpe(&body, &nudged) < 0.02);
        let elsewhere = JointPositions(
            placed(&flat_body(), 0.8)
                .0
                .map(|x| x * 1.05 + Vector3::new(0.3, 0.0, 0.0)),
        );
        let left = forearm(&body, Joint::WristL, 1.57);
        let right = forearm(&body, Joint::WristR, 1.57);
        let mirror = crate::facing::mirrored(&body);
        let readings = vec![
            (body, 0.0),
            (nudged, 1.0),
            (elsewhere, 2.0),
            (left, 3.0),
            (right, 4.0),
            (mirror, 5.0),
        ];
        let kept = |rs: &[(JointPositions, f64)], within: f64| -> Vec<f64> {
            alike_out(rs.to_vec(), within, |r| &r.0, |r| r.1)
                .iter()
                .map(|r| r.1)
                .collect()
        };
        assert_eq!(kept(&readings, 0.02), vec![0.0, 3.0, 4.0, 5.0]);
        // Nothing reads alike at 0: all stay, in order.
        assert_eq!(kept(&readings, 0.0), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        // With only the alike ones beside the best, the cheapest of them come back to make three.
        assert_eq!(kept(&readings[..3], 0.02), vec![0.0, 1.0, 2.0]);
        assert_eq!(kept(&readings[..4], 0.02), vec![0.0, 1.0, 3.0]);
        // The mirror stays beside one alike reading and takes its place among the first three.
        let mut two = readings[..2].to_vec();
        two.push(readings[5]);
        assert_eq!(kept(&two, 0.02), vec![0.0, 1.0, 5.0]);
        let mut four = readings[..3].to_vec();
        four.push(readings[5]);
        assert_eq!(kept(&four, 0.02), vec![0.0, 1.0, 5.0]);
    }

    #[test]
    fn a_pose_turned_about_its_spine_keeps_its_spine_and_shape_and_turns_by_the_angle() {
        // An upright figure's spine is vertical: turned about it, it is the figure turned about
        // the vertical through its pelvis.
        let body = flat_body();
        let out = turned_about_spine(&placed(&body, 0.3), 0.2);
        assert!(out.mean_distance(&placed(&body, 0.5)) < 1e-9);
        // Leaning, its pelvis and neck stay, every joint keeps its distance from both, the
        // shoulder line turns by the angle about the spine, and the opposite turn undoes it.
        let lean = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.5);
        let leaning = JointPositions(placed(&body, 0.3).0.map(|x| lean * x));
        let out = turned_about_spine(&leaning, 0.2);
        for k in [Joint::Pelvis, Joint::Neck] {
            assert!((out.get(k) - leaning.get(k)).norm() < 1e-9, "{k:?}");
        }
        for j in Joint::ALL {
            for k in [Joint::Pelvis, Joint::Neck] {
                let (a, b) = (
                    (out.get(j) - out.get(k)).norm(),
                    (leaning.get(j) - leaning.get(k)).norm(),
                );
                assert!((a - b).abs() < 1e-9, "{j:?} from {k:?}: {a} vs {b}");
            }
        }
        let spine = (leaning.get(Joint::Neck) - leaning.get(Joint::Pelvis)).normalize();
        let across = |p: &JointPositions| {
            let v = p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR);
            (v - spine * v.dot(&spine)).normalize()
        };
        let angle = across(&leaning).dot(&across(&out)).clamp(-1.0, 1.0).acos();
        assert!((angle - 0.2).abs() < 1e-9, "{angle}");
        assert!(turned_about_spine(&out, -0.2).mean_distance(&leaning) < 1e-9);
    }

    #[test]
    fn a_pose_tilted_in_depth_keeps_its_pelvis_and_shape_and_its_neck_on_the_drawn_torso_line() {
        let cam = Camera::new(800.0, 600.0, 40.0);
        let lean = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.4);
        let body = JointPositions(placed(&flat_body(), 0.3).0.map(|x| lean * x));
        let body = JointPositions(body.0.map(|x| x + Vector3::new(0.6, -0.2, 0.0)));
        let out = tilted_in_depth(&body, 0.3);
        assert!((out.get(Joint::Pelvis) - body.get(Joint::Pelvis)).norm() < 1e-12);
        for a in Joint::ALL {
            for b in Joint::ALL {
                let (x, y) = (
                    (out.get(a) - out.get(b)).norm(),
                    (body.get(a) - body.get(b)).norm(),
                );
                assert!((x - y).abs() < 1e-9, "{a:?}–{b:?}: {x} vs {y}");
            }
        }
        // The spine turns by the angle, and the neck's image moves along the torso's drawn line.
        let spine = |p: &JointPositions| (p.get(Joint::Neck) - p.get(Joint::Pelvis)).normalize();
        let angle = spine(&body).dot(&spine(&out)).clamp(-1.0, 1.0).acos();
        assert!((angle - 0.3).abs() < 1e-9, "{angle}");
        let pelvis = cam.project(&body.get(Joint::Pelvis));
        let along = |p: &JointPositions| (cam.project(&p.get(Joint::Neck)) - pelvis).normalize();
        assert!(along(&body).perp(&along(&out)).abs() < 1e-9);
        assert!(along(&body).dot(&along(&out)) > 0.0);
        // The neck moves in depth, and the opposite tilt undoes it.
        assert!((out.get(Joint::Neck).z - body.get(Joint::Neck).z).abs() > 0.05);
        assert!(tilted_in_depth(&out, -0.3).mean_distance(&body) < 1e-9);
    }

    #[test]
    fn the_depth_reversed_torso_of_a_turned_figure_is_the_figure_turned_the_other_way() {
        // On the optical axis, a flat figure turned by +0.4 rad reverses to the one turned by
        // −0.4 rad: the same image under orthographic projection, the left shoulder now farther.
        let body = flat_body();
        let out = necker_torso(&placed(&body, 0.4));
        let want = placed(&body, -0.4);
        for k in Joint::ALL {
            assert!(
                (out.get(k) - want.get(k)).norm() < 1e-9,
                "{k:?}: {:?} vs {:?}",
                out.get(k),
                want.get(k)
            );
        }
        // Twice is the identity, and a figure square to its ray is its own reversal.
        let back = necker_torso(&out);
        assert!(back.mean_distance(&placed(&body, 0.4)) < 1e-9);
        assert!(necker_torso(&placed(&body, 0.0)).mean_distance(&placed(&body, 0.0)) < 1e-9);
    }
}
