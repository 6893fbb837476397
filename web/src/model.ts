// The shapes the REST API and the live socket speak (see the OpenAPI document at
// /api/v1/openapi.json and docs/realtime.md).

export type Role = "owner" | "editor" | "viewer";
export type MailPref = "each" | "daily" | "never";

export interface User {
  id: string;
  email: string;
  name: string;
  mail_pref: MailPref;
  created_at: string;
}

export interface Page<T> {
  items: T[];
  next_cursor: string | null;
}

export interface Project {
  id: string;
  name: string;
  fps: number;
  role: Role;
  created_at: string;
  updated_at: string;
}

export interface Member {
  user_id: string;
  email: string;
  name: string;
  role: Role;
  created_at: string;
}

export interface Character {
  id: string;
  project_id: string;
  name: string;
  color: string;
  proportions: Proportions;
}

/** The typical body's measures a character's build is given by, in the server's order. */
export const BODY_MEASURES = ["torso", "head", "upper_arm", "forearm", "thigh", "shin", "shoulder_width", "hip_width"] as const;
export type BodyMeasure = (typeof BODY_MEASURES)[number];

/**
 * A character's proportions. `body`, when set (read from its drawings, or given), is the build its
 * figures are read on: a factor on each of the typical body's measures; without it the arm and leg
 * scales stretch the limbs.
 */
export interface Proportions {
  height_m: number;
  arm_scale: number;
  leg_scale: number;
  body?: Record<BodyMeasure, number> | null;
}

/** A build in a few words: the measures at least 2 % off the typical body's, largest first. */
export function describeBuild(p: Proportions): string {
  const pct = (f: number) => `${f > 1 ? "+" : "−"}${Math.round(Math.abs(f - 1) * 100)} %`;
  if (p.body) {
    const off = BODY_MEASURES.map((m) => [m, p.body?.[m] ?? 1] as const)
      .filter(([, f]) => Math.abs(f - 1) >= 0.02)
      .sort((a, b) => Math.abs(b[1] - 1) - Math.abs(a[1] - 1));
    if (!off.length) return "typical build (read)";
    return off.map(([m, f]) => `${m.replace(/_/g, " ")} ${pct(f)}`).join(", ");
  }
  const limbs = [
    ["arms", p.arm_scale],
    ["legs", p.leg_scale],
  ] as const;
  const off = limbs.filter(([, f]) => Math.abs(f - 1) >= 0.02);
  return off.length ? off.map(([m, f]) => `${m} ${pct(f)}`).join(", ") : "typical build";
}

export interface Status {
  id: string;
  project_id: string;
  name: string;
  color: string;
  is_default: boolean;
  is_wip: boolean;
  is_feedback: boolean;
  is_retake: boolean;
  is_done: boolean;
  sort_order: number;
}

export interface Storyboard {
  id: string;
  project_id: string;
  title: string;
  revision: number;
  created_at: string;
  updated_at: string;
}

/** A panel camera: world position, orientation quaternion [x, y, z, w], vertical field of view. */
export interface PanelCamera {
  position: [number, number, number];
  orientation: [number, number, number, number];
  fov_y_deg: number;
}

export interface Panel {
  id: string;
  storyboard_id: string;
  project_id: string;
  position: string;
  duration_frames: number;
  dialogue: string;
  action: string;
  notes: string;
  camera: PanelCamera;
  status_id: string | null;
  created_at: string;
  updated_at: string;
}

/** One point of a stroke: x, y in the panel's 1280×720 drawing space, then pen pressure. */
export type Point = [number, number] | [number, number, number];

export interface Stroke {
  /** Client-chosen, so adds and removes from several people commute. */
  id?: string;
  points: Point[];
  part?: string;
}

export type Vec3 = [number, number, number];
export type Joints = Record<string, Vec3>;

export interface Alternative {
  joints: Joints;
  score: number;
  /** Its own fit to the drawing (absent on readings stored before session 44). */
  reprojection_error_px?: number;
  /** Parts it found no line for, taken from the prior. */
  inferred?: string[];
}

/** An estimated pose, in the panel camera's space (x right, y up, looking down −z). */
export interface Pose {
  joints: Joints;
  score: number;
  reprojection_error_px: number;
  low_confidence: boolean;
  inferred?: string[];
  alternatives?: Alternative[];
  [k: string]: unknown;
}

export interface Figure {
  id: string;
  panel_id: string;
  character_id: string;
  strokes: Stroke[];
  pose: Pose | null;
  alternatives: Alternative[];
  chosen: number;
  created_at: string;
  updated_at: string;
}

export interface Clip {
  id: string;
  panel_id: string;
  character_id: string;
  start_frame: number;
  end_frame: number;
  speed: number;
  motion_ref: string | null;
  variation_amount: number;
  variation_seed: number | null;
}

export interface Message {
  id: string;
  project_id: string;
  storyboard_id: string;
  panel_id: string | null;
  character_id: string | null;
  frame: number | null;
  parent_id: string | null;
  author_id: string | null;
  author_name: string | null;
  body: string;
  annotation: Stroke[];
  mentions: string[];
  resolved_at?: string | null;
  edited_at: string | null;
  deleted_at: string | null;
  created_at: string;
}

