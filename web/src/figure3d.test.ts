import { describe, expect, it } from "vitest";
import { JointedFigure } from "./figure3d";
import { JOINTS, inferredBones, type Joints } from "./model";

describe("JointedFigure", () => {
  // A figure standing, each joint somewhere distinct.
  const joints: Joints = Object.fromEntries(JOINTS.map((j, i) => [j, [i * 0.1, 1 + i * 0.05, -3]]));

  it("draws the parts taken from the prior faint and the drawn ones solid", () => {
    const fig = new JointedFigure("#ff0000");
    fig.set(joints, inferredBones(["thigh_l", "shin_l", "head"]));
    expect(fig.faintBones().sort()).toEqual(["ankle_l", "head", "knee_l"]);
    // Read again with the legs drawn, the same figure draws them solid.
    fig.set(joints, inferredBones([]));
    expect(fig.faintBones()).toEqual([]);
    fig.set(joints);
    expect(fig.faintBones()).toEqual([]);
  });

  it("names each part's bone by the joint it ends at, and ignores names it does not know", () => {
    expect([...inferredBones(["torso", "forearm_r", "upper_arm_l", "tail"])].sort()).toEqual(["elbow_l", "neck", "wrist_r"]);
    expect(inferredBones(undefined).size).toBe(0);
  });
});
