// A storyboard: the grid of panel cards (status band, thumbnail with the estimated pose, shot
// number, duration, who is on it), drag to reorder, the board's progress, the message board, the
// panel editor and the player. Every edit goes through the live socket.

import { all, api, describe } from "../api";
import { BoardState, type Change } from "../board";
import { h, clear, toast, initials, personColor } from "../dom";
import { Live, type ConnectionState, type Op, type PresenceMember } from "../live";
import type { App } from "../main";
import type { Character, Job, Member, Message, Panel, Project, Status, Storyboard, StoryboardProgress } from "../model";
import { drawPose2d, drawStrokes } from "../sketch";
import { PanelEditor } from "./editor";
import { MessageBoard } from "./messages";
import { Player } from "./player";

/** Everything the board's parts share. */
export interface BoardContext {
  app: App;
  project: Project;
  storyboardId: string;
  state: BoardState;
  live: Live;
  characters: Character[];
  statuses: Status[];
  members: Member[];
  presence: PresenceMember[];
  canEdit: boolean;
  /** Sends an operation; a rejection is shown to the user. */
  send(op: Op): Promise<number | null>;
  openPanel(id: string | null): void;
  refreshCharacters(): Promise<void>;
  onJob: ((job: Job) => void)[];
}

export function drawThumbnail(canvas: HTMLCanvasElement, ctx: BoardContext, panel: Panel): void {
  const g = canvas.getContext("2d");
  if (!g) return;
  const scale = canvas.width / 1280;
  g.fillStyle = "#fff";
  g.fillRect(0, 0, canvas.width, canvas.height);
  for (const f of ctx.state.figuresOf(panel.id)) {
    const color = ctx.characters.find((c) => c.id === f.character_id)?.color ?? "#333";
    if (f.pose?.joints) drawPose2d(g, f.pose.joints, panel.camera.fov_y_deg, scale, color);
    drawStrokes(g, f.strokes, "#222", scale, 3);
  }
}

