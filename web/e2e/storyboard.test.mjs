// @ts-check
// The browser client in Debian's Chromium against the real server: an artist's whole session and
// two people working on one storyboard at once. Screenshots go to web/e2e/screenshots/.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import {
  missing, startServer, startSmtp, startBrowser, newPage, waitFor, stickFigure, drawStrokes, inkedPixels, canvasData, shots,
} from "./harness.mjs";

const why = missing();
if (why && process.env.CI === "true") throw new Error(`browser tests cannot run: ${why}`);

let server, smtp, chrome;
const stamp = Date.now();
const ann = { name: "Ann Artist", email: `ann${stamp}@example.com`, password: "storyboard1" };
const bob = { name: "Bob Animator", email: `bob${stamp}@example.com`, password: "storyboard2" };

before(async () => {
  if (why) return;
  smtp = await startSmtp();
  server = await startServer(smtp.port);
  chrome = await startBrowser();
});

after(async () => {
  await chrome?.close();
  await server?.stop();
  await smtp?.close();
});

async function signUp(page, who) {
  await page.goto(`${server.url}/signup`);
  await page.fill("input[name=name]", who.name);
  await page.fill("input[name=email]", who.email);
  await page.fill("input[name=password]", who.password);
  await page.click("button[type=submit]");
  await page.waitForSelector("text=Projects");
}

const cardIds = (page) => page.$$eval(".grid .card", (cards) => cards.map((c) => /** @type {HTMLElement} */ (c).dataset.panelId));

test("the storyboard, end to end, for two people", { skip: why ?? false, timeout: 180_000 }, async () => {
  const a = await newPage(chrome.browser);
  const b = await newPage(chrome.browser);
  const pa = a.page;
  const pb = b.page;
  try {
    await artistsSession(a, b);
  } catch (e) {
    await pa.screenshot({ path: join(shots, "failure-ann.png") }).catch(() => undefined);
    await pb.screenshot({ path: join(shots, "failure-bob.png") }).catch(() => undefined);
    console.log("Ann's console:", a.errors, "Bob's console:", b.errors);
    throw e;
  }
});

