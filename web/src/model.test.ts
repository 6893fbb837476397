import { describe, expect, it } from "vitest";
import { BODY_MEASURES, describeBuild } from "./model";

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
