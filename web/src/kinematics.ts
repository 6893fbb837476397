// Forward kinematics of the canonical skeleton (the same as `Skeleton::forward` in
// crates/ekonte-motion/src/body.rs): each joint's global rotation is its parent's times its own,
// and its position is the parent's plus the parent's global rotation applied to its rest offset.

import { JOINTS, PARENT, type Joints, type MotionPose, type Skeleton, type Vec3 } from "./model";

export type Quat = [number, number, number, number]; // x, y, z, w

export function quatMul(a: Quat, b: Quat): Quat {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  return [
    aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx,
    aw * bz + ax * by - ay * bx + az * bw,
    aw * bw - ax * bx - ay * by - az * bz,
  ];
}

export function quatRotate(q: Quat, v: Vec3): Vec3 {
  const [x, y, z, w] = q;
  // t = 2 q_v × v; v' = v + w t + q_v × t
  const tx = 2 * (y * v[2] - z * v[1]);
  const ty = 2 * (z * v[0] - x * v[2]);
  const tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
}

export function forward(skeleton: Skeleton, pose: MotionPose): Joints {
  const global: Quat[] = [];
  const pos: Vec3[] = [];
  const out: Joints = {};
  JOINTS.forEach((name, i) => {
    const parent = PARENT[name];
    const r = (pose.rotations[i] ?? [0, 0, 0, 1]) as Quat;
    if (parent === null) {
      global[i] = r;
      pos[i] = [pose.root[0], pose.root[1], pose.root[2]];
    } else {
      const pi = JOINTS.indexOf(parent);
      global[i] = quatMul(global[pi], r);
      const o = quatRotate(global[pi], skeleton.offsets[i] ?? [0, 0, 0]);
      pos[i] = [pos[pi][0] + o[0], pos[pi][1] + o[1], pos[pi][2] + o[2]];
    }
    out[name] = pos[i];
  });
  return out;
}

/** World position of a camera-space point, for a camera at `position` turned by `orientation`. */
export function cameraToWorld(p: Vec3, position: Vec3, orientation: Quat): Vec3 {
  const r = quatRotate(orientation, p);
  return [r[0] + position[0], r[1] + position[1], r[2] + position[2]];
}

/** The centre of a set of joints (for aiming an orbiting view). */
export function centroid(joints: Joints): Vec3 {
  const vs = Object.values(joints);
  if (!vs.length) return [0, 0, 0];
  const s = vs.reduce((a, v) => [a[0] + v[0], a[1] + v[1], a[2] + v[2]], [0, 0, 0] as Vec3);
  return [s[0] / vs.length, s[1] / vs.length, s[2] / vs.length];
}

/** A camera turned by `yaw` about the vertical, then tilted by `pitch` (degrees; no roll). */
export function yawPitchToQuat(yawDeg: number, pitchDeg: number): Quat {
  const y = (yawDeg * Math.PI) / 360;
  const p = (pitchDeg * Math.PI) / 360;
  return quatMul([0, Math.sin(y), 0, Math.cos(y)], [Math.sin(p), 0, 0, Math.cos(p)]);
}

/** The yaw and pitch (degrees) of a camera orientation, as `yawPitchToQuat` builds them. */
export function quatToYawPitch(q: Quat): [number, number] {
  // The camera looks down its −Z: where that axis points gives both angles.
  const f = quatRotate(q, [0, 0, -1]);
  const yaw = Math.atan2(-f[0], -f[2]);
  const pitch = Math.asin(Math.max(-1, Math.min(1, f[1])));
  const deg = (r: number) => Math.round(((r * 180) / Math.PI) * 100) / 100;
  return [deg(yaw), deg(pitch)];
}
