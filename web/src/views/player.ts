// Playback: the storyboard's generated motion in 3D across its panels with their durations, each
// character in its colour, each panel seen from its camera; play, pause and a scrubber.

import * as THREE from "three";
import { api, ApiError, describe } from "../api";
import { h } from "../dom";
import { JointedFigure, figureScene, renderer } from "../figure3d";
import { forward } from "../kinematics";
import type { GeneratedMotion, Job, Panel, StoryboardProgress } from "../model";
import type { BoardContext } from "./board";

/** Which panel shows at a frame: panels follow one another with their durations. */
export function panelAt(panels: Panel[], frame: number): { panel: Panel; index: number; start: number } | null {
  let start = 0;
  for (let i = 0; i < panels.length; i++) {
    const d = panels[i].duration_frames;
    if (frame < start + d || i === panels.length - 1) return { panel: panels[i], index: i, start };
    start += d;
  }
  return null;
}

export class Player {
  readonly element: HTMLElement;
  private canvas: HTMLCanvasElement;
  private scrub: HTMLInputElement;
  private label: HTMLElement;
  private status: HTMLElement;
  private playButton: HTMLButtonElement;
  private renderer: THREE.WebGLRenderer | null = null;
  private scene = figureScene();
  private camera = new THREE.PerspectiveCamera(40, 16 / 9, 0.02, 500);
  private figures: { character: string; fig: JointedFigure; motion: GeneratedMotion["motion"]["characters"][number] }[] = [];
  private motion: GeneratedMotion | null = null;
  private frame = 0;
  private playing = false;
  private raf = 0;
  private last = 0;
  private keys = (ev: KeyboardEvent) => {
    if (ev.key === " ") {
      ev.preventDefault();
      this.toggle();
    } else if (ev.key === "Escape") this.close();
  };

  constructor(
    private ctx: BoardContext,
    private onClose: () => void,
  ) {
    this.canvas = h("canvas", { class: "player-canvas", "data-testid": "player-canvas", width: 1280, height: 720 });
    this.scrub = h("input", { type: "range", min: "0", max: "0", value: "0", step: "1", "aria-label": "Frame", class: "scrubber" });
    this.label = h("span", { class: "player-label", "data-testid": "player-label" }, "");
    this.status = h("span", { class: "muted", "data-testid": "player-status" }, "Loading motion…");
    this.playButton = h("button", { class: "primary", disabled: true, onclick: () => this.toggle(), title: "Play / pause (Space)" }, "▶ Play");
    this.scrub.addEventListener("input", () => {
      this.frame = Number(this.scrub.value);
      this.draw();
    });
    const ground = new THREE.GridHelper(40, 40, 0x8891a8, 0xcfd3dc);
    this.scene.add(ground);
    this.element = h("div", { class: "player", role: "dialog", "aria-label": "Player" },
      h("div", { class: "player-bar" }, this.playButton, this.scrub, this.label, this.status, h("div", { class: "spacer" }),
        h("button", { onclick: () => void this.regenerate(), title: "Generate the motion again from the current panels" }, "Regenerate"),
        h("button", { onclick: () => this.close(), title: "Close (Esc)" }, "Close")),
      h("div", { class: "player-stage" }, this.canvas),
    );
    window.addEventListener("keydown", this.keys);
  }

  async start(): Promise<void> {
    this.renderer = renderer(this.canvas, false);
    this.renderer.setClearColor(0xeef0f5, 1);
    try {
      let m: GeneratedMotion | null = null;
      // Only ask for a stored motion when the board says one was generated.
      const progress = await api<StoryboardProgress>("GET", `/storyboards/${this.ctx.storyboardId}/progress`);
      if (progress.motion > 0) {
        try {
          m = await api<GeneratedMotion>("GET", `/storyboards/${this.ctx.storyboardId}/motion`);
        } catch (e) {
          if (!(e instanceof ApiError && e.status === 404)) throw e;
        }
      }
      if (!m || m.revision < this.ctx.state.revision) m = await this.generate();
      if (m) this.load(m);
    } catch (e) {
      this.status.textContent = describe(e);
    }
  }

  private async regenerate() {
    this.pause();
    try {
      const m = await this.generate();
      if (m) this.load(m);
    } catch (e) {
      this.status.textContent = describe(e);
    }
  }

