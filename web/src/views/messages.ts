// The message board beside the storyboard: threads anchored to a panel (and a character and a
// frame), with a drawn annotation over the panel; replies; @mention completion; resolve and
// reopen; edit and delete by the author; mail to chosen members. Text is rendered as text.

import { all, api, describe } from "../api";
import { h, clear, toast, initials, personColor } from "../dom";
import { CANVAS_HEIGHT, CANVAS_WIDTH, type Message, type Stroke, type Point } from "../model";
import { drawStrokes, simplify } from "../sketch";
import { drawThumbnail, type BoardContext } from "./board";

/** The `@word` being typed at the caret, if any: its start and the text after `@`. */
export function mentionAt(text: string, caret: number): { start: number; query: string } | null {
  const before = text.slice(0, caret);
  const m = before.match(/(^|[^\w@.])@([\w.+-]*)$/);
  if (!m) return null;
  return { start: caret - m[2].length - 1, query: m[2] };
}

/** The handle a member is mentioned by: their name without spaces (the server also takes e-mails). */
export const handle = (name: string) => name.replace(/\s+/g, "");

const ANNOTATION_COLOR = "#e0245e";

export class MessageBoard {
  readonly element: HTMLElement;
  private list: HTMLElement;
  private compose: HTMLTextAreaElement;
  private suggestions: HTMLElement;
  private anchor: HTMLInputElement;
  private anchorLabel: HTMLElement;
  private annotation: Stroke[] = [];
  private annotationPreview: HTMLCanvasElement;
  private panelId: string | null = null;
  private filter: "open" | "all" = "open";
  private character: HTMLSelectElement;
  private frame: HTMLInputElement;
  /** A message to bring into view once it is loaded (the link in a mail names it). */
  private focus: string | null = new URLSearchParams(location.search).get("message");
  private replying: string | null = null;

  constructor(private ctx: BoardContext) {
    this.list = h("div", { class: "threads", "data-testid": "threads" });
    this.compose = h("textarea", { rows: 3, placeholder: "Write a message… (@ to mention someone)", "aria-label": "Message", maxlength: "10000" });
    this.suggestions = h("ul", { class: "suggestions", role: "listbox", hidden: true });
    this.anchor = h("input", { type: "checkbox", checked: true, "aria-label": "Anchor to the open panel" });
    this.anchorLabel = h("span", {}, "on the board");
    this.character = h("select", { "aria-label": "About which character" }, h("option", { value: "" }, "any character"),
      ...ctx.characters.map((c) => h("option", { value: c.id }, c.name)));
    this.frame = h("input", { type: "number", min: "0", step: "1", placeholder: "frame", "aria-label": "At which frame", class: "frame-input" });
    this.annotationPreview = h("canvas", { class: "annotation-preview", width: 160, height: 90, hidden: true });
    this.compose.addEventListener("input", () => this.suggest());
    this.compose.addEventListener("keydown", (ev) => this.suggestKeys(ev));
    const filter = h("select", { "aria-label": "Which threads" }, h("option", { value: "open" }, "Open threads"), h("option", { value: "all" }, "All threads"));
    filter.addEventListener("change", () => ((this.filter = filter.value as "open" | "all"), this.refresh()));
    const canWrite = ctx.canEdit;
    this.element = h("div", { class: "messages", "data-testid": "messages" },
      h("div", { class: "messages-head" }, h("h2", {}, "Messages"), filter),
      this.list,
      canWrite
        ? h("form", { class: "compose", onsubmit: (e: Event) => (e.preventDefault(), void this.send()) },
            h("div", { class: "compose-anchor" }, h("label", { class: "check" }, this.anchor, this.anchorLabel),
              this.character, this.frame,
              h("button", { type: "button", class: "small", onclick: () => this.drawAnnotation(), title: "Draw over the panel" }, "✎ Annotate"),
              this.annotationPreview),
            h("div", { class: "compose-box" }, this.compose, this.suggestions),
            h("button", { type: "submit", class: "primary" }, "Send"))
        : h("p", { class: "muted" }, "Viewers can read the board."),
    );
  }

