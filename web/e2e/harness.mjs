// @ts-check
// What the browser tests need: the real server (the binary, on a fresh SQLite database, serving
// the built client), a real SMTP server catching its mail, and Debian's Chromium driven by
// playwright-core (never a downloaded browser).

import { spawn } from "node:child_process";
import { mkdtempSync, existsSync, mkdirSync, rmSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
import { SMTPServer } from "smtp-server";
import { simpleParser } from "mailparser";

const here = dirname(fileURLToPath(import.meta.url));
export const repo = resolve(here, "../..");
export const shots = join(here, "screenshots");
export const CHROMIUM = process.env.EKONTE_CHROMIUM ?? "/usr/bin/chromium";

export function freePort() {
  return new Promise((res, rej) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const a = s.address();
      const port = typeof a === "object" && a ? a.port : 0;
      s.close(() => res(port));
    });
    s.on("error", rej);
  });
}

/** Whether the browser tests can run here; when not, why (a failure when CI=true). */
export function missing() {
  const bin = process.env.EKONTE_BIN ?? join(repo, "target/debug/ekonte");
  if (!existsSync(CHROMIUM)) return `no Chromium at ${CHROMIUM} (apt-get install chromium)`;
  if (!existsSync(bin)) return `no server binary at ${bin} (cargo build -p ekonte)`;
  if (!existsSync(join(repo, "web/dist/index.html"))) return "the client is not built (npm run build in web/)";
  return null;
}

/** An SMTP server that keeps every mail it receives, parsed. */
export async function startSmtp() {
  /** @type {any[]} */
  const mails = [];
  const server = new SMTPServer({
    authOptional: true,
    disabledCommands: ["STARTTLS"],
    logger: false,
    onData(stream, session, callback) {
      simpleParser(stream)
        .then((m) => {
          mails.push({ ...m, envelopeTo: session.envelope.rcptTo.map((r) => r.address) });
          callback();
        })
        .catch(callback);
    },
  });
  const port = await freePort();
  await new Promise((res) => server.listen(port, "127.0.0.1", () => res(undefined)));
  return { port, mails, close: () => new Promise((res) => server.close(() => res(undefined))) };
}

/** The ekonte binary serving the built client on a fresh SQLite database. */
export async function startServer(smtpPort) {
  const dir = mkdtempSync(join(tmpdir(), "ekonte-web-"));
  const port = await freePort();
  const bin = process.env.EKONTE_BIN ?? join(repo, "target/debug/ekonte");
  const args = ["serve", "--db", `sqlite://${join(dir, "e2e.db")}`, "--bind", `127.0.0.1:${port}`, "--web-dir", join(repo, "web/dist"), "--public-url", `http://127.0.0.1:${port}`, "--workers", "2", "--poll-ms", "50", "--backoff-ms", "200"];
  if (smtpPort) args.push("--smtp", `smtp://127.0.0.1:${smtpPort}`);
  const child = spawn(bin, args, { stdio: ["ignore", "pipe", "pipe"], env: { ...process.env, RUST_LOG: "warn" } });
  let log = "";
  child.stdout.on("data", (d) => (log += d));
  child.stderr.on("data", (d) => (log += d));
  const url = `http://127.0.0.1:${port}`;
  for (let i = 0; i < 300; i++) {
    try {
      const r = await fetch(`${url}/healthz`);
      if (r.ok) break;
    } catch {
      /* not up yet */
    }
    if (child.exitCode !== null) throw new Error(`the server exited: ${log}`);
    await new Promise((r) => setTimeout(r, 100));
  }
  return {
    url,
    log: () => log,
    async stop() {
      child.kill("SIGTERM");
      await new Promise((r) => child.once("exit", r));
      rmSync(dir, { recursive: true, force: true });
    },
  };
}

export async function startBrowser() {
  // playwright-core gives the browser a fresh profile directory of its own on every launch.
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: [
      "--no-sandbox",
      "--disable-gpu",
      "--enable-unsafe-swiftshader",
      "--use-angle=swiftshader",
      "--disable-quic",
      "--no-first-run",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
    ],
  });
  mkdirSync(shots, { recursive: true });
  return {
    browser,
    async close() {
      await browser.close();
    },
  };
}