  /** Queues the storyboard's generation and waits for it (progress comes on the live socket). */
  private async generate(): Promise<GeneratedMotion | null> {
    this.status.textContent = "Generating motion…";
    const job = await api<Job>("POST", `/storyboards/${this.ctx.storyboardId}/motion`);
    const onJob = (j: Job) => {
      if (j.id === job.id) this.status.textContent = `Generating motion… ${Math.round(j.progress * 100)}%`;
    };
    this.ctx.onJob.push(onJob);
    try {
      for (let i = 0; i < 600; i++) {
        const j = await api<Job>("GET", `/jobs/${job.id}`);
        if (j.state === "succeeded") return await api<GeneratedMotion>("GET", `/storyboards/${this.ctx.storyboardId}/motion`);
        if (j.state === "failed" || j.state === "cancelled") throw new Error(`Generation failed: ${j.error ?? "unknown error"}`);
        await new Promise((r) => setTimeout(r, 250));
      }
      throw new Error("Generation is taking too long; try again later.");
    } finally {
      this.ctx.onJob = this.ctx.onJob.filter((f) => f !== onJob);
    }
  }

  private load(m: GeneratedMotion) {
    this.motion = m;
    for (const f of this.figures) this.scene.remove(f.fig.group);
    this.figures = m.motion.characters.map((cm) => {
      const color = this.ctx.characters.find((c) => c.id === cm.character)?.color ?? "#777";
      const fig = new JointedFigure(color, 0.04);
      this.scene.add(fig.group);
      return { character: cm.character, fig, motion: cm };
    });
    this.scrub.max = String(Math.max(0, m.frames - 1));
    this.frame = 0;
    this.playButton.disabled = false;
    this.status.textContent = m.motion.characters.length ? "" : "No figures are posed yet: draw on the panels first.";
    this.draw();
  }

  private toggle() {
    if (this.playing) this.pause();
    else this.play();
  }

  private play() {
    if (!this.motion) return;
    if (this.frame >= this.motion.frames - 1) this.frame = 0;
    this.playing = true;
    this.playButton.textContent = "❚❚ Pause";
    this.element.dataset.playing = "true";
    this.last = performance.now();
    const tick = (now: number) => {
      if (!this.playing || !this.motion) return;
      const advance = ((now - this.last) / 1000) * this.motion.fps;
      if (advance >= 1) {
        this.frame += Math.floor(advance);
        this.last += (Math.floor(advance) / this.motion.fps) * 1000;
        if (this.frame >= this.motion.frames) {
          this.frame = this.motion.frames - 1;
          this.draw();
          this.pause();
          return;
        }
        this.draw();
      }
      this.raf = requestAnimationFrame(tick);
    };
    this.raf = requestAnimationFrame(tick);
  }

  private pause() {
    this.playing = false;
    cancelAnimationFrame(this.raf);
    this.playButton.textContent = "▶ Play";
    this.element.dataset.playing = "false";
  }

  private draw() {
    if (!this.motion || !this.renderer) return;
    const panels = this.ctx.state.orderedPanels();
    const at = panelAt(panels, this.frame);
    for (const f of this.figures) {
      const m = f.motion.motion;
      const i = this.frame - m.first_frame;
      const pose = m.poses[Math.max(0, Math.min(m.poses.length - 1, i))];
      f.fig.set(pose && i >= 0 && i < m.poses.length + 1 ? forward(m.skeleton, pose) : null);
    }
    if (at) {
      const cam = at.panel.camera;
      this.camera.position.set(...cam.position);
      this.camera.quaternion.set(...cam.orientation);
      this.camera.fov = cam.fov_y_deg;
      this.camera.updateProjectionMatrix();
    }
    const secs = (this.frame / this.motion.fps).toFixed(2);
    this.label.textContent = `${at ? `Shot ${at.index + 1}` : ""} · frame ${this.frame + 1}/${this.motion.frames} · ${secs} s`;
    this.scrub.value = String(this.frame);
    this.canvas.dataset.frame = String(this.frame);
    this.renderer.render(this.scene, this.camera);
  }

  close(): void {
    this.pause();
    window.removeEventListener("keydown", this.keys);
    this.renderer?.dispose();
    this.element.remove();
    this.onClose();
  }
}
