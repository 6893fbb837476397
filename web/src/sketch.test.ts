import { describe, expect, it } from "vitest";
import { applyEdit, hits, History, PendingEdits, project, segmentDistance, simplify } from "./sketch";
import type { Point, Stroke } from "./model";

describe("simplify (Ramer–Douglas–Peucker)", () => {
  it("drops points on a straight line and keeps the corner of an elbow", () => {
    const line: Point[] = [];
    for (let i = 0; i <= 20; i++) line.push([i * 5, 0]);
    for (let i = 1; i <= 20; i++) line.push([100, i * 5]);
    const out = simplify(line, 0.5);
    expect(out).toEqual([[0, 0], [100, 0], [100, 100]]);
  });

  it("keeps every point farther than the tolerance", () => {
    const zigzag: Point[] = [[0, 0], [10, 3], [20, 0], [30, 3], [40, 0]];
    expect(simplify(zigzag, 1)).toHaveLength(5);
    expect(simplify(zigzag, 5)).toEqual([[0, 0], [40, 0]]);
  });

  it("keeps pressure with the points", () => {
    expect(simplify([[0, 0, 0.2], [5, 0, 0.9], [10, 0, 0.4]], 1)).toEqual([[0, 0, 0.2], [10, 0, 0.4]]);
  });
});

describe("hit testing", () => {
  it("measures distance to a segment, clamped at its ends", () => {
    expect(segmentDistance([5, 3], [0, 0], [10, 0])).toBeCloseTo(3);
    expect(segmentDistance([13, 4], [0, 0], [10, 0])).toBeCloseTo(5);
  });

  it("finds the stroke under the eraser", () => {
    const s: Stroke = { points: [[0, 0], [100, 0]] };
    expect(hits(s, [50, 5], 6)).toBe(true);
    expect(hits(s, [50, 7], 6)).toBe(false);
    expect(hits({ points: [[10, 10]] }, [12, 10], 3)).toBe(true);
  });
});

describe("History", () => {
  let n = 0;
  const fresh = () => `fresh${++n}`;
  const a: Stroke = { id: "a", points: [[0, 0], [1, 1]] };
  const b: Stroke = { id: "b", points: [[2, 2], [3, 3]] };

  it("undoes an erase by bringing the stroke back under a new id, and redoes it", () => {
    const h = new History(fresh);
    h.record({ layer: "L", added: [], removed: [a] });
    const undo = h.undo();
    expect(undo?.removed).toEqual([]);
    expect(undo?.added).toHaveLength(1);
    expect(undo?.added[0].id).not.toBe("a");
    expect(undo?.added[0].points).toEqual(a.points);
    const redo = h.redo();
    expect(redo?.removed.map((s) => s.id)).toEqual([undo?.added[0].id]);
    expect(h.canRedo).toBe(false);
  });

  it("undoes a line by removing it; a new edit clears redo", () => {
    const h = new History(fresh);
    h.record({ layer: "L", added: [b], removed: [] });
    expect(h.undo()?.removed).toEqual([b]);
    expect(h.canRedo).toBe(true);
    h.record({ layer: "L", added: [a], removed: [] });
    expect(h.canRedo).toBe(false);
    expect(h.undo()?.removed).toEqual([a]);
    expect(h.undo()).toBeNull();
  });

  it("applies edits by stroke id without duplicating", () => {
    expect(applyEdit([a], { layer: "L", added: [b, a], removed: [] }).map((s) => s.id)).toEqual(["a", "b"]);
    expect(applyEdit([a, b], { layer: "L", added: [], removed: [a] }).map((s) => s.id)).toEqual(["b"]);
  });
});

describe("PendingEdits", () => {
  const a: Stroke = { id: "a", points: [[0, 0], [10, 0]] };
  const b: Stroke = { id: "b", points: [[0, 5], [10, 5]] };
  const c: Stroke = { id: "c", points: [[0, 9], [10, 9]] };
  const ids = (s: Stroke[]) => s.map((x) => x.id);

  it("shows a drawn stroke at once and lets it go once the server's state holds it", () => {
    const p = new PendingEdits();
    p.begin({ layer: "L", added: [b], removed: [] });
    expect(ids(p.view("L", [a], 3))).toEqual(["a", "b"]);
    expect(ids(p.view("M", [a], 3))).toEqual(["a"]);
    p.added("L", "b", 4);
    // Saved at revision 4; the state is still at 3, then reaches 4 without it (another change won).
    expect(ids(p.view("L", [a], 3))).toEqual(["a", "b"]);
    expect(ids(p.view("L", [a], 4))).toEqual(["a"]);
  });

  it("takes a refused stroke off the canvas and brings back a stroke whose erase was refused", () => {
    const p = new PendingEdits();
    p.begin({ layer: "L", added: [c], removed: [a] });
    expect(ids(p.view("L", [a, b], 3))).toEqual(["b", "c"]);
    p.added("L", "c", null);
    expect(ids(p.view("L", [a, b], 3))).toEqual(["b"]);
    p.removed("L", "a", null);
    expect(ids(p.view("L", [a, b], 3))).toEqual(["a", "b"]);
  });

  it("hides a stroke rubbed out before the gesture ends, and keeps it hidden once the erase is saved", () => {
    const p = new PendingEdits();
    p.erase("L", "a");
    expect(ids(p.view("L", [a, b], 3))).toEqual(["b"]);
    p.begin({ layer: "L", added: [], removed: [a] });
    p.removed("L", "a", 5);
    expect(ids(p.view("L", [a, b], 4))).toEqual(["b"]);
    expect(ids(p.view("L", [b], 5))).toEqual(["b"]);
  });

  it("does not show a stroke twice when the server's state already holds it", () => {
    const p = new PendingEdits();
    p.begin({ layer: "L", added: [b], removed: [] });
    expect(ids(p.view("L", [a, b], 3))).toEqual(["a", "b"]);
  });
});

describe("History.forget", () => {
  const a: Stroke = { id: "a", points: [[0, 0], [10, 0]] };
  const b: Stroke = { id: "b", points: [[0, 5], [10, 5]] };

  it("drops a refused edit so undo takes back the edit before it", () => {
    const h = new History(() => "fresh");
    const first = { layer: "L", added: [a], removed: [] };
    const refused = { layer: "L", added: [b], removed: [] };
    h.record(first);
    h.record(refused);
    h.forget(refused);
    expect(h.undo()?.removed).toEqual([a]);
    expect(h.canUndo).toBe(false);
    // An edit that is not recorded changes nothing.
    h.forget(first);
    expect(h.canRedo).toBe(true);
  });
});

describe("project", () => {
  it("is the pinhole camera of the pose estimator (40° vertical field of view on 1280×720)", () => {
    // f = 360 / tan(20°) = 989.1 px.
    const [x, y] = project([0.5, 0.25, -5], 40);
    expect(x).toBeCloseTo(640 + (989.0917 * 0.5) / 5, 2);
    expect(y).toBeCloseTo(360 - (989.0917 * 0.25) / 5, 2);
    expect(project([0, 0, -3], 40)).toEqual([640, 360]);
  });
});
