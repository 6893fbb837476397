// The panel editor: a drawing canvas driven by pointer events (pen pressure when the device gives
// it), one layer per character in its colour, eraser, undo and redo, labelling a stroke as a body
// part; the estimated 3D pose over the drawing (from the panel's camera) and in an orbiting view;
// the ranked alternatives to pick from; a one-click flip of a limb; the panel's fields and status.

import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { api, describe } from "../api";
import { h, clear, toast, isTyping } from "../dom";
import { BODY_MEASURES, CANVAS_HEIGHT, CANVAS_WIDTH, PARTS, describeBuild, inferredBones, poseSummary, readingTitle, type BodyMeasure, type Character, type Job, type Panel, type Point, type Stroke } from "../model";
import { drawStrokes, hits, History, PendingEdits, simplify, strokeId, type Edit } from "../sketch";
import { centroid, quatToYawPitch, yawPitchToQuat } from "../kinematics";
import { JointedFigure, figureScene, renderer } from "../figure3d";
import type { BoardContext } from "./board";
import { Timeline } from "./timeline";

const FLIPS: [string, string][] = [
  ["upper_arm_l", "L arm"],
  ["forearm_l", "L forearm"],
  ["upper_arm_r", "R arm"],
  ["forearm_r", "R forearm"],
  ["thigh_l", "L thigh"],
  ["shin_l", "L shin"],
  ["thigh_r", "R thigh"],
  ["shin_r", "R shin"],
];

type Tool = "pen" | "eraser" | "label";

export class PanelEditor {
  readonly element: HTMLElement;
  private sketch: HTMLCanvasElement;
  private gl: HTMLCanvasElement;
  private orbit: HTMLCanvasElement;
  private tool: Tool = "pen";
  private layer: string | null = null;
  private label = "";
  private history = new History();
  /** Edits sent and not yet in the server's state (shown at once; dropped if refused). */
  private pending = new PendingEdits();
  private drawing: { points: Point[]; pointerId: number } | null = null;
  private erasing: { removed: Stroke[]; pointerId: number } | null = null;
  private scene = figureScene();
  private figures = new Map<string, JointedFigure>();
  private preview = new JointedFigure("#888");
  private grid = new THREE.GridHelper(6, 12, 0x99a, 0xccd);
  private camView = new THREE.PerspectiveCamera(40, CANVAS_WIDTH / CANVAS_HEIGHT, 0.02, 200);
  private orbitCam = new THREE.PerspectiveCamera(40, 4 / 3, 0.02, 200);
  private glRenderer: THREE.WebGLRenderer | null = null;
  private orbitRenderer: THREE.WebGLRenderer | null = null;
  private controls: OrbitControls | null = null;
  private aimed = false;
  private estimating = new Set<string>();
  private awaiting = false;
  private awaitTimer: number | undefined;
  private spinner: HTMLElement;
  private unreadNote: HTMLElement;
  private unread = new Map<string, string>();
  private layersBox: HTMLElement;
  private buildBox: HTMLElement;
  private readingBuild = false;
  private editingBuild = false;
  /** The open build form, kept while it is edited (the editor redraws on every change). */
  private buildFormFor: { id: string; form: HTMLElement } | null = null;
  private altsBox: HTMLElement;
  private flipBox: HTMLElement;
  private fields: Record<"dialogue" | "action" | "notes", HTMLTextAreaElement>;
  private duration: HTMLInputElement;
  private status: HTMLSelectElement;
  private shot: HTMLElement;
  private historyBox: HTMLElement;
  private historyFor = "";
  private statusComment: HTMLInputElement;
  private timeline: Timeline;
  private cameraFields: Record<"x" | "y" | "z" | "pan" | "tilt" | "fov", HTMLInputElement>;
  private info: HTMLElement;
  private toolButtons: Record<Tool, HTMLButtonElement>;
  private undoButton: HTMLButtonElement;
  private redoButton: HTMLButtonElement;
  private raf = 0;
  private resize: ResizeObserver | null = null;
  private keys = (ev: KeyboardEvent) => this.onKey(ev);
  private saveTimers = new Map<string, number>();

