//! Timelines: when and how fast each character moves on each panel, and the motion of a whole
//! storyboard.
//!
//! The storyboard's panels follow one another, each lasting its `duration` in frames at the
//! storyboard's fps, so panel p covers global frames `[P_p, P_p + duration_p)` with
//! `P_p = Σ_{q<p} duration_q`. On a panel, each character has a track: the key poses drawn for it
//! (usually one, from pose estimation) and optionally a timeline clip, a bar `[start, end]` in panel
//! frames (default: the whole panel).
//!
//! Placement (ARCHITECTURE.md, "Timelines set each motion's start, end and speed; a longer bar is a
//! slower motion"):
//! - the character holds its previous pose until its bar starts, then moves, and reaches the
//!   panel's last key pose at the bar's end;
//! - with several keys on one panel, their `frame` numbers are action time (as performed, at the
//!   storyboard's fps); the bar maps the first key to `start` and the last to `end`, so the
//!   motion's speed is (last − first) / (end − start): stretching the bar slows it down (the move
//!   from the previous pose into the first key then runs from the previous key up to `start`);
//! - with a single key, the motion from the previous pose into it takes the whole bar (speed 1);
//! - before a character's first key it stands in that pose; after its last key it holds it.
//!
//! Each character's keys, so placed on the global timeline, are filled by
//! [`crate::inbetween::generate`]; a bar may carry a variation (seed and amount of a named
//! [`VariationModel`]), added over the bar with the keys kept exact
//! ([`crate::variation::apply_deviation`]). Characters are independent, so one can answer another
//! at the right moment by placing its bar later.

use crate::body::JointPositions;
use crate::inbetween::{
    generate, GapReport, InbetweenError, Key, Keys, Motion, MotionIndex, Request, Settings,
    MAX_FRAMES,
};
use crate::variation::{apply_deviation, VariationError, VariationModel, VariationSpec};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A storyboard's panels with their tracks, as the server stores them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Storyboard {
    pub fps: f64,
    pub panels: Vec<Panel>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Panel {
    pub id: String,
    /// Length in frames.
    pub duration: u32,
    #[serde(default)]
    pub tracks: Vec<Track>,
}

/// One character on one panel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub character: String,
    pub keys: Vec<TrackKey>,
    #[serde(default)]
    pub clip: Option<TimelineClip>,
}

/// A key pose of a track; `frame` is action time (only differences between keys matter).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackKey {
    #[serde(default)]
    pub frame: u32,
    pub joints: JointPositions,
}

/// A bar on a panel's timeline: frames `start..=end` of the panel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimelineClip {
    pub start: u32,
    pub end: u32,
    #[serde(default)]
    pub variation: Option<ClipVariation>,
}

/// Variation on a bar: which model (by name) and the seed and amount.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClipVariation {
    pub model: String,
    pub seed: u64,
    pub amount: f64,
}

/// Where one track landed on the global timeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub panel: String,
    /// Global frames of the bar.
    pub start: u64,
    pub end: u64,
    /// Action frames per storyboard frame (1 = as performed; below 1 = slower).
    pub speed: f64,
}

/// One character's motion over the whole storyboard (frame 0 to the last panel's end).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharacterMotion {
    pub character: String,
    pub motion: Motion,
    pub placements: Vec<Placement>,
}

/// Every character's motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoryboardMotion {
    pub fps: f64,
    pub frames: u64,
    pub characters: Vec<CharacterMotion>,
}