export interface Notification {
  id: string;
  project_id: string;
  message_id: string;
  reason: string;
  read_at: string | null;
  created_at: string;
  message: Message;
}

export interface OutboxMail {
  id: string;
  to_email: string;
  reason: string;
  subject: string;
  state: string;
  attempts: number;
  last_error: string | null;
  created_at: string;
  sent_at: string | null;
}

export interface Job {
  id: string;
  kind: string;
  /** What the job is about: a pose estimate's panel and character. */
  payload?: { panel_id?: string; character_id?: string };
  state: string;
  progress: number;
  progress_message: string;
  error: string | null;
  result: unknown;
}

export interface StatusCount {
  status_id: string;
  name: string;
  color: string;
  count: number;
}

export interface StoryboardProgress {
  storyboard_id: string;
  panels: number;
  statuses: StatusCount[];
  without_status: number;
  drawing: number;
  pose: number;
  motion: number;
  model: number;
  done_fraction: number;
}

/** The canonical skeleton: each joint's offset from its parent in the rest pose. */
export interface Skeleton {
  offsets: Vec3[];
}

export interface MotionPose {
  root: Vec3;
  /** Each joint's rotation relative to its parent, as [x, y, z, w]. */
  rotations: [number, number, number, number][];
}

export interface CharacterMotion {
  character: string;
  placements: { panel: string; start: number; end: number; speed: number }[];
  motion: {
    first_frame: number;
    fps: number;
    poses: MotionPose[];
    skeleton: Skeleton;
    contacts: [boolean, boolean][];
  };
}

export interface GeneratedMotion {
  storyboard_id: string;
  job_id: string;
  revision: number;
  frames: number;
  fps: number;
  motion: { characters: CharacterMotion[]; fps: number; frames: number };
}

export const PARTS = [
  "head",
  "torso",
  "upper_arm_l",
  "forearm_l",
  "upper_arm_r",
  "forearm_r",
  "thigh_l",
  "shin_l",
  "thigh_r",
  "shin_r",
] as const;

/** Canonical joints in contract order (a parent before its children) and each one's parent. */
export const JOINTS = [
  "pelvis",
  "neck",
  "head",
  "shoulder_l",
  "elbow_l",
  "wrist_l",
  "shoulder_r",
  "elbow_r",
  "wrist_r",
  "hip_l",
  "knee_l",
  "ankle_l",
  "hip_r",
  "knee_r",
  "ankle_r",
] as const;
export type JointName = (typeof JOINTS)[number];

export const PARENT: Record<JointName, JointName | null> = {
  pelvis: null,
  neck: "pelvis",
  head: "neck",
  shoulder_l: "neck",
  elbow_l: "shoulder_l",
  wrist_l: "elbow_l",
  shoulder_r: "neck",
  elbow_r: "shoulder_r",
  wrist_r: "elbow_r",
  hip_l: "pelvis",
  knee_l: "hip_l",
  ankle_l: "knee_l",
  hip_r: "pelvis",
  knee_r: "hip_r",
  ankle_r: "knee_r",
};

/** Each drawn part's bone, by the joint it ends at (its bone runs from that joint's parent). */
export const PART_END: Record<(typeof PARTS)[number], JointName> = {
  head: "head",
  torso: "neck",
  upper_arm_l: "elbow_l",
  forearm_l: "wrist_l",
  upper_arm_r: "elbow_r",
  forearm_r: "wrist_r",
  thigh_l: "knee_l",
  shin_l: "ankle_l",
  thigh_r: "knee_r",
  shin_r: "ankle_r",
};

/** The bones (by the joint each ends at) of the parts a pose took from the prior, not the drawing. */
export function inferredBones(inferred: readonly string[] | undefined): Set<JointName> {
  const out = new Set<JointName>();
  for (const part of inferred ?? []) {
    const end = PART_END[part as (typeof PARTS)[number]];
    if (end) out.add(end);
  }
  return out;
}

/** The bones drawn for a figure: each joint but the root, to its parent. */
export const BONES: [JointName, JointName][] = JOINTS.filter((j) => PARENT[j] !== null).map(
  (j) => [PARENT[j] as JointName, j],
);

export const CANVAS_WIDTH = 1280;
export const CANVAS_HEIGHT = 720;

/** What the panel says of a figure's pose: its confidence, its fit and the parts taken from the prior. */
export function poseSummary(pose: Pose | null): string {
  if (!pose) return "";
  const parts = [];
  if (pose.low_confidence) parts.push("low confidence");
  if (typeof pose.reprojection_error_px === "number") parts.push(`reprojection ${pose.reprojection_error_px.toFixed(1)} px`);
  if (pose.inferred?.length) parts.push(`inferred: ${pose.inferred.join(", ").replace(/_/g, " ")}`);
  return parts.join(" · ");
}

/** An alternative's tooltip: its rank, its share of belief, its fit, what it took from the prior. */
export function readingTitle(alt: Alternative, i: number): string {
  const fit = typeof alt.reprojection_error_px === "number" ? `, reprojection ${alt.reprojection_error_px.toFixed(1)} px` : "";
  const inferred = alt.inferred?.length ? `, inferred: ${alt.inferred.join(", ").replace(/_/g, " ")}` : "";
  return `Reading ${i + 1}: score ${alt.score.toFixed(3)}${fit}${inferred} (seen from the side)`;
}