  constructor(
    private ctx: BoardContext,
    private panelId: string,
    private onClose: () => void,
  ) {
    this.sketch = h("canvas", { class: "sketch", width: CANVAS_WIDTH, height: CANVAS_HEIGHT, "data-testid": "sketch", "aria-label": "Drawing" });
    this.gl = h("canvas", { class: "pose-overlay", "data-testid": "pose-view", "aria-hidden": "true" });
    this.orbit = h("canvas", { class: "orbit", "data-testid": "orbit-view", width: 360, height: 270, title: "Drag to orbit, scroll to zoom" });
    this.spinner = h("span", { class: "estimating idle", "data-testid": "estimating" }, h("span", { class: "spin" }), "Estimating pose…");
    this.unreadNote = h("span", { class: "unread", role: "status", "data-testid": "estimate-error" });
    this.info = h("span", { class: "muted pose-info", "data-testid": "pose-info" });
    this.layersBox = h("ul", { class: "layers", "aria-label": "Layers" });
    this.buildBox = h("div", { class: "build", "data-testid": "build" });
    this.altsBox = h("div", { class: "alternatives", "data-testid": "alternatives" });
    this.flipBox = h("div", { class: "flips" });
    const area = (name: string) => h("textarea", { name, rows: 2, disabled: !ctx.canEdit, "aria-label": name });
    this.fields = { dialogue: area("dialogue"), action: area("action"), notes: area("notes") };
    this.duration = h("input", { type: "number", min: "0.1", step: "0.1", name: "duration", disabled: !ctx.canEdit, "aria-label": "Duration in seconds" });
    this.status = h("select", { name: "status", disabled: !ctx.canEdit, "aria-label": "Status" }, ...ctx.statuses.map((s) => h("option", { value: s.id }, s.name)));
    this.shot = h("strong", { class: "shot-title" });
    this.timeline = new Timeline(ctx, panelId);
    const num = (name: string, label: string, step: string, extra: Record<string, string> = {}) =>
      h("input", { type: "number", step, name, "aria-label": label, title: label, disabled: !ctx.canEdit, class: "cam", ...extra });
    this.cameraFields = {
      x: num("cam-x", "Camera x (m)", "0.1"),
      y: num("cam-y", "Camera height (m)", "0.1"),
      z: num("cam-z", "Camera z (m)", "0.1"),
      pan: num("cam-pan", "Pan (degrees)", "1"),
      tilt: num("cam-tilt", "Tilt (degrees)", "1", { min: "-89", max: "89" }),
      fov: num("cam-fov", "Vertical field of view (degrees)", "1", { min: "5", max: "120" }),
    };
    for (const el of Object.values(this.cameraFields))
      el.addEventListener("input", () =>
        this.saveField("camera", () => {
          const f = this.cameraFields;
          const v = Object.fromEntries(Object.entries(f).map(([k, e]) => [k, Number(e.value)])) as Record<keyof typeof f, number>;
          if (Object.values(v).some((n) => !Number.isFinite(n)) || v.fov <= 0 || v.fov >= 180) return null;
          return { camera: { position: [v.x, v.y, v.z], orientation: yawPitchToQuat(v.pan, v.tilt), fov_y_deg: v.fov } };
        }),
      );
    this.historyBox = h("ul", { class: "history", "data-testid": "status-history" });
    this.statusComment = h("input", { placeholder: "Comment for the next status change (optional)", "aria-label": "Status comment", disabled: !ctx.canEdit });
    const toolButton = (t: Tool, label: string, key: string) =>
      h("button", { class: "tool", title: `${label} (${key})`, "aria-pressed": "false", onclick: () => this.setTool(t) }, label);
    this.toolButtons = { pen: toolButton("pen", "Pen", "B"), eraser: toolButton("eraser", "Eraser", "E"), label: toolButton("label", "Label", "L") };
    this.toolButtons.label.title = "Label a stroke: choose a body part, then click the stroke (L)";
    this.undoButton = h("button", { title: "Undo (Ctrl+Z)", onclick: () => this.undo() }, "Undo");
    this.redoButton = h("button", { title: "Redo (Ctrl+Shift+Z)", onclick: () => this.redo() }, "Redo");
    const labelSelect = h("select", { "aria-label": "Label the next strokes as a body part", title: "Label the next strokes as a body part (optional)" },
      h("option", { value: "" }, "no part label"), ...PARTS.map((p) => h("option", { value: p }, p.replace(/_/g, " "))));
    labelSelect.addEventListener("change", () => (this.label = labelSelect.value));
    const overlayToggle = h("input", { type: "checkbox", checked: true, "aria-label": "Show the 3D pose over the drawing" });
    overlayToggle.addEventListener("change", () => this.gl.classList.toggle("hidden", !overlayToggle.checked));

    this.element = h("div", { class: "editor", role: "dialog", "aria-label": "Panel editor", "data-panel-id": panelId },
      h("div", { class: "editor-bar" },
        h("button", { onclick: () => this.close(true), title: "Back to the board (Esc)" }, "← Board"),
        h("button", { class: "icon", onclick: () => this.step(-1), title: "Previous panel (←)", "aria-label": "Previous panel" }, "‹"),
        this.shot,
        h("button", { class: "icon", onclick: () => this.step(1), title: "Next panel (→)", "aria-label": "Next panel" }, "›"),
        h("span", { class: "sep" }),
        ...(ctx.canEdit ? [this.toolButtons.pen, this.toolButtons.eraser, this.toolButtons.label, this.undoButton, this.redoButton, labelSelect] : [h("span", { class: "muted" }, "View only")]),
        h("label", { class: "check" }, overlayToggle, "3D over drawing"),
        this.spinner,
        this.unreadNote,
        h("div", { class: "spacer" }),
        h("button", { title: "Messages about this panel (M)", onclick: () => document.body.classList.toggle("drawer-open") }, "Messages"),
      ),
      h("div", { class: "editor-body" },
        h("div", { class: "layers-col" }, h("h3", {}, "Layers"), this.layersBox,
          ctx.canEdit ? h("button", { class: "link", onclick: () => void this.addCharacter() }, "+ Character") : null,
          h("h3", {}, "Height and build"), this.buildBox),
        h("div", { class: "stage-col" }, h("div", { class: "stage" }, this.sketch, this.gl),
          h("h3", {}, "Timing in this panel"), this.timeline.element),
        h("div", { class: "inspector" },
          // The pose's fit and what it took from the prior, under its view: the toolbar had no room
          // for it at 1280 px ("reproje…").
          h("h3", {}, "3D pose"), this.orbit, this.info,
          h("h3", {}, "Alternatives"), this.altsBox,
          h("h3", {}, "Flip toward / away"), this.flipBox,
          h("h3", {}, "Panel"),
          h("label", {}, "Status", this.status, this.statusComment),
          h("label", {}, "Duration (s)", this.duration),
          h("label", {}, "Dialogue", this.fields.dialogue),
          h("label", {}, "Action", this.fields.action),
          h("label", {}, "Notes", this.fields.notes),
          h("h3", {}, "Camera"),
          h("div", { class: "camera-grid" },
            h("label", {}, "x", this.cameraFields.x), h("label", {}, "height", this.cameraFields.y), h("label", {}, "z", this.cameraFields.z),
            h("label", {}, "pan °", this.cameraFields.pan), h("label", {}, "tilt °", this.cameraFields.tilt), h("label", {}, "lens °", this.cameraFields.fov)),
          h("h3", {}, "Status history"), this.historyBox,
        ),
      ),
    );

    for (const f of FLIPS)
      this.flipBox.append(h("button", { class: "small", title: `Flip the ${f[1]} toward or away from the camera`, "data-part": f[0], onclick: () => void this.flip(f[0]), disabled: !ctx.canEdit }, f[1]));
    for (const [name, el] of Object.entries(this.fields)) el.addEventListener("input", () => this.saveField(name, () => ({ [name]: el.value })));
    this.duration.addEventListener("input", () =>
      this.saveField("duration", () => {
        const frames = Math.round(Number(this.duration.value) * ctx.project.fps);
        return frames >= 1 ? { duration_frames: frames } : null;
      }),
    );
    this.status.addEventListener("change", () => {
      const comment = this.statusComment.value.trim();
      this.statusComment.value = "";
      void ctx.send({ kind: "panel.status", panel_id: this.panelId, status_id: this.status.value, ...(comment ? { comment } : {}) });
    });
    this.setupPointer();
    this.scene.add(this.preview.group, this.grid);
    ctx.onJob.push(this.jobListener);
  }

