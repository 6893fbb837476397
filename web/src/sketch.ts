// Strokes as the artist draws them: capture, simplification, hit testing for the eraser, an
// undo/redo history, and drawing onto a 2D canvas (the editor, the cards' thumbnails, annotations).

import { BONES, CANVAS_HEIGHT, type Joints, type Point, type Stroke } from "./model";

/** Distance from p to the segment a–b. */
export function segmentDistance(p: [number, number], a: [number, number], b: [number, number]): number {
  const dx = b[0] - a[0];
  const dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const t = len2 === 0 ? 0 : Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2));
  return Math.hypot(p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy));
}

/**
 * Ramer–Douglas–Peucker simplification (Douglas & Peucker 1973): the fewest points that keep
 * every dropped point within `tolerance` pixels of the polyline. Pressure rides along.
 */
export function simplify(points: Point[], tolerance = 1.0): Point[] {
  if (points.length <= 2) return points.slice();
  const keep = new Uint8Array(points.length);
  keep[0] = 1;
  keep[points.length - 1] = 1;
  const stack: [number, number][] = [[0, points.length - 1]];
  while (stack.length) {
    const [lo, hi] = stack.pop() as [number, number];
    let worst = -1;
    let index = -1;
    for (let i = lo + 1; i < hi; i++) {
      const d = segmentDistance(
        [points[i][0], points[i][1]],
        [points[lo][0], points[lo][1]],
        [points[hi][0], points[hi][1]],
      );
      if (d > worst) {
        worst = d;
        index = i;
      }
    }
    if (worst > tolerance && index > 0) {
      keep[index] = 1;
      stack.push([lo, index], [index, hi]);
    }
  }
  return points.filter((_, i) => keep[i]);
}

/** Whether a stroke passes within `radius` pixels of p. */
export function hits(stroke: Stroke, p: [number, number], radius: number): boolean {
  const pts = stroke.points;
  if (pts.length === 1) return Math.hypot(pts[0][0] - p[0], pts[0][1] - p[1]) <= radius;
  for (let i = 1; i < pts.length; i++) {
    if (segmentDistance(p, [pts[i - 1][0], pts[i - 1][1]], [pts[i][0], pts[i][1]]) <= radius) return true;
  }
  return false;
}

/** A fresh id for a stroke: unique enough across people drawing at once. */
export function strokeId(): string {
  const r = crypto.getRandomValues(new Uint32Array(2));
  return `s${Date.now().toString(36)}${r[0].toString(36)}${r[1].toString(36)}`;
}

/** One undoable edit of a layer: strokes added, strokes removed. */
export interface Edit {
  layer: string;
  added: Stroke[];
  removed: Stroke[];
}

/**
 * Undo and redo over edits; undoing an edit is the edit with added and removed swapped. A stroke
 * that comes back (an undone erase, a redone line) comes back under a fresh id, because a removed
 * id stays removed for everyone (stroke removes and adds commute through the ids).
 */
export class History {
  private done: Edit[] = [];
  private undone: Edit[] = [];

  constructor(private freshId: () => string = strokeId) {}

  record(edit: Edit): void {
    if (!edit.added.length && !edit.removed.length) return;
    this.done.push(edit);
    this.undone = [];
  }

  undo(): Edit | null {
    const e = this.done.pop();
    if (!e) return null;
    const back = e.removed.map((s) => ({ ...s, id: this.freshId() }));
    const inverse: Edit = { layer: e.layer, added: back, removed: e.added };
    this.undone.push({ layer: e.layer, added: e.added, removed: back });
    return inverse;
  }

  redo(): Edit | null {
    const e = this.undone.pop();
    if (!e) return null;
    const again = e.added.map((s) => ({ ...s, id: this.freshId() }));
    const forward: Edit = { layer: e.layer, added: again, removed: e.removed };
    this.done.push(forward);
    return forward;
  }

  /**
   * Forgets a recorded edit that never took effect (the server refused it), so undo does not try
   * to take back what was not saved. Only the edit itself, by identity; later edits stay.
   */
  forget(edit: Edit): void {
    const i = this.done.lastIndexOf(edit);
    if (i >= 0) this.done.splice(i, 1);
  }

  get canUndo(): boolean {
    return this.done.length > 0;
  }

  get canRedo(): boolean {
    return this.undone.length > 0;
  }
}

/**
 * This user's edits the server has not confirmed yet, laid over the server's strokes: a stroke
 * drawn shows at once and an erased one goes at once, each until the server's state reaches the
 * revision it was saved at. An edit the server refuses (a figure at its limit, a panel deleted by
 * someone else) is dropped at once, so the canvas shows what was saved: the refused stroke goes,
 * a refused erase brings its stroke back.
 */
export class PendingEdits {
  /** Per layer: strokes added, with the revision they were saved at once known. */
  private adds = new Map<string, Map<string, { stroke: Stroke; revision?: number }>>();
  /** Per layer: ids of strokes removed, with the revision the removal was saved at once known. */
  private removes = new Map<string, Map<string, number | undefined>>();

  private layer<V>(m: Map<string, Map<string, V>>, layer: string): Map<string, V> {
    let l = m.get(layer);
    if (!l) m.set(layer, (l = new Map()));
    return l;
  }