async function artistsSession(a, b) {
  const pa = a.page;
  const pb = b.page;

  // Sign up both; Ann makes a project and a storyboard and adds Bob.
  await signUp(pa, ann);
  await signUp(pb, bob);
  await pa.fill("input[name=project-name]", "Short film");
  await pa.click("text=Create project");
  await pa.waitForSelector("h1:has-text('Short film')");
  await pa.fill("input[name=email]", bob.email);
  await pa.click("text=Add member");
  await pa.waitForSelector(`td:has-text('${bob.email}')`);
  // Owners add statuses and set their flags.
  await pa.fill("input[name=status-name]", "Layout");
  await pa.click("text=Add status");
  await pa.waitForSelector("input[aria-label='Layout is wip']");
  await pa.check("input[aria-label='Layout is wip']");
  await waitFor(async () => {
    const project = new URL(pa.url()).pathname.split("/")[2];
    const list = await pa.evaluate(async (p) => (await (await fetch(`/api/v1/projects/${p}/statuses`)).json()).items, project);
    return list.find((x) => x.name === "Layout" && x.is_wip);
  }, "the new status, flagged work in progress", 3000);
  await pa.screenshot({ path: join(shots, "00-project.png"), fullPage: true });
  await pa.fill("input[name=storyboard-title]", "Opening");
  await pa.click("text=Create storyboard");
  await pa.waitForSelector(".connection.live");

  // Three panels.
  for (let i = 0; i < 3; i++) await pa.click(".add-panel");
  await waitFor(async () => (await cardIds(pa)).length === 3, "three panel cards");
  const [p1, p2, p3] = await cardIds(pa);
  await pa.screenshot({ path: join(shots, "01-grid.png") });

  // Draw a stick figure on the first panel; its 3D pose appears within 2 s.
  await pa.click(`.card[data-panel-id="${p1}"] .thumb-wrap`);
  await pa.waitForSelector("[data-testid=sketch]");
  await pa.waitForSelector(".layers li.active");
  // The page notes when the 3D view first shows a pose (the clock is the one this test reads).
  await pa.evaluate(() => {
    const v = /** @type {HTMLElement} */ (document.querySelector("[data-testid=pose-view]"));
    new MutationObserver(() => {
      if (v.dataset.posed === "1" && !(/** @type {any} */ (window).__posedAt)) /** @type {any} */ (window).__posedAt = Date.now();
    }).observe(v, { attributes: true, attributeFilter: ["data-posed"] });
    document.querySelector("[data-testid=sketch]")?.addEventListener("pointerup", () => {
      /** @type {any} */ (window).__penUpAt = Date.now();
    }, { capture: true });
  });
  await drawStrokes(pa, stickFigure());
  const drawnAt = await pa.evaluate(() => /** @type {any} */ (window).__penUpAt);
  const posedAt = await waitFor(() => pa.evaluate(() => /** @type {any} */ (window).__posedAt ?? 0), "the estimated pose", 5000);
  const poseLatency = Math.max(0, posedAt.value - drawnAt);
  // A pose shows as soon as a partial drawing reads; the estimate of the whole figure is done when
  // the editor stops saying it is estimating.
  const settled = await waitFor(() => pa.$eval("[data-testid=estimating]", (e) => /** @type {HTMLElement} */ (e).dataset.busy === "false"), "the final estimate", 5000);
  const settleLatency = (await pa.evaluate(() => Date.now())) - drawnAt;
  console.log(`pose first shown ${poseLatency} ms after the last stroke; the whole figure's estimate in ${settleLatency} ms`);
  assert.ok(settled.value);
  assert.ok(poseLatency <= 2000, `the pose took ${poseLatency} ms to show (at most 2000)`);
  assert.ok(settleLatency <= 2000, `the final estimate took ${settleLatency} ms (at most 2000)`);
  const stored = await pa.evaluate(async (panel) => {
    const figs = await (await fetch(`/api/v1/panels/${panel}/figures`)).json();
    return figs.items?.[0] ?? null;
  }, p1);
  assert.ok(stored?.pose?.joints?.pelvis, "the figure's pose is stored");
  assert.equal(stored.strokes.length, 10, "all ten strokes are stored");
  assert.ok((await inkedPixels(pa, "[data-testid=pose-view]")) > 200, "the 3D view over the drawing is not blank");
  assert.ok((await inkedPixels(pa, "[data-testid=orbit-view]")) > 200, "the orbiting 3D view is not blank");
  await waitFor(() => pa.$$eval("[data-testid=alternatives] .alt", (x) => x.length >= 1), "ranked alternatives");
  // Label the body line as the torso: pick the part, the Label tool, click the stroke.
  await pa.selectOption("select[aria-label='Label the next strokes as a body part']", "torso");
  await pa.keyboard.press("l");
  const sketchBox = await pa.locator("[data-testid=sketch]").boundingBox();
  assert.ok(sketchBox);
  await pa.mouse.click(sketchBox.x + (640 * sketchBox.width) / 1280, sketchBox.y + (270 * sketchBox.height) / 720);
  const labelled = await waitFor(async () => {
    const figs = await pa.evaluate(async (panel) => (await (await fetch(`/api/v1/panels/${panel}/figures`)).json()).items?.[0], p1);
    // The new stroke's add and the old one's remove are two operations: wait for both.
    return figs?.strokes?.some((x) => x.part === "torso") && figs.strokes.length === 10 ? figs : null;
  }, "the torso label stored, in place of the unlabelled stroke", 3000);
  assert.equal(labelled.value.strokes.filter((x) => x.part === "torso").length, 1);
  await pa.keyboard.press("b");
  // One click flips the left arm toward or away from the camera: the elbow changes depth.
  await waitFor(() => pa.$eval("[data-testid=estimating]", (e) => /** @type {HTMLElement} */ (e).dataset.busy === "false"), "the relabelled estimate", 5000);
  const figureNow = () => pa.evaluate(async (panel) => (await (await fetch(`/api/v1/panels/${panel}/figures`)).json()).items?.[0], p1);
  const beforeFlip = (await figureNow()).pose.joints.elbow_l;
  await pa.click("button[data-part=upper_arm_l]");
  const flipped = await waitFor(async () => {
    const e = (await figureNow())?.pose?.joints?.elbow_l;
    return e && Math.abs(e[2] - beforeFlip[2]) > 0.02 ? e : null;
  }, "the flipped arm", 3000);
  console.log(`flip moved the left elbow's depth from ${beforeFlip[2].toFixed(3)} to ${flipped.value[2].toFixed(3)} m`);
  // The character's build, read from its drawing: stored on it, said beside the layers, and its
  // figure read again on it.
  assert.equal(await pa.textContent("[data-testid=build-text]"), "typical build");
  const character = await pa.$eval(".layers li.active", (e) => /** @type {HTMLElement} */ (e).dataset.character);
  const characterNow = () => pa.evaluate(async (c) => (await (await fetch(`/api/v1/characters/${c}`)).json()), character);
  await pa.click("[data-testid=build] button:has-text('Read from drawings')");
  const built = await waitFor(async () => (await characterNow()).proportions.body ?? null, "the build read and stored", 15000);
  console.log(`build read from the drawing: ${JSON.stringify(built.value)}`);
  await waitFor(async () => (await pa.textContent("[data-testid=build-text]")) !== "typical build", "the build said", 3000);
  await pa.waitForSelector("[data-testid=build] button:has-text('Typical')");
  await waitFor(() => pa.$eval("[data-testid=estimating]", (e) => /** @type {HTMLElement} */ (e).dataset.busy === "false"), "the figure read on its build", 10000);
  assert.ok((await figureNow()).pose?.joints?.pelvis, "the figure read again holds a pose");
  // By hand: the forearms 110 % of the typical body's.
  await pa.click("[data-testid=build] button:has-text('Edit')");
  await pa.fill("[data-testid=build-form] input[name=build-forearm]", "110");
  await pa.click("[data-testid=build-form] button:has-text('Save')");
  const edited = await waitFor(async () => ((await characterNow()).proportions.body?.forearm === 1.1 ? (await characterNow()).proportions.body : null), "the build set by hand", 3000);
  assert.equal(edited.value.torso, built.value.torso, "the other measures kept");
  await waitFor(async () => (await pa.textContent("[data-testid=build-text]"))?.includes("forearm +10 %"), "the build set by hand said", 3000);
  // A child of 1.2 m: the same drawing read nearer the camera, at 1.2 / 1.75 of the depth, exactly:
  // the arm flipped above is a pick, which a change of the height alone keeps at the new size
  // (read again instead, it drifted 0.4 % in depth here before session 44).
  assert.equal(await pa.textContent("[data-testid=height-text]"), "1.75 m");
  // Every estimate the project queued has run.
  const estimatesRun = async () => {
    const project = (await characterNow()).project_id;
    const jobs = await pa.evaluate(async (p) => (await (await fetch(`/api/v1/projects/${p}/jobs?kind=pose.estimate&limit=200`)).json()).items, project);
    return jobs.every((/** @type {{state: string}} */ j) => ["succeeded", "failed", "cancelled"].includes(j.state));
  };
  await waitFor(estimatesRun, "the figure read on the build set by hand", 10000);
  const adultDepth = (await figureNow()).pose.joints.pelvis[2];
  await pa.click("[data-testid=build] button:has-text('Edit')");
  await pa.fill("[data-testid=build-form] input[name=height]", "1.2");
  await pa.click("[data-testid=build-form] button:has-text('Save')");
  await waitFor(async () => (await characterNow()).proportions.height_m === 1.2, "the height set", 3000);
  assert.equal((await characterNow()).proportions.body?.forearm, 1.1, "the build kept");
  await waitFor(async () => (await pa.textContent("[data-testid=height-text]")) === "1.20 m", "the height said", 3000);
  await waitFor(estimatesRun, "the figure read at the child's height", 10000);
  const childDepth = (await figureNow()).pose.joints.pelvis[2];
  console.log(`the figure's pelvis at ${adultDepth.toFixed(3)} m for 1.75 m, ${childDepth.toFixed(3)} m for 1.2 m`);
  assert.ok(Math.abs(childDepth / adultDepth / (1.2 / 1.75) - 1) < 1e-9, `${childDepth} against ${adultDepth}`);
  await pa.waitForTimeout(150);
  await pa.screenshot({ path: join(shots, "02-editor-pose.png") });

  // Both on panel 2: Ann's strokes reach Bob within 1 s.
  await pb.goto(`${server.url}/storyboards/${new URL(pa.url()).pathname.split("/")[2]}/panels/${p2}`);
  await pb.waitForSelector("[data-testid=sketch]");
  await pb.waitForSelector(".connection.live");
  await pa.click("text=›");
  await waitFor(async () => (await pa.$eval(".editor", (e) => /** @type {HTMLElement} */ (e).dataset.panelId)) === p2, "Ann on panel 2");
  await pa.waitForSelector(".layers li.active");
  const before = Number(await pb.$eval("[data-testid=sketch]", (c) => /** @type {HTMLElement} */ (c).dataset.strokes));
  // Bob's page notes the moment its drawing shows one more stroke (both pages share the clock).
  await pb.evaluate((n) => {
    const c = /** @type {HTMLElement} */ (document.querySelector("[data-testid=sketch]"));
    new MutationObserver(() => {
      if (Number(c.dataset.strokes) === n + 6 && !(/** @type {any} */ (window).__strokeSeenAt)) /** @type {any} */ (window).__strokeSeenAt = Date.now();
    }).observe(c, { attributes: true, attributeFilter: ["data-strokes"] });
  }, before);
  // Ann's page notes when her pen lifts (the last pointerup on the drawing).
  await pa.evaluate(() => {
    document.querySelector("[data-testid=sketch]")?.addEventListener("pointerup", () => {
      /** @type {any} */ (window).__penUpAt = Date.now();
    }, { capture: true });
  });
  // Ann draws the figure's head, body and arms; Bob its legs.
  const second = stickFigure(760, 140, 1.1);
  await drawStrokes(pa, second.slice(0, 6));
  const sent = await pa.evaluate(() => /** @type {any} */ (window).__penUpAt);
  const seenAt = await waitFor(() => pb.evaluate(() => /** @type {any} */ (window).__strokeSeenAt ?? 0), "Ann's stroke on Bob's screen", 3000);
  const latency = seenAt.value - sent;
  console.log(`Ann's last stroke reached Bob's screen ${latency} ms after her pen lifted`);
  assert.ok(latency <= 1000, `Ann's stroke took ${latency} ms to reach Bob (at most 1000)`);
  // And Bob's back to Ann.
  await drawStrokes(pb, second.slice(6));
  await waitFor(async () => Number(await pa.$eval("[data-testid=sketch]", (c) => /** @type {HTMLElement} */ (c).dataset.strokes)) === before + 10, "Bob's strokes on Ann's screen", 2000);
  await waitFor(() => pb.$eval("[data-testid=estimating]", (e) => /** @type {HTMLElement} */ (e).dataset.busy === "false"), "the shared figure's estimate", 5000);
  await pb.screenshot({ path: join(shots, "03-bob-sees-ann.png") });

  // Back on the board: a status change recolours the card for both.
  await pa.click("text=← Board");
  await pb.click("text=← Board");
  await pa.waitForSelector(`.card[data-panel-id="${p1}"]`);
  const band = (page) => page.$eval(`.card[data-panel-id="${p1}"] [data-testid=band]`, (e) => getComputedStyle(e).backgroundColor);
  const bandBefore = await band(pb);
  await pa.selectOption(`.card[data-panel-id="${p1}"] .status-select`, { label: "WIP" });
  await waitFor(async () => (await band(pa)) !== bandBefore && (await band(pb)) !== bandBefore, "the card recoloured for both", 2000);
  assert.equal(await band(pa), "rgb(50, 115, 220)");
  assert.equal(await band(pb), "rgb(50, 115, 220)");

  // Drag the third card before the first; the order survives a reload.
  const from = await pa.locator(`.card[data-panel-id="${p3}"] .band`).boundingBox();
  const to = await pa.locator(`.card[data-panel-id="${p1}"] .thumb-wrap`).boundingBox();
  assert.ok(from && to);
  await pa.mouse.move(from.x + from.width / 2, from.y + from.height / 2);
  await pa.mouse.down();
  for (let k = 1; k <= 10; k++) await pa.mouse.move(from.x + ((to.x + 10 - from.x) * k) / 10, from.y + ((to.y + to.height / 2 - from.y) * k) / 10);
  await pa.mouse.up();
  await waitFor(async () => (await cardIds(pa))[0] === p3, "the dragged card first", 2000);
  await waitFor(async () => (await cardIds(pb))[0] === p3, "the dragged card first for Bob", 2000);
  await pa.reload();
  await pa.waitForSelector(".connection.live");
  await waitFor(async () => (await cardIds(pa)).length === 3, "cards after reload");
  assert.deepEqual(await cardIds(pa), [p3, p1, p2]);
  await pa.screenshot({ path: join(shots, "04-grid-after-reload.png") });

  // A message with an annotation on panel 1, mentioning Bob: Bob sees it live with the unread count,
  // and the mail arrives.
  await pa.click(`.card[data-panel-id="${p1}"] .thumb-wrap`);
  await pa.waitForSelector("[data-testid=sketch]");
  await pa.click(".editor-bar >> text=Messages");
  await pa.click("text=✎ Annotate");
  const ann_canvas = await pa.locator("[data-testid=annotate]").boundingBox();
  assert.ok(ann_canvas);
  await pa.mouse.move(ann_canvas.x + ann_canvas.width * 0.45, ann_canvas.y + ann_canvas.height * 0.3);
  await pa.mouse.down();
  await pa.mouse.move(ann_canvas.x + ann_canvas.width * 0.6, ann_canvas.y + ann_canvas.height * 0.32, { steps: 8 });
  await pa.mouse.move(ann_canvas.x + ann_canvas.width * 0.6, ann_canvas.y + ann_canvas.height * 0.5, { steps: 8 });
  await pa.mouse.up();
  await pa.click("text=Use annotation");
  await pa.click(".compose textarea");
  await pa.keyboard.type("Lovely pose, @Bo");
  await pa.waitForSelector(".suggestions li:has-text('@BobAnimator')");
  await pa.keyboard.press("Enter");
  await pa.keyboard.type("can you push the arm further back? <script>alert(1)</script>");
  assert.match(await pa.inputValue(".compose textarea"), /@BobAnimator /);
  await pa.click(".compose button[type=submit]");
  await waitFor(() => pb.$$eval(".thread .body", (els) => els.some((e) => e.textContent?.includes("push the arm"))), "the message on Bob's board", 3000);
  await waitFor(async () => (await pb.$eval("[data-testid=unread]", (e) => e.textContent)) === "1", "Bob's unread count", 3000);
  assert.equal(await pb.$$eval("script", (s) => s.filter((x) => x.textContent?.includes("alert(1)")).length), 0, "the script tag stays text");
  await pb.screenshot({ path: join(shots, "05-bob-message.png") });
  const mail = await waitFor(() => smtp.mails.find((m) => m.envelopeTo.includes(bob.email)), "the mention mail", 10000);
  assert.deepEqual(mail.value.envelopeTo, [bob.email]);
  assert.ok(smtp.mails.every((m) => !m.envelopeTo.includes(ann.email)), "only the mentioned member is mailed");
  assert.match(mail.value.text ?? "", /push the arm/);
  const png = mail.value.attachments.find((x) => x.contentType === "image/png");
  assert.ok(png && png.content.length > 1000, "the mail carries the panel as a PNG");

  // Play: the canvas changes from frame to frame.
  await pa.click("text=← Board");
  await pa.click("text=▶ Play");
  await pa.waitForSelector(".player button.primary:not([disabled])", { timeout: 20000 });
  await pa.click(".player button.primary");
  // The first shot holds its figure still (no key before it); across the shots the figure moves.
  const frames = new Set();
  const playedFrames = [];
  for (let i = 0; i < 25 && frames.size < 3; i++) {
    frames.add(await canvasData(pa, "[data-testid=player-canvas]"));
    playedFrames.push(Number(await pa.$eval("[data-testid=player-canvas]", (c) => /** @type {HTMLElement} */ (c).dataset.frame)));
    await pa.waitForTimeout(250);
  }
  assert.ok(frames.size >= 3, `the player's canvas changes from frame to frame (${frames.size} distinct images at frames ${playedFrames.join(", ")})`);
  assert.ok(playedFrames[playedFrames.length - 1] > playedFrames[0], "the frame counter advances");
  assert.ok((await inkedPixels(pa, "[data-testid=player-canvas]")) > 500);
  await pa.screenshot({ path: join(shots, "06-player.png") });

  assert.deepEqual(a.errors, [], "no errors in Ann's console");
  assert.deepEqual(b.errors, [], "no errors in Bob's console");
}

