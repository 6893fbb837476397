import { describe, expect, it } from "vitest";
import { handle, mentionAt } from "./messages";
import { panelAt } from "./player";
import { inkOn } from "./board";
import type { Panel } from "../model";

describe("mention completion", () => {
  it("finds the @word at the caret", () => {
    expect(mentionAt("hi @Bo", 6)).toEqual({ start: 3, query: "Bo" });
    expect(mentionAt("@", 1)).toEqual({ start: 0, query: "" });
    expect(mentionAt("mail a@b", 8)).toBeNull();
    expect(mentionAt("hi @Bob and", 11)).toBeNull();
  });
  it("mentions members by their name without spaces", () => {
    expect(handle("Bob  Animator")).toBe("BobAnimator");
  });
});

describe("player timing", () => {
  const p = (id: string, d: number) => ({ id, duration_frames: d }) as Panel;
  it("finds the panel on screen at a frame from the panels' durations", () => {
    const panels = [p("a", 24), p("b", 48), p("c", 12)];
    expect(panelAt(panels, 0)?.panel.id).toBe("a");
    expect(panelAt(panels, 23)?.panel.id).toBe("a");
    expect(panelAt(panels, 24)).toMatchObject({ index: 1, start: 24 });
    expect(panelAt(panels, 71)?.panel.id).toBe("b");
    expect(panelAt(panels, 72)?.panel.id).toBe("c");
    expect(panelAt(panels, 500)?.panel.id).toBe("c");
    expect(panelAt([], 0)).toBeNull();
  });
});

describe("status band ink", () => {
  it("reads dark on light colours and white on dark ones", () => {
    expect(inkOn("#f5f5f5")).toBe("#1d2230");
    expect(inkOn("#3273dc")).toBe("#fff");
    expect(inkOn("#22d160")).toBe("#1d2230");
    expect(inkOn("not a colour")).toBe("#000");
  });
});

import { dragBar } from "./timeline";

describe("timeline bars", () => {
  it("move and resize inside the panel, never shorter than a frame", () => {
    expect(dragBar(10, 30, "body", 5, 48)).toEqual([15, 35]);
    expect(dragBar(10, 30, "body", 40, 48)).toEqual([28, 48]);
    expect(dragBar(10, 30, "body", -40, 48)).toEqual([0, 20]);
    expect(dragBar(10, 30, "start", 25, 48)).toEqual([29, 30]);
    expect(dragBar(10, 30, "end", 100, 48)).toEqual([10, 48]);
    expect(dragBar(10, 30, "end", -50, 48)).toEqual([10, 11]);
  });
});