  /** An edit sent (or about to be): its strokes show as added and removed until it is answered. */
  begin(edit: Edit): void {
    for (const s of edit.added) if (s.id) this.layer(this.adds, edit.layer).set(s.id, { stroke: s });
    for (const s of edit.removed) if (s.id) this.erase(edit.layer, s.id);
  }

  /** A stroke rubbed out while the eraser is still down: it goes at once. */
  erase(layer: string, id: string): void {
    this.layer(this.removes, layer).set(id, undefined);
  }

  /** The server's answer to adding stroke `id`: the revision it was saved at, or null if refused. */
  added(layer: string, id: string, revision: number | null): void {
    const adds = this.adds.get(layer);
    const p = adds?.get(id);
    if (!adds || !p) return;
    if (revision === null) adds.delete(id);
    else p.revision = revision;
  }

  /** The server's answer to removing stroke `id`: the revision it was saved at, or null if refused. */
  removed(layer: string, id: string, revision: number | null): void {
    const removes = this.removes.get(layer);
    if (!removes?.has(id)) return;
    if (revision === null) removes.delete(id);
    else removes.set(id, revision);
  }

  /**
   * A layer's strokes as this user sees them: `base` (the server's, at `revision`) with the edits
   * not yet in it. Edits the server's state already holds are let go.
   */
  view(layer: string, base: Stroke[], revision: number): Stroke[] {
    const adds = this.adds.get(layer);
    const removes = this.removes.get(layer);
    if (adds) for (const [id, p] of adds) if (p.revision !== undefined && p.revision <= revision) adds.delete(id);
    if (removes) for (const [id, r] of removes) if (r !== undefined && r <= revision) removes.delete(id);
    const have = new Set(base.map((s) => s.id));
    const out = base.filter((s) => !s.id || !removes?.has(s.id));
    if (adds) for (const [id, p] of adds) if (!have.has(id) && !removes?.has(id)) out.push(p.stroke);
    return out;
  }
}

/** Applies an edit to a layer's strokes (by stroke id; strokes without one are matched by identity). */
export function applyEdit(strokes: Stroke[], edit: Edit): Stroke[] {
  const gone = new Set(edit.removed.map((s) => s.id ?? s));
  const kept = strokes.filter((s) => !gone.has(s.id ?? s));
  const have = new Set(kept.map((s) => s.id));
  return kept.concat(edit.added.filter((s) => !s.id || !have.has(s.id)));
}

/** Draws strokes with a pressure-varying width. `scale` maps drawing space to the canvas. */
export function drawStrokes(
  ctx: CanvasRenderingContext2D,
  strokes: Stroke[],
  color: string,
  scale: number,
  width = 3,
  alpha = 1,
): void {
  ctx.save();
  ctx.globalAlpha = alpha;
  ctx.strokeStyle = color;
  ctx.fillStyle = color;
  ctx.lineCap = "round";
  ctx.lineJoin = "round";
  for (const s of strokes) {
    const pts = s.points;
    if (!pts.length) continue;
    if (pts.length === 1) {
      ctx.beginPath();
      ctx.arc(pts[0][0] * scale, pts[0][1] * scale, (width * scale) / 2 + 0.5, 0, Math.PI * 2);
      ctx.fill();
      continue;
    }
    for (let i = 1; i < pts.length; i++) {
      const pressure = pts[i][2] ?? 0.5;
      ctx.lineWidth = Math.max(0.75, width * scale * (0.4 + 1.2 * pressure));
      ctx.beginPath();
      ctx.moveTo(pts[i - 1][0] * scale, pts[i - 1][1] * scale);
      ctx.lineTo(pts[i][0] * scale, pts[i][1] * scale);
      ctx.stroke();
    }
  }
  ctx.restore();
}

/** The image point of a camera-space point, in the panel's drawing space (pinhole, looking down −z). */
export function project(p: [number, number, number], fovYDeg: number, width = 1280, height = CANVAS_HEIGHT): [number, number] {
  const f = height / 2 / Math.tan((fovYDeg * Math.PI) / 360);
  const depth = Math.max(1e-6, -p[2]);
  return [width / 2 + (f * p[0]) / depth, height / 2 - (f * p[1]) / depth];
}

/** A pose drawn flat, as its projection through the panel camera: for thumbnails. */
export function drawPose2d(ctx: CanvasRenderingContext2D, joints: Joints, fovYDeg: number, scale: number, color: string): void {
  ctx.save();
  ctx.strokeStyle = color;
  ctx.lineWidth = Math.max(1, 4 * scale);
  ctx.lineCap = "round";
  ctx.globalAlpha = 0.55;
  for (const [a, b] of BONES) {
    const pa = joints[a];
    const pb = joints[b];
    if (!pa || !pb) continue;
    const qa = project(pa, fovYDeg);
    const qb = project(pb, fovYDeg);
    ctx.beginPath();
    ctx.moveTo(qa[0] * scale, qa[1] * scale);
    ctx.lineTo(qb[0] * scale, qb[1] * scale);
    ctx.stroke();
  }
  ctx.restore();
}
