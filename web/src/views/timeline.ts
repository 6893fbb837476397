// The panel's timeline: one row per character with the bar of its motion (when it starts and ends
// within the panel; a longer bar at the same motion plays slower). Drag the bar to move it, its
// ends to resize it; edits go through the live socket as clip operations.

import { api, describe } from "../api";
import { h, clear, toast } from "../dom";
import type { Clip } from "../model";
import type { BoardContext } from "./board";

/** A bar after a drag of `dx` frames on its start, end or body, kept inside the panel. */
export function dragBar(start: number, end: number, part: "start" | "end" | "body", dx: number, length: number): [number, number] {
  if (part === "start") return [Math.max(0, Math.min(end - 1, start + dx)), end];
  if (part === "end") return [start, Math.min(length, Math.max(start + 1, end + dx))];
  const width = end - start;
  const s = Math.max(0, Math.min(length - width, start + dx));
  return [s, s + width];
}

/** A stored variation model: several performances of one action, aligned (REST `/motion/variations`). */
interface Variation {
  id: string;
  name: string;
  motion_ref: string;
}

export class Timeline {
  readonly element: HTMLElement;
  /** The project's variation models, loaded once per editor (none when the server has none). */
  private variations: Variation[] = [];

  constructor(
    private ctx: BoardContext,
    private panelId: string,
  ) {
    this.element = h("div", { class: "timeline", "data-testid": "timeline" });
    void api<{ items: Variation[] }>("GET", `/projects/${ctx.project.id}/motion/variations?limit=200`)
      .then((page) => {
        this.variations = page.items ?? [];
        this.refresh();
      })
      .catch(() => undefined);
  }

  /** Motion and variation of a bar go over REST (the live clip operations carry timing only). */
  private async setMotion(clip: Clip, motionRef: string | null, amount: number, seed: number | null) {
    try {
      await api("PUT", `/clips/${clip.id}`, {
        character_id: clip.character_id,
        start_frame: clip.start_frame,
        end_frame: clip.end_frame,
        speed: clip.speed,
        motion_ref: motionRef,
        variation_amount: amount,
        variation_seed: seed,
      });
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private variationControls(clip: Clip): HTMLElement | null {
    if (!this.variations.length && !clip.motion_ref) return null;
    const select = h("select", { "aria-label": "Motion for this bar", title: "The motion: chosen by ekonte, or sampled from a variation model" },
      h("option", { value: "" }, "auto motion"),
      ...this.variations.map((v) => h("option", { value: v.motion_ref, selected: v.motion_ref === clip.motion_ref }, `variation: ${v.name}`)));
    const amount = h("input", { type: "range", min: "0", max: "2", step: "0.1", value: clip.variation_amount, "aria-label": "Variation amount", title: `Variation amount ${clip.variation_amount}` });
    const seed = h("input", { type: "number", min: "0", step: "1", value: clip.variation_seed ?? 0, class: "seed", "aria-label": "Variation seed", title: "Seed: another number, another performance" });
    const save = () => void this.setMotion(clip, select.value || null, Number(amount.value), select.value ? Math.max(0, Math.round(Number(seed.value))) : null);
    select.addEventListener("change", save);
    amount.addEventListener("change", save);
    seed.addEventListener("change", save);
    const on = !!select.value;
    amount.disabled = seed.disabled = !on;
    return h("span", { class: "variation" }, select, amount, seed);
  }

  refresh(): void {
    const panel = this.ctx.state.panels.get(this.panelId);
    if (!panel) return;
    const length = panel.duration_frames;
    clear(this.element);
    const clips = [...this.ctx.state.clips.values()].filter((c) => c.panel_id === this.panelId);
    for (const c of this.ctx.characters) {
      const clip = clips.find((x) => x.character_id === c.id);
      const track = h("div", { class: "track" });
      const row = h("div", { class: "track-row", "data-character": c.id }, h("span", { class: "track-name" }, h("span", { class: "swatch", style: { background: c.color } }), c.name), track);
      if (clip) {
        const bar = h("div", {
          class: "bar",
          style: { left: `${(clip.start_frame / length) * 100}%`, width: `${((clip.end_frame - clip.start_frame) / length) * 100}%`, background: c.color },
          title: `frames ${clip.start_frame}–${clip.end_frame} · speed ${clip.speed}`,
        }, h("span", { class: "handle start" }), h("span", { class: "bar-label" }, `${clip.start_frame}–${clip.end_frame}`), h("span", { class: "handle end" }));
        if (this.ctx.canEdit) this.draggable(bar, track, clip, length);
        track.append(bar);
        if (this.ctx.canEdit) {
          const speed = h("input", { type: "number", step: "0.1", min: "0.1", value: clip.speed, class: "speed", "aria-label": `Speed of ${c.name}`, title: "Speed (1 is the motion's own pace)" });
          speed.addEventListener("change", () => {
            const v = Number(speed.value);
            if (v > 0) void this.ctx.send({ kind: "clip.update", id: clip.id, character_id: clip.character_id, start_frame: clip.start_frame, end_frame: clip.end_frame, speed: v });
          });
          row.append(speed);
          const v = this.variationControls(clip);
          if (v) row.append(v);
          row.append(h("button", { class: "icon danger", title: "Remove the timeline bar", "aria-label": `Remove ${c.name}'s bar`, onclick: () => void this.ctx.send({ kind: "clip.delete", id: clip.id }) }, "×"));
        }
      } else if (this.ctx.canEdit) {
        track.append(h("button", { class: "link", onclick: () => void this.ctx.send({ kind: "clip.create", panel_id: this.panelId, character_id: c.id, start_frame: 0, end_frame: length }) }, "+ timing"));
      }
      this.element.append(row);
    }
    if (!this.ctx.characters.length) this.element.append(h("p", { class: "muted" }, "No characters yet."));
  }

  private draggable(bar: HTMLElement, track: HTMLElement, clip: Clip, length: number) {
    bar.addEventListener("pointerdown", (down) => {
      down.preventDefault();
      const part = (down.target as HTMLElement).classList.contains("start") ? "start" : (down.target as HTMLElement).classList.contains("end") ? "end" : "body";
      const width = track.getBoundingClientRect().width || 1;
      bar.setPointerCapture(down.pointerId);
      let next: [number, number] = [clip.start_frame, clip.end_frame];
      const move = (ev: PointerEvent) => {
        const dx = Math.round(((ev.clientX - down.clientX) / width) * length);
        next = dragBar(clip.start_frame, clip.end_frame, part, dx, length);
        bar.style.left = `${(next[0] / length) * 100}%`;
        bar.style.width = `${((next[1] - next[0]) / length) * 100}%`;
      };
      const up = () => {
        bar.removeEventListener("pointermove", move);
        bar.removeEventListener("pointerup", up);
        if (next[0] !== clip.start_frame || next[1] !== clip.end_frame)
          void this.ctx.send({ kind: "clip.update", id: clip.id, character_id: clip.character_id, start_frame: next[0], end_frame: next[1], speed: clip.speed });
      };
      bar.addEventListener("pointermove", move);
      bar.addEventListener("pointerup", up);
    });
  }
}