/// What was wrong with a storyboard.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimelineError {
    #[error("fps must be a number from 1 to 240, got {0}")]
    Fps(f64),
    #[error("panel `{0}`: duration must be at least one frame")]
    EmptyPanel(String),
    #[error("the storyboard lasts {0} frames, more than the {MAX_FRAMES} allowed")]
    TooLong(u64),
    #[error("panel `{panel}`, character `{character}`: the bar {start}..{end} must satisfy start < end < {duration}")]
    Bar {
        panel: String,
        character: String,
        start: u32,
        end: u32,
        duration: u32,
    },
    #[error("panel `{panel}`, character `{character}`: key frames must increase (key {index})")]
    KeyOrder {
        panel: String,
        character: String,
        index: usize,
    },
    #[error("panel `{panel}`, character `{character}`: no variation model called `{model}`")]
    UnknownModel {
        panel: String,
        character: String,
        model: String,
    },
    #[error("character `{character}`: {source}")]
    Generate {
        character: String,
        #[source]
        source: InbetweenError,
    },
    #[error("panel `{panel}`, character `{character}`: {source}")]
    Variation {
        panel: String,
        character: String,
        #[source]
        source: VariationError,
    },
}

impl Storyboard {
    /// Global frames `start..end` of the panel called `id`.
    pub fn panel_frames(&self, id: &str) -> Option<std::ops::Range<u64>> {
        let mut start = 0u64;
        for p in &self.panels {
            let end = start + p.duration as u64;
            if p.id == id {
                return Some(start..end);
            }
            start = end;
        }
        None
    }
}

impl Motion {
    /// Frames `range` (absolute frame numbers, clamped to the motion) as a motion of their own,
    /// e.g. one panel's part of a storyboard's motion.
    pub fn slice(&self, range: std::ops::Range<u64>) -> Motion {
        let first = self.first_frame;
        let len = self.poses.len() as u64;
        let a = range.start.saturating_sub(first).min(len) as usize;
        let b = range.end.saturating_sub(first).min(len).max(a as u64) as usize;
        Motion {
            fps: self.fps,
            first_frame: first + a as u64,
            skeleton: self.skeleton.clone(),
            poses: self.poses[a..b].to_vec(),
            gaps: self
                .gaps
                .iter()
                .filter(|g| g.to_frame > first + a as u64 && g.from_frame < first + b as u64)
                .cloned()
                .collect(),
            contacts: self
                .contacts
                .get(a..b)
                .map(<[_]>::to_vec)
                .unwrap_or_default(),
        }
    }
}

struct Placed {
    keys: Vec<Key>,
    placements: Vec<Placement>,
    /// (global start, global end, variation) per bar with a variation.
    variations: Vec<(usize, usize, String, ClipVariation)>,
}

