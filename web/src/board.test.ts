import { describe, expect, it } from "vitest";
import { BoardState, comparePanels, type Change, type Snapshot } from "./board";
import type { Panel } from "./model";

const panel = (id: string, position: string, extra: Partial<Panel> = {}): Panel => ({
  id,
  storyboard_id: "sb",
  project_id: "p",
  position,
  duration_frames: 24,
  dialogue: "",
  action: "",
  notes: "",
  camera: { position: [0, 1, 4], orientation: [0, 0, 0, 1], fov_y_deg: 40 },
  status_id: null,
  created_at: "",
  updated_at: "",
  ...extra,
});

const snapshot = (panels: Panel[], revision = 3): Snapshot => ({
  type: "snapshot",
  revision,
  storyboard: { id: "sb", project_id: "p", title: "T", revision, created_at: "", updated_at: "" },
  panels,
  figures: [],
  clips: [],
});

const change = (revision: number, entity: string, id: string, data: unknown, extra: Partial<Change["event"]> = {}): Change => ({
  type: "change",
  revision,
  event: { entity, id, deleted: data === null, ...extra },
  data,
});

describe("BoardState", () => {
  it("keeps the project's characters: added, changed in place, and deleted with their figures", () => {
    const s = new BoardState();
    const hero = { id: "h", project_id: "p", name: "Hero", color: "#e4572e", proportions: { height_m: 1.7, arm_scale: 1, leg_scale: 1 }, created_at: "", updated_at: "" };
    s.applySnapshot({ ...snapshot([panel("a", "V")]), characters: [hero], figures: [{ id: "f", panel_id: "a", character_id: "h", strokes: [], pose: null, alternatives: [], chosen: 0, created_at: "", updated_at: "" }] });
    expect(s.characters.map((c) => c.name)).toEqual(["Hero"]);
    const before = s.characters;
    expect(s.applyChange(change(4, "character", "v", { ...hero, id: "v", name: "Villain" }))).toBe(true);
    expect(s.characters.map((c) => c.name)).toEqual(["Hero", "Villain"]);
    expect(s.characters).not.toBe(before);
    s.applyChange(change(5, "character", "h", { ...hero, color: "#000000" }));
    expect(s.characters.map((c) => [c.id, c.color])).toEqual([["h", "#000000"], ["v", "#e4572e"]]);
    expect(s.figuresOf("a")).toHaveLength(1);
    s.applyChange(change(6, "character", "h", null));
    expect(s.characters.map((c) => c.id)).toEqual(["v"]);
    expect(s.figuresOf("a")).toHaveLength(0);
  });

  it("orders panels by their fractional keys in byte order, then by id", () => {
    const s = new BoardState();
    s.applySnapshot(snapshot([panel("c", "b"), panel("a", "V"), panel("b", "a"), panel("d", "b")]));
    // 'V' (0x56) sorts before 'a' (0x61), as the database's byte order has it.
    expect(s.orderedPanels().map((p) => p.id)).toEqual(["a", "b", "c", "d"]);
    expect(comparePanels(panel("x", "a"), panel("y", "a"))).toBeLessThan(0);
  });

  it("applies changes in revision order and ignores ones already applied", () => {
    const s = new BoardState();
    s.applySnapshot(snapshot([panel("a", "V")], 5));
    expect(s.applyChange(change(5, "panel", "a", panel("a", "V", { dialogue: "stale" })))).toBe(false);
    expect(s.panels.get("a")?.dialogue).toBe("");
    expect(s.applyChange(change(6, "panel", "a", panel("a", "V", { dialogue: "Hi" })))).toBe(true);
    expect(s.panels.get("a")?.dialogue).toBe("Hi");
    expect(s.revision).toBe(6);
  });

  it("drops a deleted panel with its figures and clips", () => {
    const s = new BoardState();
    s.applySnapshot({
      ...snapshot([panel("a", "V"), panel("b", "W")]),
      figures: [{ id: "f", panel_id: "a", character_id: "c", strokes: [], pose: null, alternatives: [], chosen: 0, created_at: "", updated_at: "" }],
      clips: [{ id: "k", panel_id: "a", character_id: "c", start_frame: 0, end_frame: 10, speed: 1, motion_ref: null, variation_amount: 0, variation_seed: null }],
    });
    s.applyChange(change(4, "panel", "a", null));
    expect([...s.panels.keys()]).toEqual(["b"]);
    expect(s.figures.size).toBe(0);
    expect(s.clips.size).toBe(0);
  });

  it("keys figures by panel and character, from the event when the row is gone", () => {
    const s = new BoardState();
    s.applySnapshot(snapshot([panel("a", "V")]));
    const fig = { id: "f", panel_id: "a", character_id: "c", strokes: [{ points: [[1, 2]] as [number, number][] }], pose: null, alternatives: [], chosen: 0, created_at: "", updated_at: "" };
    s.applyChange(change(4, "figure", "f", fig, { panel_id: "a", character_id: "c" }));
    expect(s.strokesOf("a", "c")).toHaveLength(1);
    s.applyChange(change(5, "figure", "f", null, { panel_id: "a", character_id: "c" }));
    expect(s.strokesOf("a", "c")).toHaveLength(0);
  });

  it("names the neighbours for a move to any index", () => {
    const s = new BoardState();
    s.applySnapshot(snapshot([panel("a", "1"), panel("b", "2"), panel("c", "3")]));
    expect(s.neighboursFor("c", 0)).toEqual({ before: "a" });
    expect(s.neighboursFor("a", 1)).toEqual({ after: "b" });
    expect(s.neighboursFor("a", 2)).toEqual({ after: "c" });
    expect(s.neighboursFor("a", 99)).toEqual({ after: "c" });
  });

  it("groups messages into threads, oldest first", () => {
    const s = new BoardState();
    const m = (id: string, at: string, parent: string | null = null) => ({
      id, project_id: "p", storyboard_id: "sb", panel_id: null, character_id: null, frame: null, parent_id: parent,
      author_id: "u", author_name: "U", body: id, annotation: [], mentions: [], edited_at: null, deleted_at: null, created_at: at,
    });
    for (const x of [m("r2", "2"), m("r1", "1"), m("a", "3", "r1"), m("b", "4", "r1")]) s.messages.set(x.id, x);
    const t = s.threads();
    expect(t.map((x) => x.root.id)).toEqual(["r1", "r2"]);
    expect(t[0].replies.map((x) => x.id)).toEqual(["a", "b"]);
  });
});