/** Black or white, whichever reads better on a background colour (WCAG relative luminance). */
export function inkOn(hex: string): string {
  const m = hex.match(/^#?([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})/i);
  if (!m) return "#000";
  const lin = (c: string) => {
    const v = parseInt(c, 16) / 255;
    return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4;
  };
  const l = 0.2126 * lin(m[1]) + 0.7152 * lin(m[2]) + 0.0722 * lin(m[3]);
  return l > 0.35 ? "#1d2230" : "#fff";
}

export async function boardPage(app: App, main: HTMLElement, id: string, panelId: string | null): Promise<() => void> {
  const storyboard = await api<Storyboard>("GET", `/storyboards/${id}`);
  const [project, characters, statuses, members] = await Promise.all([
    api<Project>("GET", `/projects/${storyboard.project_id}`),
    all<Character>(`/projects/${storyboard.project_id}/characters`),
    api<{ items: Status[] }>("GET", `/projects/${storyboard.project_id}/statuses`).then((r) => r.items),
    all<Member>(`/projects/${storyboard.project_id}/members`),
  ]);
  app.setCrumbs([project.name, `/projects/${project.id}`], storyboard.title);
  const state = new BoardState();
  state.storyboard = storyboard;
  state.characters = characters;

  const connection = h("span", { class: "connection connecting", "data-state": "connecting", title: "Connection to the server" }, "connecting…");
  const presenceBox = h("div", { class: "presence", "aria-label": "Who is here" });
  const progressBox = h("div", { class: "progress-bar", "aria-label": "Progress of the storyboard" });
  const progressText = h("span", { class: "muted progress-text" });
  const grid = h("div", { class: "grid", "data-testid": "grid" });
  const title = h("h1", { class: "board-title", title: "Click to rename", tabindex: "0" }, storyboard.title);
  const side = h("aside", { class: "side" });
  const layout = h("div", { class: "board-layout" }, h("div", { class: "board-main" }, grid), side);
  let editor: PanelEditor | null = null;
  let player: Player | null = null;
  let renderQueued = false;
  let progressTimer: number | undefined;
  /** Whether motion was generated for each panel (from the server; the other pipeline steps follow
   * from the figures the board already holds). Asked again only when a generation ends or a panel
   * appears, not on every change. */
  const motionDone = new Map<string, boolean>();
  let motionTimer: number | undefined;
  const refreshMotion = (only?: string[]) => {
    window.clearTimeout(motionTimer);
    motionTimer = window.setTimeout(async () => {
      const panels = only ?? state.orderedPanels().map((p) => p.id);
      const states = await Promise.all(
        panels.map((pid) => api<{ panel_id: string; motion: boolean }>("GET", `/panels/${pid}/progress`).catch(() => null)),
      );
      for (const st of states) {
        if (!st || motionDone.get(st.panel_id) === st.motion) continue;
        motionDone.set(st.panel_id, st.motion);
        // Only the card's pipeline chips change: the card itself stays (see renderGrid).
        const panel = state.panels.get(st.panel_id);
        const chips = cards.get(st.panel_id)?.el.querySelector(".pipeline");
        if (panel && chips) chips.replaceWith(pipelineChips(panel));
      }
    }, 250);
  };

  const ctx: BoardContext = {
    app,
    project,
    storyboardId: id,
    state,
    live: null as unknown as Live,
    characters,
    statuses,
    members,
    presence: [],
    canEdit: project.role !== "viewer",
    async send(op) {
      try {
        return await ctx.live.send(op);
      } catch {
        return null;
      }
    },
    openPanel(pid) {
      app.setUrl(pid ? `/storyboards/${id}/panels/${pid}` : `/storyboards/${id}`);
      showEditor(pid);
    },
    async refreshCharacters() {
      ctx.characters = state.characters = await all<Character>(`/projects/${project.id}/characters`);
    },
    onJob: [],
  };

  const messages = new MessageBoard(ctx);
  side.append(messages.element);

  const render = () => {
    if (renderQueued) return;
    renderQueued = true;
    requestAnimationFrame(() => {
      renderQueued = false;
      renderGrid();
      editor?.refresh();
      messages.refresh();
      title.textContent = state.storyboard?.title ?? storyboard.title;
    });
  };

  /** Asks for the progress bar's counts once changes settle (at once on a fresh snapshot). */
  const scheduleProgress = (delayMs = 250) => {
    window.clearTimeout(progressTimer);
    progressTimer = window.setTimeout(async () => {
      try {
        const p = await api<StoryboardProgress>("GET", `/storyboards/${id}/progress`);
        clear(progressBox);
        for (const s of p.statuses) {
          if (!s.count) continue;
          progressBox.append(h("span", { style: { background: s.color, flexGrow: String(s.count) }, title: `${s.name}: ${s.count}` }));
        }
        progressText.textContent = `${p.panels} panels · ${p.statuses.filter((s) => s.count).map((s) => `${s.count} ${s.name}`).join(" · ")} · drawn ${p.drawing} · posed ${p.pose} · motion ${p.motion}`;
      } catch {
        /* the bar waits for the next change */
      }
    }, delayMs);
  };

  const live = new Live(
    id,
    {
      snapshot(s) {
        state.applySnapshot(s);
        if (s.characters) ctx.characters = state.characters;
        render();
        scheduleProgress(0);
        refreshMotion();
      },
      change(c: Change) {
        if (state.applyChange(c)) {
          // A character added or changed anywhere in the project (its colour, its name).
          if (c.event.entity === "character") ctx.characters = state.characters;
          render();
          if (c.event.entity !== "message") scheduleProgress();
          else app.inbox.refresh();
          if (c.event.entity === "panel" && !c.event.deleted && !motionDone.has(c.event.id)) refreshMotion([c.event.id]);
        }
      },
      presence(m) {
        ctx.presence = m;
        renderPresence();
        render();
      },
      job(job) {
        for (const f of ctx.onJob) f(job);
        if (job.kind === "motion.generate" && job.state === "succeeded") refreshMotion();
      },
      reject(_opId, code, reason) {
        toast(code === "target_deleted" ? "That panel was deleted by someone else." : `Not saved: ${reason}`, "error");
      },
      state(s: ConnectionState, detail) {
        connection.className = `connection ${s}`;
        connection.dataset.state = s;
        connection.textContent = s === "live" ? "live" : s === "connecting" ? "connecting…" : `offline — ${detail ?? "reconnecting"}`;
        if (s === "live") void messages.load();
      },
      fatal(_code, message) {
        toast(message, "error");
        connection.className = "connection offline";
        connection.textContent = "disconnected";
      },
    },
    () => state.revision,
  );
  ctx.live = live;
  // The open socket, for trying a dropped connection from the console or a browser test.
  (window as unknown as { __ekonteLive?: Live }).__ekonteLive = live;

  function renderPresence() {
    clear(presenceBox);
    const seen = new Set<string>();
    for (const p of ctx.presence) {
      if (seen.has(p.user_id) || p.client_id === live.myClientId) continue;
      seen.add(p.user_id);
      const m = members.find((x) => x.user_id === p.user_id);
      const name = m?.name ?? "someone";
      const where = p.panel_id ? `on shot ${state.orderedPanels().findIndex((x) => x.id === p.panel_id) + 1}` : "on the board";
      presenceBox.append(h("span", { class: "avatar", style: { background: personColor(p.user_id) }, title: `${name} (${where})`, "data-user": p.user_id }, initials(name)));
    }
  }

  // ---- the grid -------------------------------------------------------------------------
  const statusOf = (p: Panel) => statuses.find((s) => s.id === p.status_id) ?? null;

  /** Who else is on a panel (this tab left out). */
  const othersOn = (panelId: string) => ctx.presence.filter((p) => p.panel_id === panelId && p.client_id !== live.myClientId);

  function card(panel: Panel, index: number, here: PresenceMember[]): HTMLElement {
    const status = statusOf(panel);
    const thumb = h("canvas", { class: "thumb", width: 320, height: 180, "aria-label": `Drawing of shot ${index + 1}` });
    drawThumbnail(thumb, ctx, panel);
    const statusSelect = h("select", { class: "status-select", "aria-label": `Status of shot ${index + 1}`, disabled: !ctx.canEdit },
      ...statuses.map((s) => h("option", { value: s.id, selected: s.id === panel.status_id }, s.name)));
    statusSelect.addEventListener("change", () => void ctx.send({ kind: "panel.status", panel_id: panel.id, status_id: statusSelect.value }));
    const seconds = (panel.duration_frames / project.fps).toFixed(1);
    const el = h("article", {
        class: "card",
        "data-panel-id": panel.id,
        "data-index": index,
        "data-status": status?.name ?? "",
        tabindex: "0",
      },
      h("div", { class: "band", style: { background: status?.color ?? "#ccc", color: inkOn(status?.color ?? "#ccc") }, "data-testid": "band" }, h("span", {}, status?.name ?? "no status")),
      h("div", { class: "thumb-wrap", onclick: () => ctx.openPanel(panel.id), title: "Open the panel" }, thumb,
        here.length ? h("div", { class: "here" }, ...here.map((p) => h("span", { class: "avatar small", style: { background: personColor(p.user_id) }, title: members.find((m) => m.user_id === p.user_id)?.name ?? "" }, initials(members.find((m) => m.user_id === p.user_id)?.name ?? "?")))) : null),
      h("footer", {},
        h("span", { class: "shot" }, `Shot ${index + 1}`),
        h("span", { class: "duration", title: `${panel.duration_frames} frames` }, `${seconds} s`),
        panel.dialogue ? h("span", { class: "dialogue", title: panel.dialogue }, `“${panel.dialogue}”`) : h("span", { class: "spacer" }),
        pipelineChips(panel),
      ),
      ctx.canEdit
        ? h("div", { class: "card-actions" },
            statusSelect,
            h("button", { class: "icon", title: "Insert a panel after this one", "aria-label": "Insert after", onclick: () => void ctx.send({ kind: "panel.create", after: panel.id, duration_frames: panel.duration_frames }) }, "+"),
            h("button", { class: "icon", title: "Duplicate", "aria-label": "Duplicate", onclick: () => void duplicate(panel) }, "Copy"),
            h("button", { class: "icon danger", title: "Delete", "aria-label": "Delete", onclick: () => { if (confirm(`Delete shot ${index + 1}?`)) void ctx.send({ kind: "panel.delete", id: panel.id }); } }, "×"))
        : h("div", { class: "card-actions" }, h("span", { class: "muted" }, status?.name ?? "")),
    );
    if (ctx.canEdit) enableDrag(el, panel);
    return el;
  }

  function pipelineChips(panel: Panel): HTMLElement {
    // As the server derives them (crates/ekonte-store/src/progress.rs): a model is assigned when
    // the panel has figures, each of which belongs to a character.
    const figures = state.figuresOf(panel.id);
    const steps: [string, string, boolean][] = [
      ["D", "drawing present", figures.some((f) => f.strokes.length > 0)],
      ["P", "pose estimated", figures.some((f) => !!f.pose)],
      ["M", "motion generated", motionDone.get(panel.id) ?? false],
      ["C", "character model assigned", figures.length > 0],
    ];
    return h("span", { class: "pipeline", "aria-label": "Pipeline" },
      ...steps.map(([letter, what, done]) => h("span", { class: done ? "step done" : "step", title: `${what}: ${done ? "yes" : "not yet"}` }, letter)));
  }

  // Cards are rebuilt only when what they show changed, and left in place otherwise: a card
  // replaced under the pointer would swallow a click, and an open status menu would close, each
  // time someone else joins or edits another panel.
  const cards = new Map<string, { el: HTMLElement; shows: unknown[] }>();
  const addPanel = h("button", { class: "add-panel", onclick: () => void ctx.send({ kind: "panel.create" }), title: "Add a panel at the end (N)" }, "+ Add panel");
  const noPanels = h("p", { class: "hint" }, "This storyboard has no panels yet.");

  function renderGrid() {
    const panels = state.orderedPanels();
    const wanted: HTMLElement[] = panels.map((panel, index) => {
      const here = othersOn(panel.id);
      // Compared by identity: the board state replaces an object whenever it changes.
      const shows = [panel, index, here.map((p) => p.user_id).join(), ctx.characters, ...state.figuresOf(panel.id)];
      const known = cards.get(panel.id);
      if (known && known.shows.length === shows.length && known.shows.every((x, i) => x === shows[i])) return known.el;
      const el = card(panel, index, here);
      cards.set(panel.id, { el, shows });
      return el;
    });
    for (const id of [...cards.keys()]) if (!state.panels.has(id)) cards.delete(id);
    if (ctx.canEdit) wanted.push(addPanel);
    else if (!panels.length) wanted.push(noPanels);
    wanted.forEach((el, i) => {
      if (grid.children[i] !== el) grid.insertBefore(el, grid.children[i] ?? null);
    });
    while (grid.children.length > wanted.length) grid.lastElementChild?.remove();
  }

  async function duplicate(panel: Panel) {
    // REST gives the new panel's id, which the copied drawings need; the change is pushed to all.
    try {
      const copy = await api<Panel>("POST", `/storyboards/${id}/panels`, {
        after: panel.id, duration_frames: panel.duration_frames, dialogue: panel.dialogue, action: panel.action, notes: panel.notes, camera: panel.camera,
      });
      for (const f of state.figuresOf(panel.id)) await api("PUT", `/panels/${copy.id}/figures/${f.character_id}`, { strokes: f.strokes });
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  // Drag to reorder with pointer events (mouse, pen and touch alike).
  function enableDrag(el: HTMLElement, panel: Panel) {
    el.addEventListener("pointerdown", (down: PointerEvent) => {
      if ((down.target as HTMLElement).closest("button, select, input")) return;
      if (down.button !== 0) return;
      const startX = down.clientX;
      const startY = down.clientY;
      let dragging = false;
      let marker: HTMLElement | null = null;
      let target = -1;
      const move = (ev: PointerEvent) => {
        if (!dragging && Math.hypot(ev.clientX - startX, ev.clientY - startY) < 8) return;
        if (!dragging) {
          dragging = true;
          el.classList.add("dragging");
          marker = h("div", { class: "drop-marker" });
        }
        el.style.transform = `translate(${ev.clientX - startX}px, ${ev.clientY - startY}px)`;
        const cards = [...grid.querySelectorAll<HTMLElement>(".card")].filter((c) => c !== el);
        target = cards.length;
        for (let i = 0; i < cards.length; i++) {
          const r = cards[i].getBoundingClientRect();
          const before = ev.clientY < r.top ? true : ev.clientY > r.bottom ? false : ev.clientX < r.left + r.width / 2;
          if (before) {
            target = i;
            break;
          }
        }
        if (marker) {
          if (target < cards.length) cards[target].before(marker);
          else (cards[cards.length - 1] ?? el).after(marker);
        }
      };
      const up = () => {
        window.removeEventListener("pointermove", move);
        window.removeEventListener("pointerup", up);
        window.removeEventListener("pointercancel", up);
        if (!dragging) return;
        el.classList.remove("dragging");
        el.style.transform = "";
        marker?.remove();
        const current = state.orderedPanels().findIndex((p) => p.id === panel.id);
        if (target >= 0 && target !== current) void ctx.send({ kind: "panel.move", id: panel.id, ...state.neighboursFor(panel.id, target) });
        // Swallow the click that ends a drag.
        const swallow = (c: Event) => c.stopPropagation();
        el.addEventListener("click", swallow, { capture: true, once: true });
        window.setTimeout(() => el.removeEventListener("click", swallow, { capture: true }), 0);
      };
      window.addEventListener("pointermove", move);
      window.addEventListener("pointerup", up);
      window.addEventListener("pointercancel", up);
    });
  }

  // ---- header ---------------------------------------------------------------------------
  title.addEventListener("click", () => {
    if (!ctx.canEdit) return;
    const t = prompt("Rename storyboard", state.storyboard?.title ?? "");
    if (t) void ctx.send({ kind: "storyboard.rename", title: t });
  });
  const playButton = h("button", { class: "primary", title: "Play the storyboard's motion (Space)", onclick: () => openPlayer() }, "▶ Play");
  const messagesButton = h("button", { title: "Show or hide the message board (M)", onclick: () => side.classList.toggle("hidden") }, "Messages");

  function openPlayer() {
    if (player) return;
    player = new Player(ctx, () => {
      player = null;
    });
    document.body.append(player.element);
    void player.start();
  }

  function showEditor(pid: string | null) {
    editor?.close();
    editor = null;
    live.setPanel(pid);
    if (!pid) return;
    editor = new PanelEditor(ctx, pid, () => ctx.openPanel(null));
    main.append(editor.element);
    editor.mount();
    messages.setPanel(pid);
  }

  const keys = (ev: KeyboardEvent) => {
    if (editor || player) return;
    const t = ev.target as HTMLElement;
    if (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.tagName === "SELECT") return;
    if (ev.key === "n" && ctx.canEdit) void ctx.send({ kind: "panel.create" });
    else if (ev.key === " ") {
      ev.preventDefault();
      openPlayer();
    } else if (ev.key === "m") side.classList.toggle("hidden");
  };
  window.addEventListener("keydown", keys);

  main.append(
    h("section", { class: "board" },
      h("div", { class: "board-head" }, title, connection, presenceBox, h("div", { class: "spacer" }), messagesButton, playButton),
      h("div", { class: "board-progress" }, progressBox, progressText),
      layout,
    ),
  );
  if (panelId) showEditor(panelId);
  void messages.load();

  return () => {
    window.removeEventListener("keydown", keys);
    window.clearTimeout(progressTimer);
    window.clearTimeout(motionTimer);
    editor?.close();
    player?.close();
    live.close();
  };
}

export type { Message };
