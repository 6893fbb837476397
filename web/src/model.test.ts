import { describe, expect, it } from "vitest";
import { BODY_MEASURES, describeBuild, poseSummary, readingTitle, type Pose } from "./model";

describe("describeBuild", () => {
  const plain = { height_m: 1.75, arm_scale: 1, leg_scale: 1 };

  it("calls the library's own body typical, read or not", () => {
    expect(describeBuild(plain)).toBe("typical build");
    expect(describeBuild({ ...plain, body: null })).toBe("typical build");
    const near = Object.fromEntries(BODY_MEASURES.map((m) => [m, 1.01])) as Record<(typeof BODY_MEASURES)[number], number>;
    expect(describeBuild({ ...plain, body: near })).toBe("typical build (read)");
  });

  it("names the measures a read build differs in, the largest first", () => {
    const body = Object.fromEntries(BODY_MEASURES.map((m) => [m, 1])) as Record<(typeof BODY_MEASURES)[number], number>;
    body.forearm = 1.09;
    body.torso = 0.94;
    body.shoulder_width = 1.15;
    body.head = 1.01;
    expect(describeBuild({ ...plain, arm_scale: 1.3, body })).toBe("shoulder width +15 %, forearm +9 %, torso −6 %");
  });

  it("says the limbs' scales when no build is read", () => {
    expect(describeBuild({ ...plain, arm_scale: 1.1, leg_scale: 0.9 })).toBe("arms +10 %, legs −10 %");
    expect(describeBuild({ ...plain, leg_scale: 1.25 })).toBe("legs +25 %");
  });
});

describe("poseSummary and readingTitle", () => {
  const joints = {};
  it("say a pose's confidence, fit and inferred parts, and nothing they do not know", () => {
    expect(poseSummary(null)).toBe("");
    expect(poseSummary({ joints, score: 0.6, reprojection_error_px: 3.14159, low_confidence: false, inferred: [] })).toBe("reprojection 3.1 px");
    expect(poseSummary({ joints, score: 0.6, reprojection_error_px: 12, low_confidence: true, inferred: ["thigh_l", "shin_l"] })).toBe(
      "low confidence · reprojection 12.0 px · inferred: thigh l, shin l",
    );
    // A pose stored before alternatives carried their fit says none, not 0.0 px.
    expect(poseSummary({ joints, score: 0.3 } as unknown as Pose)).toBe("");
  });
  it("title each reading by its rank, share and fit", () => {
    expect(readingTitle({ joints, score: 0.25, reprojection_error_px: 4.04, inferred: ["head"] }, 1)).toBe(
      "Reading 2: score 0.250, reprojection 4.0 px, inferred: head (seen from the side)",
    );
    expect(readingTitle({ joints, score: 0.5 }, 0)).toBe("Reading 1: score 0.500 (seen from the side)");
  });
});
