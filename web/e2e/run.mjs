// Browser tests of the viewer against a live `telemesh demo`: headless Chromium through playwright-core.
// Starts the demo itself (TELEMESH_BIN, default ../build/apps/telemesh/telemesh), serves web/dist through
// it, runs every check with its own timeout, saves screenshots to TELEMESH_ARTIFACTS, and stops the demo.
// The whole run is bounded (3 minutes). Exit code 0 only when every check passes.
import { spawn } from "node:child_process";
import { existsSync, mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
import { decodePng } from "./png.mjs";

const webDir = resolve(dirname(fileURLToPath(import.meta.url)), "..");
const dist = resolve(webDir, "dist");
const bin = process.env.TELEMESH_BIN ?? resolve(webDir, "../build/apps/telemesh/telemesh");
const artifacts = process.env.TELEMESH_ARTIFACTS ?? "/tmp/telemesh-browser-artifacts";
const kRunLimitMs = 180_000;
const results = [];
let demo = null;
let browser = null;

function log(...a) {
  console.log(...a);
}

async function cleanup() {
  if (browser) await browser.close().catch(() => {});
  browser = null;
  if (demo && demo.exitCode === null) {
    demo.kill("SIGINT");
    const exited = await Promise.race([
      new Promise((r) => demo.once("exit", () => r(true))),
      new Promise((r) => setTimeout(() => r(false), 5000)),
    ]);
    if (!exited) demo.kill("SIGKILL");
  }
}

const watchdog = setTimeout(async () => {
  console.error(`browser tests: the run passed its ${kRunLimitMs / 1000} s limit; stopping`);
  await cleanup();
  process.exit(1);
}, kRunLimitMs);

function withTimeout(promise, ms, what) {
  let t;
  return Promise.race([
    promise.finally(() => clearTimeout(t)),
    new Promise((_, reject) => (t = setTimeout(() => reject(new Error(`${what}: no result within ${ms / 1000} s`)), ms))),
  ]);
}

async function check(name, ms, fn) {
  const t0 = Date.now();
  try {
    const detail = await withTimeout(Promise.resolve().then(fn), ms, name);
    results.push({ name, ok: true, seconds: (Date.now() - t0) / 1000 });
    log(`PASS ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)${detail ? `: ${detail}` : ""}`);
  } catch (err) {
    const message = err instanceof Error ? err.message : String(err);
    results.push({ name, ok: false, seconds: (Date.now() - t0) / 1000, message });
    log(`FAIL ${name}: ${message}`);
  }
}

function startDemo() {
  if (!existsSync(bin)) throw new Error(`telemesh program not found at ${bin} (set TELEMESH_BIN)`);
  if (!existsSync(resolve(dist, "index.html"))) throw new Error(`${dist}/index.html is missing: run npm run build first`);
  demo = spawn(bin, ["demo", "--port", "0", "--web", dist, "--frames", "0"], { stdio: ["ignore", "pipe", "pipe"] });
  let logText = "";
  return withTimeout(
    new Promise((resolveUrl, reject) => {
      const onData = (d) => {
        logText += d.toString();
        const m = /viewer: (http:\/\/\S+)/.exec(logText);
        if (m) resolveUrl(m[1]);
      };
      demo.stdout.on("data", onData);
      demo.stderr.on("data", onData);
      demo.once("exit", (code) => reject(new Error(`telemesh demo exited (${code}) before printing the viewer URL:\n${logText}`)));
    }),
    60_000,
    "telemesh demo start",
  );
}

// ----- pixels

async function shot(page, name) {
  const png = await page.screenshot({ type: "png" });
  writeFileSync(resolve(artifacts, `${name}.png`), png);
  return decodePng(png);
}

function region(img, r) {
  const x0 = Math.max(0, Math.floor(r.x)), y0 = Math.max(0, Math.floor(r.y));
  const x1 = Math.min(img.width, Math.ceil(r.x + r.width)), y1 = Math.min(img.height, Math.ceil(r.y + r.height));
  return { x0, y0, x1, y1, n: Math.max(0, (x1 - x0) * (y1 - y0)) };
}

/** Fraction of the pixels in `r` whose brightest channel exceeds `level`. */
function nonBlack(img, r, level = 24) {
  const g = region(img, r);
  let count = 0;
  for (let y = g.y0; y < g.y1; ++y) {
    for (let x = g.x0; x < g.x1; ++x) {
      const i = (y * img.width + x) * 4;
      if (Math.max(img.rgba[i], img.rgba[i + 1], img.rgba[i + 2]) > level) count++;
    }
  }
  return g.n ? count / g.n : 0;
}

/** Fraction of the pixels in `r` that differ by more than `level` (sum over r, g, b); `flipB` mirrors b. */
function differing(a, b, r, level = 48, flipB = false) {
  const g = region(a, r);
  let count = 0;
  for (let y = g.y0; y < g.y1; ++y) {
    for (let x = g.x0; x < g.x1; ++x) {
      const i = (y * a.width + x) * 4;
      const j = (y * b.width + (flipB ? b.width - 1 - x : x)) * 4;
      const d = Math.abs(a.rgba[i] - b.rgba[j]) + Math.abs(a.rgba[i + 1] - b.rgba[j + 1]) + Math.abs(a.rgba[i + 2] - b.rgba[j + 2]);
      if (d > level) count++;
    }
  }
  return g.n ? count / g.n : 0;
}

const stats = (page) => page.evaluate(() => window.telemeshStats);

async function waitStats(page, predicate, ms, what) {
  const t0 = Date.now();
  for (;;) {
    const s = await stats(page);
    if (s && predicate(s)) return s;
    if (Date.now() - t0 > ms) throw new Error(`${what} (last stats: ${JSON.stringify(s && { ...s, pyramidViews: undefined })})`);
    await page.waitForTimeout(250);
  }
}

async function toggleUi(page) {
  await page.evaluate(() => document.activeElement instanceof HTMLElement && document.activeElement.blur());
  await page.keyboard.press("h");
  await page.waitForTimeout(100);
}

// ----- the checks

// More URL parameters for every page (TELEMESH_VIEW_PARAMS, e.g. "scale=1&floor=1" for pictures with the look a
// GPU gives).
const viewParams = process.env.TELEMESH_VIEW_PARAMS ? `&${process.env.TELEMESH_VIEW_PARAMS}` : "";

async function main() {
  mkdirSync(artifacts, { recursive: true });
  const viewerUrl = await startDemo();
  const url = new URL(viewerUrl);
  const origin = url.origin;
  const room = url.searchParams.get("room") ?? "demo";
  const token = url.searchParams.get("token") ?? "";
  log(`demo viewer at ${origin}/?room=${room}&token=***`);

  browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
      "--use-fake-ui-for-media-stream", "--autoplay-policy=no-user-gesture-required"],
  });
  const context = await browser.newContext({ viewport: { width: 1280, height: 720 }, deviceScaleFactor: 1, acceptDownloads: true });
  const page = await context.newPage();
  const consoleErrors = [];
  page.on("pageerror", (e) => consoleErrors.push(e.message));
  page.on("console", (m) => m.type() === "error" && !/Failed to load resource/.test(m.text()) && consoleErrors.push(m.text()));
  page.on("response", (r) => r.status() >= 400 && consoleErrors.push(`HTTP ${r.status()} for ${r.url()}`));

  // The room is filled in but not the token: the page waits, showing the empty scene.
  await page.goto(`${origin}/?room=${room}${viewParams}`);
  await page.waitForFunction(() => window.telemeshStats !== undefined, null, { timeout: 20_000 });
  await page.waitForTimeout(1000);
  const empty = await shot(page, "empty");

  await check("connects and receives 30 mesh frames", 90_000, async () => {
    await page.fill("#token", token);
    await page.click("#connect-button");
    const s = await waitStats(page, (s) => s.meshFrames >= 30 && s.framesShown > 0, 85_000, "fewer than 30 mesh frames");
    return `${s.meshFrames} frames, ${s.triangles} triangles, ${s.kbps} kbit/s, latency ${s.latencyMs} ms, decode ${s.decodeMs} + texture ${s.textureMs} ms, dropped ${s.droppedFrames} (${s.decoderDropped} by the busy decoder)`;
  });

  await check("screenshot shows the person", 20_000, async () => {
    await waitStats(page, (s) => s.personRect !== null, 10_000, "no person on screen");
    const withPerson = await shot(page, "3d");
    const s = await stats(page);
    const r = s.personRect;
    const area = (r.width * r.height) / (1280 * 720);
    if (area < 0.02) throw new Error(`the person covers ${(area * 100).toFixed(1)} % of the view`);
    const d = differing(withPerson, empty, r, 24);
    // The same test beside the person (clear of the controls and the overlay) measures the noise.
    const beside = r.x > 80 ? { x: 0, y: 100, width: Math.min(r.x, 400), height: 460 } : { x: r.x + r.width, y: 100, width: 1280 - r.x - r.width, height: 460 };
    const noise = differing(withPerson, empty, beside, 24);
    if (d < 0.05 || d < 5 * noise + 0.01) {
      throw new Error(`${(d * 100).toFixed(1)} % of the person's region differs from the empty scene, ${(noise * 100).toFixed(1)} % beside it`);
    }
    return `${(d * 100).toFixed(0)} % of the person's region (${Math.round(r.width)}x${Math.round(r.height)} px) differs from the empty scene, ${(noise * 100).toFixed(1)} % beside it`;
  });

  await check("stats overlay updates", 15_000, async () => {
    const a = await page.textContent("#stats");
    await page.waitForTimeout(1100);
    const b = await page.textContent("#stats");
    if (a === b) throw new Error("the overlay's text did not change in 1.1 s");
    const s = await waitStats(page, (s) => s.fps > 0, 10_000, "fps stayed 0");
    if (typeof s.latencyMs !== "number" || !Number.isFinite(s.latencyMs)) throw new Error(`latency is ${s.latencyMs}`);
    if (!/fps/.test(b) || !/kbit\/s/.test(b) || !/latency/.test(b)) throw new Error(`overlay text lacks fps/bitrate/latency: ${b}`);
    return `fps ${s.fps}, ${s.kbps} kbit/s, latency ${s.latencyMs} ms, playout delay ${s.playoutDelayMs} ms; audio ${s.audio}: ${s.audioPackets} packets, ${s.audioDecoded} decoded, ${s.audioScheduled} scheduled (${s.audioTrimmed} in part), ${s.audioLate} late`;
  });

  await check("hologram-pyramid draws four views around a black centre", 20_000, async () => {
    await page.selectOption("#mode", "hologram-pyramid");
    await toggleUi(page);
    await page.waitForTimeout(1200);
    const img = await shot(page, "hologram-pyramid");
    await toggleUi(page);
    const s = await stats(page);
    const fractions = s.pyramidViews.map((v) => nonBlack(img, v));
    fractions.forEach((f, i) => {
      if (f < 0.02) throw new Error(`the ${s.pyramidViews[i].name} view has ${(f * 100).toFixed(2)} % non-black pixels`);
    });
    // The centre: the square between the views' inner edges.
    const v = s.pyramidViews[0];
    const half = v.y - 360 - 2;
    const centre = { x: 640 - half, y: 360 - half, width: 2 * half, height: 2 * half };
    const c = nonBlack(img, centre);
    if (half < 10 || c > 0.001) throw new Error(`the centre (${Math.round(2 * half)} px square) has ${(c * 100).toFixed(2)} % non-black pixels`);
    return `views ${fractions.map((f) => `${(f * 100).toFixed(0)} %`).join(", ")} non-black; centre ${(c * 100).toFixed(3)} %`;
  });

  await check("hologram-z draws one mirrored view", 20_000, async () => {
    await page.selectOption("#mode", "hologram-z");
    await page.click("#pause");
    await page.waitForTimeout(300);
    await toggleUi(page);
    await page.waitForTimeout(500);
    const mirrored = await shot(page, "hologram-z");
    await toggleUi(page);
    await page.uncheck("#mirror");
    await toggleUi(page);
    await page.waitForTimeout(500);
    const plain = await shot(page, "hologram-z-unmirrored");
    await toggleUi(page);
    await page.check("#mirror");
    await page.click("#pause");
    const all = { x: 0, y: 0, width: 1280, height: 720 };
    const lit = nonBlack(mirrored, all);
    if (lit < 0.03) throw new Error(`only ${(lit * 100).toFixed(1)} % of the display is lit`);
    const asFlipped = differing(mirrored, plain, all, 48, true);
    const asIs = differing(mirrored, plain, all, 48, false);
    if (!(asFlipped < 0.01 && asFlipped < asIs / 3)) {
      throw new Error(`the view is not the mirror image of the unmirrored one: ${(asFlipped * 100).toFixed(2)} % differ from its mirror, ${(asIs * 100).toFixed(2)} % from it`);
    }
    return `${(lit * 100).toFixed(0)} % lit; ${(asFlipped * 100).toFixed(2)} % differ from the mirrored unmirrored view, ${(asIs * 100).toFixed(2)} % from it as is`;
  });

  await check("xr mode offers WebXR or says why not", 10_000, async () => {
    await page.selectOption("#mode", "xr");
    await page.waitForFunction(() => {
      const note = document.getElementById("xr-note")?.textContent ?? "";
      const buttons = [...document.querySelectorAll("#xr-ar, #xr-vr")].some((b) => !b.hidden);
      return buttons || note.length > 0;
    }, null, { timeout: 8000 });
    const note = await page.textContent("#xr-note");
    const shown = await page.$$eval("#xr-ar, #xr-vr", (bs) => bs.filter((b) => !b.hidden).map((b) => b.textContent));
    return shown.length ? `buttons: ${shown.join(", ")}` : `note: ${JSON.stringify(note)}`;
  });

  await page.selectOption("#mode", "3d");

  await check("save GLB downloads a glTF binary", 30_000, async () => {
    const [download] = await Promise.all([page.waitForEvent("download", { timeout: 25_000 }), page.click("#save-glb")]);
    const path = resolve(artifacts, "frame.glb");
    await download.saveAs(path);
    const b = readFileSync(path);
    if (b.toString("latin1", 0, 4) !== "glTF") throw new Error(`the file starts with ${JSON.stringify(b.toString("latin1", 0, 4))}`);
    if (b.readUInt32LE(8) !== b.length) throw new Error(`GLB header length ${b.readUInt32LE(8)} but the file has ${b.length} bytes`);
    const jsonLen = b.readUInt32LE(12);
    const gltf = JSON.parse(b.toString("utf8", 20, 20 + jsonLen));
    const images = (gltf.images ?? []).length;
    return `${b.length} bytes, ${(gltf.meshes ?? []).length} mesh(es), ${images} image(s)`;
  });

  await check("a recorded clip replays its frames", 60_000, async () => {
    await page.click("#record");
    await page.waitForTimeout(3000);
    const [download] = await Promise.all([page.waitForEvent("download", { timeout: 20_000 }), page.click("#record")]);
    const path = resolve(artifacts, "clip.tmrec");
    await download.saveAs(path);
    const b = readFileSync(path);
    if (b.length < 40 || b.toString("latin1", 0, 4) !== "TMSH") throw new Error(`the clip (${b.length} bytes) does not start with a wire message`);
    let frames = 0;
    for (let at = 0; at + 40 <= b.length; at += 40 + b.readUInt32LE(at + 32)) if (b[at + 5] === 4) frames++;
    if (frames < 5) throw new Error(`the clip holds ${frames} mesh frames`);
    await page.setInputFiles("#open-clip", path);
    const s = await waitStats(page, (s) => s.source === "clip" && s.framesShown >= 10 && s.meshFrames >= Math.min(frames, 20), 40_000,
      "the clip did not replay");
    await shot(page, "clip");
    return `clip of ${b.length} bytes, ${frames} mesh frames; replayed ${s.meshFrames} frames`;
  });

  await check("a wrong token shows an error", 20_000, async () => {
    const p = await context.newPage();
    await p.goto(`${origin}/?room=${room}&token=not-the-token${viewParams}`);
    await p.waitForSelector("#error:not([hidden])", { timeout: 15_000 });
    const text = (await p.textContent("#error")) ?? "";
    await p.close();
    if (!/token|auth/i.test(text)) throw new Error(`#error says: ${text}`);
    return JSON.stringify(text);
  });

  await check("no script errors on the page", 1000, () => {
    const real = consoleErrors.filter((e) => !/favicon/.test(e));
    if (real.length) throw new Error(real.slice(0, 5).join(" | "));
  });
}

try {
  await main();
} catch (err) {
  const message = err instanceof Error ? err.message : String(err);
  results.push({ name: "setup", ok: false, seconds: 0, message });
  log(`FAIL setup: ${message}`);
}
await cleanup();
clearTimeout(watchdog);
const passed = results.filter((r) => r.ok).length;
const failed = results.length - passed;
log(`screenshots in ${artifacts}`);
// TELEMESH_JUNIT: also write the results as JUnit XML (scripts/test counts them with the other suites).
if (process.env.TELEMESH_JUNIT) {
  const esc = (t) => String(t).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;").replace(/"/g, "&quot;");
  const cases = results
    .map((r) => `  <testcase classname="browser" name="${esc(r.name)}" time="${(r.seconds ?? 0).toFixed(1)}">` +
      (r.ok ? "" : `<failure message="${esc(r.message ?? "failed")}"/>`) + "</testcase>")
    .join("\n");
  writeFileSync(process.env.TELEMESH_JUNIT,
    `<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="browser" tests="${results.length}" failures="${failed}">\n${cases}\n</testsuite>\n`);
}
log(`browser tests: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