  setPanel(panelId: string | null): void {
    this.panelId = panelId;
    this.refresh();
  }

  async load(): Promise<void> {
    try {
      const items = await all<Message>(`/storyboards/${this.ctx.storyboardId}/messages`);
      this.ctx.state.messages = new Map(items.map((m) => [m.id, m]));
      this.refresh();
    } catch {
      /* shown again on the next change */
    }
  }

  refresh(): void {
    const panels = this.ctx.state.orderedPanels();
    const shot = (id: string | null) => (id ? panels.findIndex((p) => p.id === id) + 1 : 0);
    this.anchorLabel.textContent = this.panelId ? `on shot ${shot(this.panelId)}` : "on the board";
    this.anchor.disabled = !this.panelId;
    this.character.disabled = this.frame.disabled = !this.panelId;
    clear(this.list);
    const threads = this.ctx.state.threads().filter((t) => this.filter === "all" || !t.root.resolved_at);
    if (!threads.length) this.list.append(h("p", { class: "muted" }, this.filter === "open" ? "No open threads." : "No messages yet."));
    for (const t of threads) {
      const el = h("article", { class: `thread ${t.root.resolved_at ? "resolved" : ""} ${t.root.panel_id && t.root.panel_id === this.panelId ? "here" : ""}`, "data-message-id": t.root.id },
        this.message(t.root, shot(t.root.panel_id)),
        ...t.replies.map((r) => this.message(r, 0)),
        h("div", { class: "thread-actions" },
          this.ctx.canEdit ? h("button", { class: "link", onclick: () => this.startReply(t.root.id) }, "Reply") : null,
          this.ctx.canEdit
            ? t.root.resolved_at
              ? h("button", { class: "link", onclick: () => void this.act("reopen", t.root.id) }, "Reopen")
              : h("button", { class: "link", onclick: () => void this.act("resolve", t.root.id) }, "Resolve")
            : null,
          this.ctx.canEdit ? h("button", { class: "link", onclick: () => void this.mail(t.root) }, "Mail…") : null,
        ),
      );
      this.list.append(el);
      if (this.focus && (t.root.id === this.focus || t.replies.some((r) => r.id === this.focus))) {
        this.focus = null;
        el.classList.add("focused");
        document.body.classList.add("drawer-open");
        requestAnimationFrame(() => el.scrollIntoView({ block: "center" }));
      }
    }
  }

  private message(m: Message, shot: number): HTMLElement {
    const mine = m.author_id === this.ctx.app.user.id;
    const panel = m.panel_id ? this.ctx.state.panels.get(m.panel_id) : undefined;
    let thumb: HTMLCanvasElement | null = null;
    if (panel && (m.annotation.length || !m.parent_id)) {
      thumb = h("canvas", { class: "annotation-thumb", width: 192, height: 108, title: "Open the panel" });
      drawThumbnail(thumb, this.ctx, panel);
      const g = thumb.getContext("2d");
      if (g) drawStrokes(g, m.annotation, ANNOTATION_COLOR, 192 / CANVAS_WIDTH, 4);
      thumb.addEventListener("click", () => this.ctx.openPanel(panel.id));
    }
    const body = h("p", { class: "body" }, m.deleted_at ? "(deleted)" : m.body);
    return h("div", { class: "message", "data-id": m.id },
      h("div", { class: "meta" },
        h("span", { class: "avatar small", style: { background: personColor(m.author_id ?? "") } }, initials(m.author_name ?? "?")),
        h("strong", {}, m.author_name ?? "someone"),
        shot
          ? h("span", { class: "muted" },
              ` · shot ${shot}${m.character_id ? ` · ${this.ctx.characters.find((c) => c.id === m.character_id)?.name ?? "a character"}` : ""}${m.frame !== null ? ` · frame ${m.frame}` : ""}`)
          : null,
        h("span", { class: "muted", title: m.created_at }, ` · ${new Date(m.created_at).toLocaleString()}`),
        m.edited_at ? h("span", { class: "muted" }, " (edited)") : null,
        mine && !m.deleted_at
          ? h("span", { class: "own" },
              h("button", { class: "link", onclick: () => void this.edit(m) }, "Edit"),
              h("button", { class: "link danger", onclick: () => void this.remove(m) }, "Delete"))
          : null),
      body,
      thumb,
    );
  }

