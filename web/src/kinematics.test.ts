import { describe, expect, it } from "vitest";
import { cameraToWorld, centroid, forward, quatMul, quatRotate, type Quat } from "./kinematics";
import { JOINTS, type MotionPose, type Skeleton, type Vec3 } from "./model";

// The standard skeleton of crates/ekonte-motion/src/body.rs (Skeleton::standard).
const standard: Skeleton = {
  offsets: [
    [0, 0, 0], [0, 0.52, 0], [0, 0.1, 0], [0.17, -0.02, 0], [0.29, 0, 0], [0.26, 0, 0], [-0.17, -0.02, 0], [-0.29, 0, 0], [-0.26, 0, 0],
    [0.09, -0.05, 0], [0, -0.44, 0], [0, -0.42, 0], [-0.09, -0.05, 0], [0, -0.44, 0], [0, -0.42, 0],
  ],
};
const identity: Quat = [0, 0, 0, 1];
const about = (axis: Vec3, angle: number): Quat => [axis[0] * Math.sin(angle / 2), axis[1] * Math.sin(angle / 2), axis[2] * Math.sin(angle / 2), Math.cos(angle / 2)];
const close = (a: Vec3, b: Vec3) => a.forEach((v, i) => expect(v).toBeCloseTo(b[i], 9));

describe("quaternions", () => {
  it("rotate a vector a quarter turn about y", () => {
    close(quatRotate(about([0, 1, 0], Math.PI / 2), [1, 0, 0]), [0, 0, -1]);
  });
  it("compose as rotations do (a then b is b·a)", () => {
    const q = quatMul(about([0, 0, 1], Math.PI / 2), about([0, 1, 0], Math.PI / 2));
    // First y (x → −z), then z (−z stays −z).
    close(quatRotate(q, [1, 0, 0]), [0, 0, -1]);
    close(quatRotate(q, [0, 1, 0]), [-1, 0, 0]);
  });
});

describe("forward kinematics", () => {
  it("puts the rest pose's joints at the sums of the offsets", () => {
    const pose: MotionPose = { root: [1, 0.95, 2], rotations: JOINTS.map(() => identity) };
    const j = forward(standard, pose);
    close(j.pelvis, [1, 0.95, 2]);
    close(j.head, [1, 0.95 + 0.62, 2]);
    close(j.wrist_l, [1 + 0.17 + 0.29 + 0.26, 0.95 + 0.52 - 0.02, 2]);
    close(j.ankle_r, [1 - 0.09, 0.95 - 0.05 - 0.86, 2]);
  });

  it("swings the forearm with the elbow's rotation and the whole arm with the shoulder's", () => {
    const rotations = JOINTS.map(() => identity);
    rotations[JOINTS.indexOf("elbow_l")] = about([0, 0, 1], Math.PI / 2); // forearm points up
    const j = forward(standard, { root: [0, 0, 0], rotations });
    close(j.elbow_l, [0.46, 0.5, 0]);
    close(j.wrist_l, [0.46, 0.76, 0]);
    rotations[JOINTS.indexOf("shoulder_l")] = about([0, 0, 1], -Math.PI / 2); // upper arm points down
    const k = forward(standard, { root: [0, 0, 0], rotations });
    close(k.elbow_l, [0.17, 0.5 - 0.29, 0]);
    close(k.wrist_l, [0.17 + 0.26, 0.21, 0]);
  });

  it("turns the body with the pelvis rotation", () => {
    const rotations = JOINTS.map(() => identity);
    rotations[0] = about([0, 1, 0], Math.PI); // facing −Z
    const j = forward(standard, { root: [0, 1, 0], rotations });
    close(j.shoulder_l, [-0.17, 1.5, 0]);
  });
});

describe("camera frames", () => {
  it("take a camera-space point to the world", () => {
    close(cameraToWorld([0, 0, -3], [0, 1, 4], identity), [0, 1, 1]);
    close(cameraToWorld([0, 0, -3], [0, 0, 0], about([0, 1, 0], Math.PI / 2)), [-3, 0, 0]);
    close(centroid({ a: [0, 0, 0], b: [2, 4, -6] }), [1, 2, -3]);
  });
});

import { quatToYawPitch, yawPitchToQuat } from "./kinematics";

describe("camera angles", () => {
  it("turn the view direction as a camera operator would", () => {
    // No turn looks down −Z; a 90° pan looks down −X; a 30° tilt looks up.
    close(quatRotate(yawPitchToQuat(0, 0), [0, 0, -1]), [0, 0, -1]);
    close(quatRotate(yawPitchToQuat(90, 0), [0, 0, -1]), [-1, 0, 0]);
    const up = quatRotate(yawPitchToQuat(0, 30), [0, 0, -1]);
    close(up, [0, Math.sin(Math.PI / 6), -Math.cos(Math.PI / 6)]);
  });
  it("read back the angles they were built from", () => {
    for (const [yaw, pitch] of [[0, 0], [35, -12], [-120, 40], [179, 5]]) {
      const [y, p] = quatToYawPitch(yawPitchToQuat(yaw, pitch));
      expect(y).toBeCloseTo(yaw, 1);
      expect(p).toBeCloseTo(pitch, 1);
    }
  });
});
