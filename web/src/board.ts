// A storyboard as a client holds it: the snapshot the live socket sent, with every change applied
// in revision order. Changes carry the row as it is now, so applying them in order converges on
// the server's state whatever was missed in between (docs/realtime.md).

import type { Character, Clip, Figure, Message, Panel, Storyboard, Stroke } from "./model";

export interface ChangeEvent {
  entity: string;
  id: string;
  panel_id?: string | null;
  character_id?: string | null;
  deleted: boolean;
}

export interface Change {
  type: "change";
  revision: number;
  event: ChangeEvent;
  data: unknown;
  client_id?: string | null;
  op_id?: string | null;
  user_id?: string | null;
}

export interface Snapshot {
  type: "snapshot";
  revision: number;
  storyboard: Storyboard;
  panels: Panel[];
  figures: Figure[];
  clips: Clip[];
  messages?: Message[];
  /** The project's characters (their changes are logged in every storyboard of the project). */
  characters?: Character[];
}

export const figureKey = (panelId: string, characterId: string) => `${panelId}/${characterId}`;

/** Panels sort by their fractional key (byte order, as the database sorts), then by id. */
export function comparePanels(a: Panel, b: Panel): number {
  if (a.position !== b.position) return a.position < b.position ? -1 : 1;
  return a.id < b.id ? -1 : a.id > b.id ? 1 : 0;
}

export class BoardState {
  storyboard: Storyboard | null = null;
  revision = 0;
  panels = new Map<string, Panel>();
  figures = new Map<string, Figure>();
  clips = new Map<string, Clip>();
  messages = new Map<string, Message>();
  /** The project's characters, in the order they were made. */
  characters: Character[] = [];
  /** Whether a snapshot has arrived (before it, a missing panel is not yet known, not deleted). */
  loaded = false;

  applySnapshot(s: Snapshot): void {
    this.storyboard = s.storyboard;
    this.loaded = true;
    this.revision = s.revision;
    this.panels = new Map(s.panels.map((p) => [p.id, p]));
    this.figures = new Map(s.figures.map((f) => [figureKey(f.panel_id, f.character_id), f]));
    this.clips = new Map(s.clips.map((c) => [c.id, c]));
    if (s.messages) this.messages = new Map(s.messages.map((m) => [m.id, m]));
    if (s.characters) this.characters = s.characters;
  }

  /** Applies one change; returns false when it was older than what is already applied. */
  applyChange(c: Change): boolean {
    if (c.revision <= this.revision) return false;
    this.revision = c.revision;
    const e = c.event;
    switch (e.entity) {
      case "storyboard":
        if (!e.deleted && c.data) this.storyboard = c.data as Storyboard;
        break;
      case "panel":
        if (e.deleted || !c.data) {
          this.panels.delete(e.id);
          for (const [k, f] of this.figures) if (f.panel_id === e.id) this.figures.delete(k);
          for (const [k, cl] of this.clips) if (cl.panel_id === e.id) this.clips.delete(k);
        } else this.panels.set(e.id, c.data as Panel);
        break;
      case "figure": {
        const f = c.data as Figure | null;
        const key =
          e.panel_id && e.character_id ? figureKey(e.panel_id, e.character_id) : f ? figureKey(f.panel_id, f.character_id) : null;
        if (!key) break;
        if (e.deleted || !f) this.figures.delete(key);
        else this.figures.set(key, f);
        break;
      }
      case "clip":
        if (e.deleted || !c.data) this.clips.delete(e.id);
        else this.clips.set(e.id, c.data as Clip);
        break;
      case "message":
        if (e.deleted || !c.data) this.messages.delete(e.id);
        else this.messages.set(e.id, c.data as Message);
        break;
      case "character": {
        // A new array, so views comparing by identity see the change.
        const rest = this.characters.filter((x) => x.id !== e.id);
        if (e.deleted || !c.data) {
          this.characters = rest;
          // The character's figures and clips went with it.
          for (const [k, f] of this.figures) if (f.character_id === e.id) this.figures.delete(k);
          for (const [k, cl] of this.clips) if (cl.character_id === e.id) this.clips.delete(k);
        } else {
          const i = this.characters.findIndex((x) => x.id === e.id);
          this.characters = i >= 0 ? this.characters.map((x) => (x.id === e.id ? (c.data as Character) : x)) : [...rest, c.data as Character];
        }
        break;
      }
    }
    return true;
  }

  orderedPanels(): Panel[] {
    return [...this.panels.values()].sort(comparePanels);
  }

  figuresOf(panelId: string): Figure[] {
    return [...this.figures.values()].filter((f) => f.panel_id === panelId);
  }

  figure(panelId: string, characterId: string): Figure | undefined {
    return this.figures.get(figureKey(panelId, characterId));
  }

  strokesOf(panelId: string, characterId: string): Stroke[] {
    return this.figure(panelId, characterId)?.strokes ?? [];
  }

  /** The neighbours to name when moving `id` to `index` in the current order (without itself). */
  neighboursFor(id: string, index: number): { after?: string; before?: string } {
    const rest = this.orderedPanels().filter((p) => p.id !== id);
    const i = Math.max(0, Math.min(index, rest.length));
    if (i === 0) return rest.length ? { before: rest[0].id } : {};
    return { after: rest[i - 1].id };
  }

  /** Threads: first messages newest last, each with its replies in order. */
  threads(): { root: Message; replies: Message[] }[] {
    const roots = [...this.messages.values()].filter((m) => !m.parent_id);
    roots.sort((a, b) => (a.created_at < b.created_at ? -1 : a.created_at > b.created_at ? 1 : 0));
    return roots.map((root) => ({
      root,
      replies: [...this.messages.values()]
        .filter((m) => m.parent_id === root.id)
        .sort((a, b) => (a.created_at < b.created_at ? -1 : 1)),
    }));
  }
}