  private startReply(id: string) {
    this.replying = id;
    this.compose.placeholder = "Write a reply…";
    this.compose.focus();
  }

  private async send() {
    const body = this.compose.value.trim();
    if (!body) return;
    const req: Record<string, unknown> = { body };
    if (this.replying) req.parent_id = this.replying;
    else if (this.anchor.checked && this.panelId) {
      req.panel_id = this.panelId;
      if (this.character.value) req.character_id = this.character.value;
      if (this.frame.value !== "" && Number(this.frame.value) >= 0) req.frame = Math.round(Number(this.frame.value));
    }
    if (this.annotation.length) {
      req.annotation = this.annotation.map((s) => ({ points: s.points.map((p) => [p[0], p[1]]) }));
      if (!req.panel_id && this.panelId) req.panel_id = this.panelId;
    }
    try {
      const m = await api<Message & { notified: string[]; mail: unknown[] }>("POST", `/storyboards/${this.ctx.storyboardId}/messages`, req);
      this.ctx.state.messages.set(m.id, m);
      this.compose.value = "";
      this.annotation = [];
      this.annotationPreview.hidden = true;
      this.replying = null;
      this.compose.placeholder = "Write a message… (@ to mention someone)";
      if (m.notified.length) toast(`Notified ${m.notified.length} member${m.notified.length === 1 ? "" : "s"}`);
      this.refresh();
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private async act(what: "resolve" | "reopen", id: string) {
    try {
      const m = await api<Message>("POST", `/messages/${id}/${what}`);
      this.ctx.state.messages.set(m.id, m);
      this.refresh();
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private async edit(m: Message) {
    const body = prompt("Edit your message", m.body);
    if (body === null || body === m.body) return;
    try {
      const updated = await api<Message>("PATCH", `/messages/${m.id}`, { body });
      this.ctx.state.messages.set(updated.id, updated);
      this.refresh();
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private async remove(m: Message) {
    if (!confirm("Delete this message?")) return;
    try {
      await api("DELETE", `/messages/${m.id}`);
      await this.load();
    } catch (e) {
      toast(describe(e), "error");
    }
  }

  private async mail(m: Message) {
    const box = h("form", { class: "modal-card" }, h("h3", {}, "Mail this thread to…"),
      ...this.ctx.members.filter((x) => x.user_id !== this.ctx.app.user.id).map((x) => h("label", { class: "check" }, h("input", { type: "checkbox", name: "to", value: x.user_id }), `${x.name} <${x.email}>`)),
      h("div", { class: "row" }, h("button", { type: "submit", class: "primary" }, "Send mail"), h("button", { type: "button", onclick: () => modal.remove() }, "Cancel")));
    const modal = h("div", { class: "modal" }, box);
    box.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const to = [...box.querySelectorAll<HTMLInputElement>("input[name=to]:checked")].map((i) => i.value);
      if (!to.length) return toast("Choose at least one member", "error");
      try {
        await api("POST", `/messages/${m.id}/mail`, { to });
        toast(`Mail queued for ${to.length} member${to.length === 1 ? "" : "s"}`);
        modal.remove();
      } catch (e) {
        toast(describe(e), "error");
      }
    });
    document.body.append(modal);
  }

  // ---- mention completion ---------------------------------------------------------------
  private matches: string[] = [];
  private selected = 0;

  private suggest() {
    const at = mentionAt(this.compose.value, this.compose.selectionStart ?? 0);
    clear(this.suggestions);
    if (!at) {
      this.suggestions.hidden = true;
      return;
    }
    const q = at.query.toLowerCase();
    this.matches = this.ctx.members
      .filter((m) => handle(m.name).toLowerCase().startsWith(q) || m.email.toLowerCase().startsWith(q) || m.name.toLowerCase().startsWith(q))
      .map((m) => handle(m.name))
      .slice(0, 6);
    this.selected = 0;
    this.suggestions.hidden = !this.matches.length;
    this.matches.forEach((name, i) =>
      this.suggestions.append(h("li", { role: "option", class: i === 0 ? "selected" : "", onmousedown: (e: Event) => (e.preventDefault(), this.complete(name)) }, `@${name}`)),
    );
  }

  private suggestKeys(ev: KeyboardEvent) {
    if (this.suggestions.hidden) {
      if (ev.key === "Enter" && (ev.ctrlKey || ev.metaKey)) void this.send();
      return;
    }
    if (ev.key === "ArrowDown" || ev.key === "ArrowUp") {
      ev.preventDefault();
      this.selected = (this.selected + (ev.key === "ArrowDown" ? 1 : this.matches.length - 1)) % this.matches.length;
      [...this.suggestions.children].forEach((li, i) => li.classList.toggle("selected", i === this.selected));
    } else if (ev.key === "Enter" || ev.key === "Tab") {
      ev.preventDefault();
      this.complete(this.matches[this.selected]);
    } else if (ev.key === "Escape") this.suggestions.hidden = true;
  }

  private complete(name: string) {
    const caret = this.compose.selectionStart ?? 0;
    const at = mentionAt(this.compose.value, caret);
    if (!at) return;
    const v = this.compose.value;
    this.compose.value = `${v.slice(0, at.start)}@${name} ${v.slice(caret)}`;
    const pos = at.start + name.length + 2;
    this.compose.setSelectionRange(pos, pos);
    this.suggestions.hidden = true;
    this.compose.focus();
  }

  // ---- annotation -----------------------------------------------------------------------
  private drawAnnotation() {
    const panel = this.panelId ? this.ctx.state.panels.get(this.panelId) : undefined;
    if (!panel) return toast("Open a panel to annotate it", "error");
    const canvas = h("canvas", { class: "annotate", width: CANVAS_WIDTH, height: CANVAS_HEIGHT, "data-testid": "annotate" });
    const background = h("canvas", { width: CANVAS_WIDTH, height: CANVAS_HEIGHT });
    drawThumbnail(background, this.ctx, panel);
    const strokes: Stroke[] = this.annotation.slice();
    let current: Point[] | null = null;
    const paint = () => {
      const g = canvas.getContext("2d");
      if (!g) return;
      g.drawImage(background, 0, 0);
      drawStrokes(g, current ? [...strokes, { points: current }] : strokes, ANNOTATION_COLOR, 1, 5);
    };
    const at = (ev: PointerEvent): Point => {
      const r = canvas.getBoundingClientRect();
      return [((ev.clientX - r.left) * CANVAS_WIDTH) / r.width, ((ev.clientY - r.top) * CANVAS_HEIGHT) / r.height];
    };
    canvas.addEventListener("pointerdown", (ev) => (canvas.setPointerCapture(ev.pointerId), (current = [at(ev)]), paint()));
    canvas.addEventListener("pointermove", (ev) => current && (current.push(at(ev)), paint()));
    canvas.addEventListener("pointerup", () => {
      if (current) strokes.push({ points: simplify(current, 1) });
      current = null;
      paint();
    });
    const modal = h("div", { class: "modal" },
      h("div", { class: "modal-card wide" }, h("h3", {}, "Draw your note over the panel"), canvas,
        h("div", { class: "row" },
          h("button", { class: "primary", onclick: () => {
            this.annotation = strokes;
            this.annotationPreview.hidden = !strokes.length;
            const g = this.annotationPreview.getContext("2d");
            if (g) (g.drawImage(canvas, 0, 0, 160, 90));
            modal.remove();
          } }, "Use annotation"),
          h("button", { onclick: () => (strokes.splice(0), paint()) }, "Clear"),
          h("button", { onclick: () => modal.remove() }, "Cancel"))));
    document.body.append(modal);
    paint();
  }
}