fn place(board: &Storyboard) -> Result<(u64, BTreeMap<String, Placed>), TimelineError> {
    let fps = board.fps;
    if !fps.is_finite() || !(1.0..=240.0).contains(&fps) {
        return Err(TimelineError::Fps(fps));
    }
    let mut placed: BTreeMap<String, Placed> = BTreeMap::new();
    let mut panel_start: u64 = 0;
    for panel in &board.panels {
        if panel.duration == 0 {
            return Err(TimelineError::EmptyPanel(panel.id.clone()));
        }
        for track in &panel.tracks {
            if track.keys.is_empty() {
                continue;
            }
            let (start, end) = match &track.clip {
                Some(c) => (c.start, c.end),
                None => (0, panel.duration - 1),
            };
            // A one-frame panel has room only for a bar that starts and ends at its one frame.
            let one_frame = panel.duration == 1 && start == 0 && end == 0;
            let bar_ok = (start < end && end < panel.duration) || one_frame;
            if !bar_ok {
                return Err(TimelineError::Bar {
                    panel: panel.id.clone(),
                    character: track.character.clone(),
                    start,
                    end,
                    duration: panel.duration,
                });
            }
            for (i, w) in track.keys.windows(2).enumerate() {
                if w[1].frame <= w[0].frame {
                    return Err(TimelineError::KeyOrder {
                        panel: panel.id.clone(),
                        character: track.character.clone(),
                        index: i + 1,
                    });
                }
            }
            let entry = placed.entry(track.character.clone()).or_insert(Placed {
                keys: Vec::new(),
                placements: Vec::new(),
                variations: Vec::new(),
            });
            let g_start = panel_start + start as u64;
            let g_end = panel_start + end as u64;
            let first = track.keys[0].frame as f64;
            let last = track.keys[track.keys.len() - 1].frame as f64;
            let span = (end - start) as f64;
            let speed = if track.keys.len() >= 2 && span > 0.0 {
                (last - first) / span
            } else {
                1.0
            };
            // A single key: hold the previous pose until the bar starts.
            if let (Some(prev), true) = (entry.keys.last().cloned(), track.keys.len() == 1) {
                if prev.frame < g_start {
                    entry.keys.push(Key {
                        frame: g_start,
                        joints: prev.joints,
                    });
                }
            }
            for k in &track.keys {
                let frame = if track.keys.len() >= 2 {
                    g_start + ((k.frame as f64 - first) / (last - first) * span).round() as u64
                } else {
                    g_end
                };
                // Keys that land on an earlier or the same frame replace what is there.
                while entry.keys.last().is_some_and(|p| p.frame >= frame) {
                    entry.keys.pop();
                }
                entry.keys.push(Key {
                    frame,
                    joints: k.joints,
                });
            }
            entry.placements.push(Placement {
                panel: panel.id.clone(),
                start: g_start,
                end: g_end,
                speed,
            });
            if let Some(v) = track.clip.as_ref().and_then(|c| c.variation.clone()) {
                entry
                    .variations
                    .push((g_start as usize, g_end as usize, panel.id.clone(), v));
            }
        }
        panel_start += panel.duration as u64;
        if panel_start > MAX_FRAMES {
            return Err(TimelineError::TooLong(panel_start));
        }
    }
    Ok((panel_start, placed))
}