  private jobListener = (job: Job) => {
    if (job.kind !== "pose.estimate") return;
    if (job.state === "queued" || job.state === "running") this.estimating.add(job.id);
    else {
      this.estimating.delete(job.id);
      if (!this.estimating.size) this.awaiting = false;
    }
    // Why this panel's figure was not read (a scribble, a figure too small), until an estimate of
    // it succeeds. An estimate whose strokes changed before it ran is skipped and says nothing.
    const skipped = (job.result as { skipped?: string } | null)?.skipped;
    const character = job.payload?.character_id ?? "";
    if (job.payload?.panel_id === this.panelId && (job.state === "failed" || (job.state === "succeeded" && !skipped))) {
      const who = this.ctx.characters.find((c) => c.id === character)?.name;
      if (job.state === "failed") this.unread.set(character, `${who ? `${who}'s figure` : "The figure"} was not read: ${job.error ?? "the estimate failed"}`);
      else this.unread.delete(character);
      this.unreadNote.textContent = this.unreadNote.title = [...this.unread.values()].join(" · ");
      // A figure whose latest strokes were not read holds no pose (the server drops it): its layer
      // says why.
      this.renderLayers();
    }
    this.updateSpinner();
  };

  mount(): void {
    this.glRenderer = renderer(this.gl, true);
    this.orbitRenderer = renderer(this.orbit, false);
    this.orbitRenderer.setClearColor(0xf3f4f7, 1);
    // Orbit controls need the camera away from its target from the start.
    this.orbitCam.position.set(2.2, 0.8, -0.8);
    this.controls = new OrbitControls(this.orbitCam, this.orbit);
    this.controls.target.set(0, 0, -3);
    this.controls.update();
    this.controls.addEventListener("change", () => this.render3d());
    this.resize = new ResizeObserver(() => this.render3d());
    this.resize.observe(this.sketch);
    window.addEventListener("keydown", this.keys);
    (window as unknown as { __ekonteEditor?: unknown }).__ekonteEditor = this;
    void this.ensureCharacter().then(() => this.refresh());
  }

  close(navigate = false): void {
    document.body.classList.remove("drawer-open");
    window.removeEventListener("keydown", this.keys);
    cancelAnimationFrame(this.raf);
    this.resize?.disconnect();
    this.ctx.onJob = this.ctx.onJob.filter((f) => f !== this.jobListener);
    this.controls?.dispose();
    this.glRenderer?.dispose();
    this.orbitRenderer?.dispose();
    this.element.remove();
    if (navigate) this.onClose();
  }

  private get panel(): Panel | undefined {
    return this.ctx.state.panels.get(this.panelId);
  }

  private async ensureCharacter() {
    if (this.ctx.characters.length || !this.ctx.canEdit) {
      this.layer = this.ctx.characters[0]?.id ?? null;
      return;
    }
    // Drawing needs a layer: a project without characters gets its first one.
    try {
      await api<Character>("POST", `/projects/${this.ctx.project.id}/characters`, { name: "Character 1", color: "#e4572e" });
      await this.ctx.refreshCharacters();
      this.layer = this.ctx.characters[0]?.id ?? null;
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private async addCharacter() {
    const name = prompt("Name of the new character");
    if (!name) return;
    const hue = (this.ctx.characters.length * 137) % 360;
    const color = hslToHex(hue, 70, 48);
    try {
      const c = await api<Character>("POST", `/projects/${this.ctx.project.id}/characters`, { name, color });
      await this.ctx.refreshCharacters();
      this.layer = c.id;
      this.refresh();
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  // ---- strokes --------------------------------------------------------------------------

  /** A layer's strokes as this user sees them: the server's plus edits not yet confirmed. */
  private strokes(layer: string): Stroke[] {
    return this.pending.view(layer, this.ctx.state.strokesOf(this.panelId, layer), this.ctx.state.revision);
  }

  /**
   * Sends an edit, shown at once. Whatever the server refuses (it says why in a toast) is taken
   * off the canvas again, and a refused edit the user made is dropped from the undo history.
   */
  private async commit(edit: Edit) {
    const layer = edit.layer;
    this.pending.begin(edit);
    this.awaiting = true;
    window.clearTimeout(this.awaitTimer);
    this.awaitTimer = window.setTimeout(() => ((this.awaiting = false), this.updateSpinner()), 15000);
    this.updateSpinner();
    this.redraw();
    const base = { panel_id: this.panelId, character_id: layer };
    let refused = false;
    let saved = false;
    for (const s of edit.added) {
      const rev = await this.ctx.send({ kind: "figure.stroke_add", ...base, stroke: s });
      this.pending.added(layer, s.id as string, rev);
      refused ||= rev === null;
      saved ||= rev !== null;
    }
    for (const s of edit.removed) {
      if (!s.id) continue;
      const rev = await this.ctx.send({ kind: "figure.stroke_remove", ...base, stroke_id: s.id });
      this.pending.removed(layer, s.id, rev);
      refused ||= rev === null;
      saved ||= rev !== null;
    }
    if (refused) {
      this.history.forget(edit);
      // An edit refused whole changed nothing, so no estimate of it is coming.
      if (!saved && !this.estimating.size) this.awaiting = false;
      this.updateSpinner();
      this.updateButtons();
      this.redraw();
    }
  }

  private setupPointer() {
    const c = this.sketch;
    const at = (ev: PointerEvent): Point => {
      const r = c.getBoundingClientRect();
      const x = ((ev.clientX - r.left) * CANVAS_WIDTH) / r.width;
      const y = ((ev.clientY - r.top) * CANVAS_HEIGHT) / r.height;
      const pressure = ev.pointerType === "pen" && ev.pressure > 0 ? ev.pressure : 0.5;
      return [Math.round(x * 10) / 10, Math.round(y * 10) / 10, Math.round(pressure * 100) / 100];
    };
    c.addEventListener("pointerdown", (ev) => {
      if (!this.ctx.canEdit || !this.layer || ev.button > 0) return;
      ev.preventDefault();
      c.setPointerCapture(ev.pointerId);
      const eraser = this.tool === "eraser" || ev.button === 5 || (ev.buttons & 32) !== 0;
      if (this.tool === "label") {
        this.labelAt(at(ev));
        return;
      }
      if (eraser) {
        this.erasing = { removed: [], pointerId: ev.pointerId };
        this.eraseAt(at(ev));
      } else {
        this.drawing = { points: [at(ev)], pointerId: ev.pointerId };
      }
    });
    c.addEventListener("pointermove", (ev) => {
      if (this.drawing && ev.pointerId === this.drawing.pointerId) {
        const events = typeof ev.getCoalescedEvents === "function" ? ev.getCoalescedEvents() : [ev];
        for (const e of events.length ? events : [ev]) this.drawing.points.push(at(e));
        this.redraw();
      } else if (this.erasing && ev.pointerId === this.erasing.pointerId) {
        this.eraseAt(at(ev));
      }
    });
    const end = (ev: PointerEvent) => {
      if (this.drawing && ev.pointerId === this.drawing.pointerId && this.layer) {
        const points = simplify(this.drawing.points, 0.75);
        this.drawing = null;
        const stroke: Stroke = { id: strokeId(), points };
        if (this.label) stroke.part = this.label;
        const edit: Edit = { layer: this.layer, added: [stroke], removed: [] };
        this.history.record(edit);
        void this.commit(edit);
      } else if (this.erasing && ev.pointerId === this.erasing.pointerId && this.layer) {
        const removed = this.erasing.removed;
        this.erasing = null;
        if (removed.length) {
          const edit: Edit = { layer: this.layer, added: [], removed };
          this.history.record(edit);
          void this.commit(edit);
        }
      }
      this.updateButtons();
    };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
  }

  private eraseAt(p: Point) {
    if (!this.erasing || !this.layer) return;
    const r = this.hitRadius();
    for (const s of this.strokes(this.layer)) {
      if (!s.id || this.erasing.removed.includes(s)) continue;
      if (hits(s, [p[0], p[1]], r)) {
        this.erasing.removed.push(s);
        this.pending.erase(this.layer, s.id);
      }
    }
    this.redraw();
  }

  /** How near a stroke the pointer must be to touch it: 12 screen pixels, in drawing space. */
  private hitRadius(): number {
    return Math.max(6, (12 * CANVAS_WIDTH) / Math.max(1, this.sketch.getBoundingClientRect().width));
  }

  /** Gives the stroke under the pointer the chosen part label (or clears it): a new stroke for the old. */
  private labelAt(p: Point) {
    if (!this.layer) return;
    const target = this.strokes(this.layer).find((s) => hits(s, [p[0], p[1]], this.hitRadius()));
    if (!target || (target.part ?? "") === this.label) return;
    const relabelled: Stroke = { id: strokeId(), points: target.points };
    if (this.label) relabelled.part = this.label;
    const edit: Edit = { layer: this.layer, added: [relabelled], removed: [target] };
    this.history.record(edit);
    void this.commit(edit);
    this.updateButtons();
  }

  private undo() {
    const e = this.history.undo();
    if (e) void this.commit(e);
    this.updateButtons();
  }

  private redo() {
    const e = this.history.redo();
    if (e) void this.commit(e);
    this.updateButtons();
  }

  private setTool(t: Tool) {
    this.tool = t;
    for (const [k, b] of Object.entries(this.toolButtons)) b.setAttribute("aria-pressed", String(k === t));
    this.sketch.dataset.tool = t;
  }

  private updateButtons() {
    this.undoButton.disabled = !this.history.canUndo;
    this.redoButton.disabled = !this.history.canRedo;
  }

  private updateSpinner() {
    // Hidden by visibility, so the toolbar never reflows (and the drawing never moves) mid-stroke.
    const busy = this.awaiting || this.estimating.size > 0;
    this.spinner.classList.toggle("idle", !busy);
    this.spinner.dataset.busy = String(busy);
  }

  private onKey(ev: KeyboardEvent) {
    if (isTyping(ev.target)) return;
    const mod = ev.ctrlKey || ev.metaKey;
    if (mod && ev.key.toLowerCase() === "z") {
      ev.preventDefault();
      if (ev.shiftKey) this.redo();
      else this.undo();
    } else if (mod && ev.key.toLowerCase() === "y") {
      ev.preventDefault();
      this.redo();
    } else if (!mod && (ev.key === "b" || ev.key === "p")) this.setTool("pen");
    else if (!mod && ev.key === "e") this.setTool("eraser");
    else if (!mod && ev.key === "l") this.setTool("label");
    else if (!mod && ev.key === "m") document.body.classList.toggle("drawer-open");
    else if (ev.key === "Escape") this.close(true);
    else if (ev.key === "ArrowLeft") this.step(-1);
    else if (ev.key === "ArrowRight") this.step(1);
    else if (!mod && /^[1-9]$/.test(ev.key)) {
      const c = this.ctx.characters[Number(ev.key) - 1];
      if (c) {
        this.layer = c.id;
        this.refresh();
      }
    }
  }

  private step(d: number) {
    const panels = this.ctx.state.orderedPanels();
    const i = panels.findIndex((p) => p.id === this.panelId);
    const next = panels[i + d];
    if (next) this.ctx.openPanel(next.id);
  }

  private saveField(name: string, body: () => Record<string, unknown> | null) {
    window.clearTimeout(this.saveTimers.get(name));
    this.saveTimers.set(
      name,
      window.setTimeout(() => {
        const b = body();
        if (b) void this.ctx.send({ kind: "panel.update", id: this.panelId, ...b });
      }, 400),
    );
  }

  private async loadHistory() {
    try {
      const page = await api<{ items: { from_status_id: string | null; to_status_id: string | null; user_id: string | null; comment: string; created_at: string }[] }>(
        "GET",
        `/panels/${this.panelId}/status-history?limit=20`,
      );
      clear(this.historyBox);
      const status = (id: string | null) => this.ctx.statuses.find((s) => s.id === id);
      const who = (id: string | null) => this.ctx.members.find((m) => m.user_id === id)?.name ?? "someone";
      for (const c of page.items) {
        const from = status(c.from_status_id);
        const to = status(c.to_status_id);
        this.historyBox.append(
          h("li", { title: c.created_at },
            `${new Date(c.created_at).toLocaleString()} · ${who(c.user_id)}: `,
            h("span", { class: "dot", style: { background: from?.color ?? "#ccc" } }), from?.name ?? "none", " → ",
            h("span", { class: "dot", style: { background: to?.color ?? "#ccc" } }), to?.name ?? "none",
            c.comment ? ` — ${c.comment}` : ""),
        );
      }
      if (!page.items.length) this.historyBox.append(h("li", { class: "muted" }, "No changes yet."));
    } catch {
      /* shown on the next change */
    }
  }

  private async flip(part: string) {
    if (!this.layer) return;
    try {
      await api("POST", `/panels/${this.panelId}/figures/${this.layer}/flip`, { part });
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  // ---- rendering ------------------------------------------------------------------------

  /** Everything again from the board's state (called on every change). */
  refresh(): void {
    const panel = this.panel;
    if (!panel) {
      if (!this.ctx.state.loaded) return;
      toast("This panel was deleted.", "error");
      this.close(true);
      return;
    }
    const panels = this.ctx.state.orderedPanels();
    const index = panels.findIndex((p) => p.id === this.panelId);
    this.shot.textContent = `Shot ${index + 1} of ${panels.length}`;
    for (const [k, el] of Object.entries(this.fields)) {
      const v = (panel as unknown as Record<string, string>)[k] ?? "";
      if (document.activeElement !== el && el.value !== v) el.value = v;
    }
    const secs = String(Math.round((panel.duration_frames / this.ctx.project.fps) * 10) / 10);
    if (document.activeElement !== this.duration && this.duration.value !== secs) this.duration.value = secs;
    if (panel.status_id) this.status.value = panel.status_id;
    const [pan, tilt] = quatToYawPitch(panel.camera.orientation);
    const cam = { x: panel.camera.position[0], y: panel.camera.position[1], z: panel.camera.position[2], pan, tilt, fov: panel.camera.fov_y_deg };
    for (const [k, el] of Object.entries(this.cameraFields)) {
      const v = String(Math.round(cam[k as keyof typeof cam] * 100) / 100);
      if (document.activeElement !== el && el.value !== v) el.value = v;
    }
    const key = `${panel.status_id}@${panel.updated_at}`;
    if (key !== this.historyFor) {
      this.historyFor = key;
      void this.loadHistory();
    }
    if (!this.layer && this.ctx.characters.length) this.layer = this.ctx.characters[0].id;
    this.renderLayers();
    this.timeline.refresh();
    this.redraw();
    this.renderAlternatives();
    this.render3d();
    this.updateButtons();
    this.setTool(this.tool);
  }

  private renderLayers() {
    clear(this.layersBox);
    this.ctx.characters.forEach((c, i) => {
      const n = this.strokes(c.id).length;
      const f = this.ctx.state.figure(this.panelId, c.id);
      this.layersBox.append(
        h("li", { class: c.id === this.layer ? "active" : "", "data-character": c.id },
          h("button", { class: "layer", onclick: () => ((this.layer = c.id), this.refresh()), title: `Draw ${c.name} (${i + 1})` },
            h("span", { class: "swatch", style: { background: c.color } }), c.name,
            h("span", { class: "muted" }, ` ${n} stroke${n === 1 ? "" : "s"}${this.unread.has(c.id) ? " · not read" : f?.pose ? " · posed" : ""}`))),
      );
    });
    this.renderBuild();
  }

  /** The active character's build, which its figures are read on, and reading it from its drawings. */
  private renderBuild() {
    clear(this.buildBox);
    const c = this.ctx.characters.find((x) => x.id === this.layer);
    if (!c) return;
    this.buildBox.append(
      h("span", { class: "muted", "data-testid": "height-text", title: `${c.name}'s figures are read at this height: the drawing says where a figure is on the panel, its height how far from the camera` }, `${c.proportions.height_m.toFixed(2)} m`),
      h("span", { class: "muted", "data-testid": "build-text", title: `${c.name}'s figures are read on this build` }, describeBuild(c.proportions)));
    if (!this.ctx.canEdit) return;
    this.buildBox.append(
      h("button", {
        class: "small",
        disabled: this.readingBuild,
        title: `Read ${c.name}'s build (the lengths of the bones, the widths of the shoulders and hips) from the drawings on every panel; the figures are then read again on it`,
        onclick: () => void this.readBuild(c),
      }, this.readingBuild ? "Reading…" : "Read from drawings"),
    );
    this.buildBox.append(h("button", { class: "small", "aria-expanded": String(this.editingBuild), title: `Set ${c.name}'s height, and the build by hand, each measure as a percentage of the typical body's`, onclick: () => ((this.editingBuild = !this.editingBuild), this.renderBuild()) }, "Edit"));
    if (!this.editingBuild) this.buildFormFor = null;
    else {
      if (this.buildFormFor?.id !== c.id) this.buildFormFor = { id: c.id, form: this.buildForm(c) };
      this.buildBox.append(this.buildFormFor.form);
    }
    if (c.proportions.body)
      this.buildBox.append(
        h("button", {
          class: "small",
          title: `Read ${c.name}'s figures on the library's typical body again`,
          onclick: () => void api("PATCH", `/characters/${c.id}`, { proportions: { ...c.proportions, body: null } }).then(() => this.ctx.refreshCharacters()).then(() => this.refresh(), (e) => toast(describe(e), "error")),
        }, "Typical"),
      );
  }

  /** The build by hand: each measure as a percentage of the typical body's (50–200). */
  private buildForm(c: Character): HTMLElement {
    const now = c.proportions.body;
    const factors = BODY_MEASURES.map((m) =>
      now?.[m] ?? (m === "upper_arm" || m === "forearm" ? c.proportions.arm_scale : m === "thigh" || m === "shin" ? c.proportions.leg_scale : 1));
    const shown = factors.map((f) => String(Math.round(f * 100)));
    const inputs = BODY_MEASURES.map((m, i) =>
      [m, h("input", { type: "number", min: "50", max: "200", step: "1", required: true, name: `build-${m}`, "aria-label": `${m.replace(/_/g, " ")} (% of the typical body's)`, value: shown[i] })] as const);
    const height = c.proportions.height_m.toFixed(2);
    const heightInput = h("input", { type: "number", min: "0.3", max: "3", step: "0.01", required: true, name: "height", "aria-label": "height (m)", value: height });
    const form = h("form", { class: "build-form", "data-testid": "build-form" },
      h("label", {}, "height (m)", heightInput),
      ...inputs.map(([m, el]) => h("label", {}, m.replace(/_/g, " "), el)),
      h("button", { type: "submit", class: "small primary" }, "Save"));
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      // A measure left as shown keeps its exact factor (the form rounds to whole percentages).
      const body = Object.fromEntries(inputs.map(([m, el], i) => [m, el.value === shown[i] ? factors[i] : Number(el.value) / 100])) as Record<BodyMeasure, number>;
      const height_m = heightInput.value === height ? c.proportions.height_m : Number(heightInput.value);
      void api("PATCH", `/characters/${c.id}`, { proportions: { ...c.proportions, height_m, body } })
        .then(() => this.ctx.refreshCharacters())
        .then(() => ((this.editingBuild = false), this.refresh()), (e) => toast(describe(e), "error"));
    });
    return form;
  }

  /** Reads a character's build from its drawings (a job) and waits for it. */
  private async readBuild(c: Character) {
    this.readingBuild = true;
    this.renderBuild();
    try {
      const job = await api<Job>("POST", `/characters/${c.id}/read-body`);
      for (let i = 0; ; i++) {
        const j = await api<Job>("GET", `/jobs/${job.id}`);
        if (j.state === "succeeded") {
          await this.ctx.refreshCharacters();
          const now = this.ctx.characters.find((x) => x.id === c.id);
          const drawings = (j.result as { drawings?: number } | null)?.drawings ?? 0;
          toast(`${c.name}'s build, read from ${drawings} drawing${drawings === 1 ? "" : "s"}: ${now ? describeBuild(now.proportions) : "stored"}`);
          break;
        }
        if (j.state === "failed" || j.state === "cancelled") throw new Error(j.error ?? "the build could not be read");
        if (i > 600) throw new Error("reading the build is taking too long; try again later");
        await new Promise((r) => setTimeout(r, 250));
      }
    } catch (e) {
      toast(describe(e), "error");
    } finally {
      this.readingBuild = false;
      this.refresh();
    }
  }

  private redraw() {
    const g = this.sketch.getContext("2d");
    if (!g) return;
    g.fillStyle = "#fff";
    g.fillRect(0, 0, CANVAS_WIDTH, CANVAS_HEIGHT);
    // Thirds, as a faint guide.
    g.strokeStyle = "#eef0f4";
    g.lineWidth = 1;
    for (const x of [CANVAS_WIDTH / 3, (2 * CANVAS_WIDTH) / 3]) (g.beginPath(), g.moveTo(x, 0), g.lineTo(x, CANVAS_HEIGHT), g.stroke());
    for (const y of [CANVAS_HEIGHT / 3, (2 * CANVAS_HEIGHT) / 3]) (g.beginPath(), g.moveTo(0, y), g.lineTo(CANVAS_WIDTH, y), g.stroke());
    let total = 0;
    for (const c of this.ctx.characters) {
      const strokes = this.strokes(c.id);
      total += strokes.length;
      const erased = this.erasing?.removed ?? [];
      drawStrokes(g, strokes.filter((s) => !erased.includes(s)), c.color, 1, 3.5, c.id === this.layer ? 1 : 0.35);
      if (c.id === this.layer) {
        // Labelled strokes say which part they are.
        g.save();
        g.font = "13px system-ui, sans-serif";
        g.fillStyle = "#5a6072";
        for (const st of strokes) {
          if (!st.part || !st.points.length) continue;
          const mid = st.points[Math.floor(st.points.length / 2)];
          g.fillText(st.part.replace(/_/g, " "), mid[0] + 8, mid[1] - 6);
        }
        g.restore();
      }
    }
    if (this.drawing && this.layer) {
      const color = this.ctx.characters.find((c) => c.id === this.layer)?.color ?? "#000";
      drawStrokes(g, [{ points: this.drawing.points }], color, 1, 3.5);
    }
    this.sketch.dataset.strokes = String(total);
  }

  private figureFor(c: Character): JointedFigure {
    let f = this.figures.get(c.id);
    if (!f) {
      f = new JointedFigure(c.color);
      this.figures.set(c.id, f);
      this.scene.add(f.group);
    }
    return f;
  }

  private render3d() {
    cancelAnimationFrame(this.raf);
    this.raf = requestAnimationFrame(() => this.draw3d());
  }

  private draw3d() {
    const panel = this.panel;
    if (!panel || !this.glRenderer || !this.orbitRenderer) return;
    let posed = 0;
    let lowest = Infinity;
    let focus: [number, number, number] | null = null;
    for (const c of this.ctx.characters) {
      const fig = this.ctx.state.figure(this.panelId, c.id);
      const joints = fig?.pose?.joints ?? null;
      this.figureFor(c).set(joints, inferredBones(fig?.pose?.inferred));
      if (joints) {
        posed++;
        for (const j of ["ankle_l", "ankle_r"]) lowest = Math.min(lowest, joints[j]?.[1] ?? Infinity);
        if (c.id === this.layer || !focus) focus = centroid(joints);
        if (c.id === this.layer) this.info.textContent = poseSummary(fig?.pose ?? null);
      }
    }
    if (!posed) this.info.textContent = "";
    this.gl.dataset.posed = String(posed);
    this.preview.group.visible = false;
    // The panel camera: the estimate is in its space, so this view lines up with the drawing.
    const rect = this.sketch.getBoundingClientRect();
    if (rect.width > 0) this.glRenderer.setSize(rect.width, rect.height, false);
    this.camView.fov = panel.camera.fov_y_deg;
    this.camView.aspect = CANVAS_WIDTH / CANVAS_HEIGHT;
    this.camView.updateProjectionMatrix();
    this.grid.visible = false;
    this.glRenderer.render(this.scene, this.camView);
    // The orbiting view, aimed at the active figure: again whenever the figure has moved away from
    // where the view looks (a first estimate from a head alone can sit far off).
    if (focus && this.controls) {
      const t = this.controls.target;
      const moved = Math.hypot(t.x - focus[0], t.y - focus[1], t.z - focus[2]);
      if (!this.aimed || moved > 1) {
        const offset = this.aimed ? this.orbitCam.position.clone().sub(t) : new THREE.Vector3(2.2, 0.8, 2.2);
        this.controls.target.set(...focus);
        this.orbitCam.position.set(focus[0] + offset.x, focus[1] + offset.y, focus[2] + offset.z);
        this.controls.update();
        this.aimed = true;
      }
    }
    if (Number.isFinite(lowest)) {
      this.grid.position.set(focus?.[0] ?? 0, lowest - 0.03, focus?.[2] ?? -3);
      this.grid.visible = true;
    }
    this.orbitRenderer.render(this.scene, this.orbitCam);
    this.grid.visible = false;
  }

  private renderAlternatives() {
    clear(this.altsBox);
    const fig = this.layer ? this.ctx.state.figure(this.panelId, this.layer) : undefined;
    const alts = fig?.alternatives ?? [];
    if (!alts.length) {
      this.altsBox.append(h("p", { class: "muted" }, fig?.strokes.length ? "Waiting for the estimate…" : "Draw a stick figure: head, body, arms and legs."));
      return;
    }
    const color = this.ctx.characters.find((c) => c.id === this.layer)?.color ?? "#888";
    const side = new THREE.PerspectiveCamera(40, 4 / 3, 0.02, 200);
    alts.slice(0, 6).forEach((alt, i) => {
      const canvas = h("canvas", { width: 120, height: 90 });
      const button = h("button", { class: `alt ${i === fig?.chosen ? "chosen" : ""}`, title: readingTitle(alt, i), "data-index": i,
        onclick: () => this.layer && void this.ctx.send({ kind: "figure.choose", panel_id: this.panelId, character_id: this.layer, index: i }), disabled: !this.ctx.canEdit },
        canvas, h("span", {}, i === fig?.chosen ? "chosen" : `#${i + 1}`));
      this.altsBox.append(button);
      // Rendered from the side, where readings that look alike from the camera differ.
      requestAnimationFrame(() => {
        if (!this.orbitRenderer) return;
        const c = centroid(alt.joints);
        side.position.set(c[0] + 3, c[1] + 0.4, c[2] + 0.6);
        side.lookAt(c[0], c[1], c[2]);
        const hidden = [...this.figures.values()].map((f) => [f, f.group.visible] as const);
        for (const [f] of hidden) f.group.visible = false;
        this.preview.setColor(color);
        this.preview.set(alt.joints, inferredBones(alt.inferred));
        this.orbitRenderer.render(this.scene, side);
        canvas.getContext("2d")?.drawImage(this.orbit, 0, 0, 120, 90);
        this.preview.group.visible = false;
        for (const [f, v] of hidden) f.group.visible = v;
        this.render3d();
      });
    });
  }
}

function hslToHex(hue: number, s: number, l: number): string {
  const c = new THREE.Color().setHSL(hue / 360, s / 100, l / 100);
  return `#${c.getHexString()}`;
}

