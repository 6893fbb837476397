// The notification inbox in the header: unread count, the list, marking read.

import { api } from "../api";
import { h, clear } from "../dom";
import type { Notification, Page } from "../model";

export class Inbox {
  readonly button: HTMLButtonElement;
  readonly panel: HTMLElement;
  private badge: HTMLElement;
  private list: HTMLElement;
  private timer: number | undefined;

  constructor(private go: (path: string) => void) {
    this.badge = h("span", { class: "badge", hidden: true, "data-testid": "unread" }, "0");
    this.button = h("button", { class: "inbox-button", title: "Notifications", "aria-label": "Notifications", onclick: () => void this.toggle() }, "Inbox", this.badge);
    this.list = h("ul", { class: "notifications" });
    this.panel = h("div", { class: "inbox", hidden: true, "data-testid": "inbox" },
      h("div", { class: "inbox-head" }, h("strong", {}, "Notifications"), h("button", { class: "link", onclick: () => void this.markAll() }, "Mark all read")),
      this.list);
  }

  start(): void {
    void this.refresh();
    window.clearInterval(this.timer);
    this.timer = window.setInterval(() => void this.refresh(), 15000);
  }

  async refresh(): Promise<void> {
    try {
      const { unread } = await api<{ unread: number }>("GET", "/notifications/unread-count");
      this.badge.textContent = String(unread);
      this.badge.hidden = unread === 0;
      if (!this.panel.hidden) await this.load();
    } catch {
      /* signed out or offline: try again later */
    }
  }

  private async toggle() {
    this.panel.hidden = !this.panel.hidden;
    if (!this.panel.hidden) await this.load();
  }

  private async load() {
    const page = await api<Page<Notification>>("GET", "/notifications?limit=50");
    clear(this.list);
    if (!page.items.length) this.list.append(h("li", { class: "muted" }, "Nothing yet."));
    for (const n of page.items) {
      const m = n.message;
      this.list.append(
        h("li", { class: n.read_at ? "read" : "unread" },
          h("button", { class: "link", onclick: async () => {
            await api("POST", "/notifications/read", { ids: [n.id] }).catch(() => undefined);
            this.panel.hidden = true;
            void this.refresh();
            this.go(m.panel_id ? `/storyboards/${m.storyboard_id}/panels/${m.panel_id}` : `/storyboards/${m.storyboard_id}`);
          } },
            h("strong", {}, `${m.author_name ?? "Someone"} ${n.reason === "mention" ? "mentioned you" : "replied"}`),
            h("span", { class: "muted" }, ` · ${new Date(n.created_at).toLocaleString()}`),
            h("p", {}, m.body.length > 140 ? `${m.body.slice(0, 140)}…` : m.body))),
      );
    }
  }

  private async markAll() {
    await api("POST", "/notifications/read", {}).catch(() => undefined);
    await this.refresh();
    await this.load();
  }
}
