// The live socket of one storyboard: operations out (each with its own id, kept until the server
// acknowledges it, and sent again after a reconnect under the same client id, so it applies once),
// changes, presence and job progress in.

import type { Change, Snapshot } from "./board";
import type { Job } from "./model";

export type Op = { kind: string; [field: string]: unknown };

export interface PresenceMember {
  client_id: string;
  user_id: string;
  panel_id: string | null;
}

/** How long after an acknowledgement its change may take to arrive before it counts as lost. */
const LOST_AFTER_MS = 3000;

export type ConnectionState = "connecting" | "live" | "offline";

export interface LiveHandlers {
  snapshot(s: Snapshot): void;
  change(c: Change): void;
  presence(members: PresenceMember[]): void;
  job(job: Job): void;
  reject(opId: string, code: string, reason: string, op: Op): void;
  state(state: ConnectionState, detail?: string): void;
  /** The server said this connection may not continue (e.g. removed from the project). */
  fatal(code: string, message: string): void;
}

interface Pending {
  op: Op;
  resolve: (revision: number) => void;
  reject: (e: Error) => void;
}

/**
 * Every revision of a storyboard reaches every client, in order (docs/realtime.md): a change
 * whose revision skips one means a push was lost on the way, and the client resumes from the last
 * revision it has rather than build on a hole.
 */
export class RevisionGate {
  private last: number | null = null;

  /** A snapshot (or a resume's start) at `revision`. */
  reset(revision: number): void {
    this.last = revision;
  }

  /** Whether a change at `revision` applies next, is one already had, or comes after a hole. */
  accept(revision: number): "apply" | "old" | "gap" {
    if (this.last === null) return "gap";
    if (revision <= this.last) return "old";
    if (revision > this.last + 1) return "gap";
    this.last = revision;
    return "apply";
  }

  /** Whether changes up to `revision` (an acknowledged one's) have all arrived. */
  has(revision: number): boolean {
    return this.last !== null && this.last >= revision;
  }
}

export class Live {
  private ws: WebSocket | null = null;
  private seq = 0;
  private readonly prefix = Math.random().toString(36).slice(2, 8);
  /** This tab's client id, sent on every (re)connect so re-sent operations apply only once. */
  private readonly tabId = `tab-${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 10)}`;
  private pending = new Map<string, Pending>();
  private revision: number | null = null;
  private clientId: string | null = null;
  private closed = false;
  private retry = 0;
  private panelId: string | null = null;
  private heartbeat: number | undefined;
  private readonly gate = new RevisionGate();
  /** The revision the current connection resumed from (null for a first connection). */
  private resumedFrom: number | null = null;
  state: ConnectionState = "connecting";

  constructor(
    private storyboardId: string,
    private handlers: LiveHandlers,
    private getRevision: () => number,
  ) {
    this.connect();
  }

  /** Operations sent but not acknowledged yet. */
  get unacknowledged(): number {
    return this.pending.size;
  }

  get myClientId(): string | null {
    return this.clientId;
  }

  send(op: Op): Promise<number> {
    const opId = `${this.prefix}-${++this.seq}`;
    return new Promise((resolve, reject) => {
      this.pending.set(opId, { op, resolve, reject });
      this.transmit(opId, op);
    });
  }

  setPanel(panelId: string | null): void {
    this.panelId = panelId;
    this.raw({ type: "presence", panel_id: panelId });
  }

  close(): void {
    this.closed = true;
    window.clearInterval(this.heartbeat);
    this.ws?.close();
  }

  /** Drops the connection as a network failure would (for trying resume by hand). */
  dropForTest(): void {
    this.ws?.close();
  }

  private transmit(opId: string, op: Op) {
    this.raw({ type: "op", op_id: opId, op });
  }

  private raw(msg: unknown) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(msg));
  }

  private setState(s: ConnectionState, detail?: string) {
    this.state = s;
    this.handlers.state(s, detail);
  }

  /** Drops the connection and connects again from the last revision held. */
  private resume() {
    const ws = this.ws;
    this.ws = null;
    ws?.close();
    window.clearInterval(this.heartbeat);
    this.setState("connecting");
    window.setTimeout(() => this.connect(), 0);
  }

  private connect() {
    if (this.closed) return;
    this.setState("connecting");
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const query = new URLSearchParams({ client_id: this.tabId });
    this.resumedFrom = null;
    if (this.revision !== null) {
      this.resumedFrom = this.getRevision();
      query.set("since", String(this.resumedFrom));
    }
    const ws = new WebSocket(`${proto}://${location.host}/api/v1/storyboards/${this.storyboardId}/live?${query}`);
    this.ws = ws;
    ws.onopen = () => {
      this.retry = 0;
      this.setState("live");
      if (this.panelId) this.raw({ type: "presence", panel_id: this.panelId });
      // Whatever was not acknowledged before the connection broke goes again, in order.
      for (const [opId, p] of this.pending) this.transmit(opId, p.op);
      window.clearInterval(this.heartbeat);
      this.heartbeat = window.setInterval(() => this.raw({ type: "ping" }), 15000);
    };
    ws.onmessage = (ev) => this.receive(String(ev.data));
    ws.onclose = () => {
      window.clearInterval(this.heartbeat);
      if (this.ws !== ws || this.closed) return;
      this.setState("offline", "reconnecting…");
      const delay = Math.min(5000, 250 * 2 ** this.retry++);
      window.setTimeout(() => this.connect(), delay);
    };
  }

  private receive(text: string) {
    let msg: { type: string; [k: string]: unknown };
    try {
      msg = JSON.parse(text);
    } catch {
      return;
    }
    switch (msg.type) {
      case "hello":
        this.clientId = String(msg.client_id);
        this.revision = Number(msg.revision);
        // A resume replays the changes after the revision asked for; a snapshot resets it.
        if (this.resumedFrom !== null) this.gate.reset(this.resumedFrom);
        break;
      case "snapshot":
        this.gate.reset(Number(msg.revision));
        this.handlers.snapshot(msg as unknown as Snapshot);
        break;
      case "change": {
        const verdict = this.gate.accept(Number(msg.revision));
        if (verdict === "gap") {
          this.resume();
          return;
        }
        if (verdict === "apply") this.handlers.change(msg as unknown as Change);
        break;
      }
      case "ack": {
        const p = this.pending.get(String(msg.op_id));
        if (p) {
          this.pending.delete(String(msg.op_id));
          p.resolve(Number(msg.revision));
        }
        // The change itself follows the acknowledgement at once; if it has not come in a while,
        // it was lost: resume.
        const rev = Number(msg.revision);
        const ws = this.ws;
        window.setTimeout(() => {
          if (this.ws === ws && ws?.readyState === WebSocket.OPEN && !this.gate.has(rev)) this.resume();
        }, LOST_AFTER_MS);
        break;
      }
      case "reject": {
        const id = String(msg.op_id);
        const p = this.pending.get(id);
        if (p) {
          this.pending.delete(id);
          this.handlers.reject(id, String(msg.code), String(msg.reason), p.op);
          p.reject(new Error(String(msg.reason)));
        }
        break;
      }
      case "presence":
        this.handlers.presence((msg.members as PresenceMember[]) ?? []);
        break;
      case "job":
        this.handlers.job(msg.job as Job);
        break;
      case "error":
        if (msg.code === "forbidden" || msg.code === "not_found") {
          this.closed = true;
          this.handlers.fatal(String(msg.code), String(msg.message));
        }
        break;
    }
  }
}
