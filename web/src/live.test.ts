import { describe, expect, it } from "vitest";
import { RevisionGate } from "./live";

describe("RevisionGate", () => {
  it("applies changes in revision order, skips ones already had and stops at a hole", () => {
    const g = new RevisionGate();
    expect(g.accept(1)).toBe("gap"); // nothing to build on before a snapshot
    g.reset(4);
    expect(g.has(4)).toBe(true);
    expect(g.has(5)).toBe(false);
    expect(g.accept(4)).toBe("old");
    expect(g.accept(5)).toBe("apply");
    expect(g.has(5)).toBe(true);
    expect(g.accept(7)).toBe("gap");
    // The hole is not papered over: 6 still comes next.
    expect(g.accept(6)).toBe("apply");
    expect(g.accept(7)).toBe("apply");
    g.reset(3); // a resume from an older revision replays from there
    expect(g.accept(4)).toBe("apply");
  });
});