/** A page that records console errors and uncaught exceptions (the tests expect none). */
export async function newPage(browser, viewport = { width: 1280, height: 720 }) {
  const context = await browser.newContext({ viewport });
  const page = await context.newPage();
  /** @type {string[]} */
  const errors = [];
  page.on("console", (m) => {
    if (m.type() === "error") errors.push(m.text());
  });
  page.on("pageerror", (e) => errors.push(String(e)));
  return { context, page, errors };
}

export async function waitFor(fn, what, timeoutMs = 5000, stepMs = 25) {
  const start = Date.now();
  let last;
  while (Date.now() - start < timeoutMs) {
    last = await fn();
    if (last) return { value: last, ms: Date.now() - start };
    await new Promise((r) => setTimeout(r, stepMs));
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}`);
}

/** A stick figure as an artist draws it, in the panel's 1280×720 drawing space. */
export function stickFigure(cx = 640, top = 150, scale = 1) {
  const s = (x, y) => [cx + x * scale, top + y * scale];
  const head = [];
  for (let i = 0; i <= 16; i++) {
    const t = (i / 16) * Math.PI * 2;
    head.push(s(28 * Math.cos(t), 28 + 28 * Math.sin(t)));
  }
  return [
    head,
    [s(0, 56), s(0, 120), s(0, 190)],
    [s(0, 70), s(-40, 130)],
    [s(-40, 130), s(-60, 195)],
    [s(0, 70), s(45, 125)],
    [s(45, 125), s(80, 170)],
    [s(0, 190), s(-30, 280)],
    [s(-30, 280), s(-35, 370)],
    [s(0, 190), s(30, 280)],
    [s(30, 280), s(45, 370)],
  ];
}

/** Draws strokes on the sketch canvas with synthesised pointer (mouse) events. */
export async function drawStrokes(page, strokes) {
  const canvas = page.locator("[data-testid=sketch]");
  // The pointer reaches only what is on screen (a stacked editor on a tablet scrolls).
  await canvas.scrollIntoViewIfNeeded();
  const box = await canvas.boundingBox();
  if (!box) throw new Error("no sketch canvas");
  const at = (p) => [box.x + (p[0] * box.width) / 1280, box.y + (p[1] * box.height) / 720];
  for (const stroke of strokes) {
    const [x0, y0] = at(stroke[0]);
    await page.mouse.move(x0, y0);
    await page.mouse.down();
    for (let i = 1; i < stroke.length; i++) {
      const [a, b] = [stroke[i - 1], stroke[i]];
      for (let k = 1; k <= 4; k++) {
        const [x, y] = at([a[0] + ((b[0] - a[0]) * k) / 4, a[1] + ((b[1] - a[1]) * k) / 4]);
        await page.mouse.move(x, y);
      }
    }
    await page.mouse.up();
  }
}

/** How many pixels of a canvas differ from its most common colour (a blank canvas has none). */
export function inkedPixels(page, selector) {
  return page.evaluate((sel) => {
    const src = /** @type {HTMLCanvasElement} */ (document.querySelector(sel));
    if (!src || !src.width) return 0;
    const c = document.createElement("canvas");
    c.width = 160;
    c.height = 90;
    const g = c.getContext("2d");
    if (!g) return 0;
    g.drawImage(src, 0, 0, 160, 90);
    const d = g.getImageData(0, 0, 160, 90).data;
    const first = `${d[0]},${d[1]},${d[2]},${d[3]}`;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (`${d[i]},${d[i + 1]},${d[i + 2]},${d[i + 3]}` !== first) n++;
    return n;
  }, selector);
}

export function canvasData(page, selector) {
  return page.evaluate((sel) => /** @type {HTMLCanvasElement} */ (document.querySelector(sel))?.toDataURL() ?? "", selector);
}