/// Every character's motion over the storyboard: keys placed by the timelines, gaps filled from
/// the library, variations applied, each motion held before its first key and after its last so
/// it covers frames `0..frames`.
pub fn generate_storyboard(
    board: &Storyboard,
    index: &MotionIndex,
    models: &BTreeMap<String, VariationModel>,
    settings: &Settings,
) -> Result<StoryboardMotion, TimelineError> {
    let (frames, placed) = place(board)?;
    let mut characters = Vec::new();
    for (character, p) in placed {
        let gen_err = |source| TimelineError::Generate {
            character: character.clone(),
            source,
        };
        let keys = Keys::new(board.fps, p.keys.clone()).map_err(gen_err)?;
        let mut motion = generate(
            index,
            &Request {
                keys: &keys,
                context: &[],
                exclude_clips: &[],
            },
            settings,
        )
        .map_err(gen_err)?;
        // Hold before the first key and after the last.
        let first = motion.first_frame as usize;
        let (Some(&head), Some(&tail)) = (motion.poses.first(), motion.poses.last()) else {
            continue;
        };
        let mut poses = vec![head; first];
        poses.append(&mut motion.poses);
        while (poses.len() as u64) < frames {
            poses.push(tail);
        }
        poses.truncate(frames as usize);
        if !p.keys.is_empty() && first > 0 {
            motion.gaps.insert(
                0,
                GapReport {
                    from_frame: 0,
                    to_frame: first as u64,
                    method: crate::inbetween::Method::Hold,
                    distance_m: None,
                    source: None,
                    windows_blended: 0,
                },
            );
        }
        let key_frames: Vec<usize> = p.keys.iter().map(|k| k.frame as usize).collect();
        for (start, end, panel, v) in &p.variations {
            let model = models
                .get(&v.model)
                .ok_or_else(|| TimelineError::UnknownModel {
                    panel: panel.clone(),
                    character: character.clone(),
                    model: v.model.clone(),
                })?;
            let dev = model
                .deviation(VariationSpec {
                    seed: v.seed,
                    amount: v.amount,
                })
                .map_err(|source| TimelineError::Variation {
                    panel: panel.clone(),
                    character: character.clone(),
                    source,
                })?;
            apply_deviation(&mut poses, *start, *end, &dev, &key_frames);
        }
        motion.poses = poses;
        let mut contacts = vec![[false; 2]; first];
        contacts.append(&mut motion.contacts);
        contacts.resize(frames as usize, [false; 2]);
        motion.contacts = contacts;
        motion.first_frame = 0;
        characters.push(CharacterMotion {
            character,
            motion,
            placements: p.placements,
        });
    }
    Ok(StoryboardMotion {
        fps: board.fps,
        frames,
        characters,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{Joint, Skeleton};
    use crate::inbetween::tests::synthetic_walk;
    use crate::inbetween::SourceClip;

    fn index_and_walk() -> (MotionIndex, Skeleton, Vec<crate::body::Pose>) {
        let sk = Skeleton::standard();
        let walk = synthetic_walk(300, 30.0, 1.2, 0.0);
        let index = MotionIndex::build(&[SourceClip {
            name: "walk",
            fps: 30.0,
            skeleton: &sk,
            poses: &walk,
        }]);
        (index, sk, walk)
    }

    fn track(character: &str, keys: Vec<TrackKey>, clip: Option<(u32, u32)>) -> Track {
        Track {
            character: character.into(),
            keys,
            clip: clip.map(|(start, end)| TimelineClip {
                start,
                end,
                variation: None,
            }),
        }
    }

    #[test]
    fn bars_place_keys_hold_before_and_stretch_speed() {
        let (index, sk, walk) = index_and_walk();
        let key = |f: usize, at: u32| TrackKey {
            frame: at,
            joints: sk.forward(&walk[f]),
        };
        let board = Storyboard {
            fps: 30.0,
            panels: vec![
                Panel {
                    id: "p1".into(),
                    duration: 40,
                    tracks: vec![
                        track("ann", vec![key(10, 0)], Some((0, 10))),
                        track("bob", vec![key(20, 0)], None),
                    ],
                },
                Panel {
                    id: "p2".into(),
                    duration: 60,
                    // Ann's action of 20 frames stretched over a 40-frame bar: half speed.
                    tracks: vec![
                        track("ann", vec![key(30, 0), key(50, 20)], Some((10, 50))),
                        // Bob answers later in the panel.
                        track("bob", vec![key(60, 0)], Some((30, 50))),
                    ],
                },
            ],
        };
        let out =
            generate_storyboard(&board, &index, &BTreeMap::new(), &Settings::default()).unwrap();
        assert_eq!(out.frames, 100);
        assert_eq!(out.characters.len(), 2);
        let ann = &out.characters[0];
        assert_eq!(ann.character, "ann");
        assert_eq!(ann.motion.poses.len(), 100);
        assert!((ann.placements[1].speed - 0.5).abs() < 1e-12);
        assert_eq!((ann.placements[1].start, ann.placements[1].end), (50, 90));
        let pos = ann.motion.positions();
        // Keys land on the bar.
        for (frame, src) in [(10usize, 10usize), (50, 30), (90, 50)] {
            let d = pos[frame].mean_distance(&sk.forward(&walk[src]));
            assert!(d < 1e-6, "frame {frame}: {d}");
        }
        assert!(
            pos[0].mean_distance(&pos[10]) < 1e-6,
            "stands in the first pose before it"
        );
        assert!(
            pos[99].mean_distance(&pos[90]) < 1e-6,
            "holds the last pose after it"
        );
        // One panel's part, as the server serves it.
        let p2 = board.panel_frames("p2").unwrap();
        assert_eq!(p2, 40..100);
        let part = ann.motion.slice(p2);
        assert_eq!((part.first_frame, part.poses.len()), (40, 60));
        assert_eq!(part.poses[10], ann.motion.poses[50]);
        assert!(board.panel_frames("nope").is_none());
        let bob = &out.characters[1];
        let bpos = bob.motion.positions();
        assert!(bpos[39].mean_distance(&sk.forward(&walk[20])) < 1e-6);
        assert!(
            bpos[70].mean_distance(&sk.forward(&walk[20])) < 1e-6,
            "waits for its bar"
        );
        assert!(bpos[90].mean_distance(&sk.forward(&walk[60])) < 1e-6);
        // The pelvis moves during the bar, not before it.
        let moved =
            |a: usize, b: usize| (bpos[a].get(Joint::Pelvis) - bpos[b].get(Joint::Pelvis)).norm();
        assert!(moved(40, 70) < 1e-6);
        assert!(moved(70, 90) > 0.1);
    }

    #[test]
    fn a_bar_with_variation_changes_the_motion_but_not_the_keys() {
        let (index, sk, walk) = index_and_walk();
        let perf = |i: usize, speed: f64, frames: usize| crate::clip::Clip {
            name: format!("w{i}"),
            label: crate::clip::Label::new("walk", None),
            fps: 30.0,
            skeleton: sk.clone(),
            poses: synthetic_walk(frames, frames as f64 / 2.0, speed, 0.1 * i as f64),
        };
        let model =
            VariationModel::fit(&[perf(0, 1.0, 60), perf(1, 1.4, 50), perf(2, 0.8, 70)]).unwrap();
        let models = BTreeMap::from([("walk".to_string(), model)]);
        let board = |amount: f64| Storyboard {
            fps: 30.0,
            panels: vec![Panel {
                id: "p".into(),
                duration: 61,
                tracks: vec![Track {
                    character: "ann".into(),
                    keys: vec![
                        TrackKey {
                            frame: 0,
                            joints: sk.forward(&walk[0]),
                        },
                        TrackKey {
                            frame: 30,
                            joints: sk.forward(&walk[30]),
                        },
                        TrackKey {
                            frame: 60,
                            joints: sk.forward(&walk[60]),
                        },
                    ],
                    clip: Some(TimelineClip {
                        start: 0,
                        end: 60,
                        variation: Some(ClipVariation {
                            model: "walk".into(),
                            seed: 5,
                            amount,
                        }),
                    }),
                }],
            }],
        };
        let run = |amount: f64| {
            generate_storyboard(&board(amount), &index, &models, &Settings::default())
                .unwrap()
                .characters[0]
                .motion
                .positions()
        };
        let (plain, varied, again) = (run(0.0), run(1.5), run(1.5));
        assert_eq!(varied, again, "same seed, same motion");
        for f in [0, 30, 60] {
            assert!(varied[f].mean_distance(&plain[f]) < 1e-9, "key {f} moved");
        }
        let change: f64 = (0..61).map(|f| varied[f].mean_distance(&plain[f])).sum();
        assert!(change > 1e-3, "variation changed nothing ({change})");
    }

    #[test]
    fn bad_timelines_are_errors() {
        let (index, sk, _) = index_and_walk();
        let k = TrackKey {
            frame: 0,
            joints: sk.rest_positions(),
        };
        let board = |duration: u32, clip: Option<(u32, u32)>| Storyboard {
            fps: 30.0,
            panels: vec![Panel {
                id: "p".into(),
                duration,
                tracks: vec![track("c", vec![k.clone()], clip)],
            }],
        };
        let run = |b: Storyboard| {
            generate_storyboard(&b, &index, &BTreeMap::new(), &Settings::default())
                .unwrap_err()
                .to_string()
        };
        assert!(run(board(0, None)).contains("duration"));
        assert!(run(board(30, Some((10, 5)))).contains("start < end"));
        assert!(run(board(30, Some((0, 30)))).contains("start < end < 30"));
        let mut b = board(30, Some((0, 10)));
        b.panels[0].tracks[0].clip.as_mut().unwrap().variation = Some(ClipVariation {
            model: "nope".into(),
            seed: 1,
            amount: 1.0,
        });
        assert!(run(b).contains("no variation model called `nope`"));
    }
}