test("a lost connection shows, reconnects and keeps the edits made meanwhile", { skip: why ?? false, timeout: 180_000 }, async () => {
  const { page, errors } = await newPage(chrome.browser, { width: 1024, height: 768 });
  await page.goto(`${server.url}/signin`);
  await page.fill("input[name=email]", ann.email);
  await page.fill("input[name=password]", ann.password);
  await page.click("button[type=submit]");
  await page.click("text=Short film");
  // Storyboards are made, renamed and deleted from the project page.
  await page.fill("input[name=storyboard-title]", "Scratch");
  await page.click("text=Create storyboard");
  await page.waitForSelector(".connection.live");
  await page.goBack();
  await page.waitForSelector("li:has-text('Scratch')");
  page.once("dialog", (d) => d.accept("Scratch two"));
  await page.click("li:has-text('Scratch') >> text=Rename");
  await page.waitForSelector("li:has-text('Scratch two')");
  page.once("dialog", (d) => d.accept());
  await page.click("li:has-text('Scratch two') >> text=Delete");
  await waitFor(async () => (await page.$$("li:has-text('Scratch')")).length === 0, "the deleted storyboard gone");
  await page.click("text=Opening");
  await page.waitForSelector(".connection.live");
  // "live" shows when the socket opens, before its snapshot is drawn: the count waits for the
  // grid (the storyboard has the first test's panels, all drawn at once from the snapshot).
  await page.waitForSelector(".grid .card");
  const before = await cardIds(page);
  const count = before.length;
  // Cards stay the same elements while nothing they show changes (a card replaced under the
  // pointer would swallow a click): mark them, and look for the marks after the reconnect.
  await page.$$eval(".grid .card, .grid .add-panel", (els) => els.forEach((e) => ((/** @type {HTMLElement} */ (e)).dataset.mark = "kept")));
  await page.context().setOffline(true);
  await page.evaluate(() => /** @type {any} */ (window).__ekonteLive?.dropForTest());
  await page.waitForSelector(".connection.offline", { timeout: 5000 });
  await page.click(".add-panel");
  await page.context().setOffline(false);
  await page.waitForSelector(".connection.live", { timeout: 10000 });
  await waitFor(async () => (await cardIds(page)).length === count + 1, "the panel added while offline", 5000);
  assert.equal(await page.$$eval(".grid [data-mark=kept]", (els) => els.length), count + 1, "the cards and the add button that did not change are the same elements after the reconnect");
  await page.reload();
  await page.waitForSelector(".connection.live");
  await waitFor(async () => (await cardIds(page)).length === count + 1, "the panel after reload", 5000);
  // The progress bar counts the panels, coloured by status.
  await waitFor(async () => (await page.$eval(".progress-text", (e) => e.textContent ?? "")).startsWith(`${count + 1} panels`), "the progress bar's count", 3000);
  assert.ok((await page.$$(".progress-bar span")).length >= 1, "the progress bar has a coloured part");
  await page.screenshot({ path: join(shots, "07-tablet-after-reconnect.png") });
  // The editor on a tablet-sized screen.
  await page.click(".card .thumb-wrap");
  await page.waitForSelector("[data-testid=sketch]");
  // The panel's camera: a 30° pan is stored as the camera's orientation.
  const panelId = await page.$eval(".editor", (e) => /** @type {HTMLElement} */ (e).dataset.panelId);
  await page.fill("input[name=cam-pan]", "30");
  const turned = await waitFor(async () => {
    const p = await page.evaluate(async (id) => (await fetch(`/api/v1/panels/${id}`)).json(), panelId);
    return Math.abs(p.camera.orientation[1] - Math.sin(Math.PI / 12)) < 1e-6 ? p : null;
  }, "the panned camera stored", 3000);
  assert.equal(turned.value.camera.fov_y_deg, 40);
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(shots, "08-tablet-editor.png") });
  // A scribble over a figure on the panel added offline reads as no figure: the editor says why,
  // and the pose read from the figure before goes from the view over the drawing.
  const added = (await cardIds(page)).find((id) => !before.includes(id));
  await page.click("text=← Board");
  await page.click(`.card[data-panel-id="${added}"] .thumb-wrap`);
  await waitFor(async () => (await page.$eval(".editor", (e) => /** @type {HTMLElement} */ (e).dataset.panelId)) === added, "the added panel's editor");
  await drawStrokes(page, stickFigure());
  const posedView = () => page.$eval("[data-testid=pose-view]", (e) => /** @type {HTMLElement} */ (e).dataset.posed);
  await waitFor(async () => (await posedView()) === "1", "the figure's pose before the scribble", 10000);
  const zigzags = Array.from({ length: 16 }, (_, row) => Array.from({ length: 26 }, (_, i) => [300 + 20 * i, 15 + 30 * row + (i % 2 ? 25 : 0)]));
  await drawStrokes(page, zigzags);
  const unread = await waitFor(async () => {
    const text = await page.$eval("[data-testid=estimate-error]", (e) => e.textContent ?? "");
    return /was not read: the strokes read as \d+ straight lines/.test(text) ? text : null;
  }, "why the scribble was not read", 10000);
  console.log(`the scribble: ${unread.value}`);
  const layer = await page.$eval(".layers li.active", (e) => e.textContent ?? "");
  assert.ok(layer.includes("not read"), `the layer says its figure was not read: ${layer}`);
  await waitFor(async () => (await posedView()) === "0", "the pose of the figure before the scribble gone", 5000);
  await page.screenshot({ path: join(shots, "09-tablet-scribble-not-read.png") });
  // A stroke the server refuses goes from the canvas at once, with a toast saying why: the figure
  // is filled to its 500 strokes through the REST API, and one more is drawn in the editor.
  const character = await page.$eval(".layers li.active", (e) => /** @type {HTMLElement} */ (e).dataset.character);
  const put = await page.evaluate(async ([panel, who]) => {
    const csrf = document.cookie.split("; ").find((c) => c.startsWith("ekonte_csrf="))?.slice("ekonte_csrf=".length) ?? "";
    const strokes = Array.from({ length: 500 }, (_, i) => ({ points: [[100 + (i % 50) * 20, 100 + Math.floor(i / 50) * 40], [110 + (i % 50) * 20, 120 + Math.floor(i / 50) * 40]] }));
    const r = await fetch(`/api/v1/panels/${panel}/figures/${who}`, { method: "PUT", headers: { "content-type": "application/json", "x-csrf-token": csrf }, body: JSON.stringify({ strokes }) });
    return r.status;
  }, [added, character]);
  assert.equal(put, 200, "500 strokes put on the figure");
  const strokeCount = () => page.$eval("[data-testid=sketch]", (e) => Number(/** @type {HTMLElement} */ (e).dataset.strokes));
  await waitFor(async () => (await strokeCount()) === 500, "the 500 strokes on the canvas", 5000);
  await drawStrokes(page, [[[640, 650], [700, 700]]]);
  const refusal = await waitFor(async () => {
    const texts = await page.$$eval(".toast.error", (els) => els.map((e) => e.textContent ?? ""));
    return texts.find((t) => t.startsWith("Not saved:") && t.includes("500")) ?? null;
  }, "the toast saying why the stroke was not saved", 5000);
  console.log(`the refused stroke: ${refusal.value}`);
  await waitFor(async () => (await strokeCount()) === 500, "the refused stroke gone from the canvas", 3000);
  assert.ok((await page.$eval(".layers li.active", (e) => e.textContent ?? "")).includes("500 strokes"), "the layer counts the saved strokes");
  assert.deepEqual(errors.filter((e) => !e.includes("ERR_INTERNET_DISCONNECTED") && !e.includes("WebSocket")), []);
});
