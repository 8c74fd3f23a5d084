// Browser tests of the viewer's scan mode against a live `telemesh scan sim://room --serve`: headless Chromium
// through playwright-core, as e2e/run.mjs does for the demo. Starts the scan itself (TELEMESH_BIN, default
// ../build/apps/telemesh/telemesh) on a free port with web/dist, checks that the map arrives and grows by block
// deltas, that the frustum and the picture are shown, that pausing stops the map and resuming restarts it (the
// orbit camera moving meanwhile), the bird's-eye view, and that the page logged no errors; saves screenshots to
// TELEMESH_ARTIFACTS and stops the scan. Bounded (3 minutes). Exit code 0 only when every check passes.
import { spawn } from "node:child_process";
import { existsSync, mkdirSync, mkdtempSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
import { decodePng } from "./png.mjs";

const webDir = resolve(dirname(fileURLToPath(import.meta.url)), "..");
const dist = resolve(webDir, "dist");
const bin = process.env.TELEMESH_BIN ?? resolve(webDir, "../build/apps/telemesh/telemesh");
const artifacts = process.env.TELEMESH_ARTIFACTS ?? "/tmp/telemesh-browser-artifacts";
const kRunLimitMs = 180_000;
// Enough frames that the scan is still running when the last check ends; it stops by itself after them.
const kFrames = Number(process.env.TELEMESH_SCAN_FRAMES ?? 900);
const results = [];
let scan = null;
let browser = null;
const outDir = mkdtempSync(join(tmpdir(), "telemesh-scan-e2e-"));

const log = (...a) => console.log(...a);

async function cleanup() {
  if (browser) await browser.close().catch(() => {});
  browser = null;
  if (scan && scan.exitCode === null) {
    scan.kill("SIGTERM");
    const exited = await Promise.race([
      new Promise((r) => scan.once("exit", () => r(true))),
      new Promise((r) => setTimeout(() => r(false), 5000)),
    ]);
    if (!exited) scan.kill("SIGKILL");
  }
  rmSync(outDir, { recursive: true, force: true });
}

const watchdog = setTimeout(async () => {
  console.error(`scan browser tests: the run passed its ${kRunLimitMs / 1000} s limit; stopping`);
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

let scanLog = "";
function startScan() {
  if (!existsSync(bin)) throw new Error(`telemesh program not found at ${bin} (set TELEMESH_BIN)`);
  if (!existsSync(resolve(dist, "index.html"))) throw new Error(`${dist}/index.html is missing: run npm run build first`);
  // Reference poses and 4 cm voxels keep the scan quick beside a CPU-rendered browser on a small machine.
  const args = ["scan", "sim://room", "--out", outDir, "--frames", `:${kFrames}`, "--reference-poses", "--voxel", "0.04",
    "--mesh-every", "2", "--no-progress", "--serve", "--port", "0", "--web", dist];
  scan = spawn(bin, args, { stdio: ["ignore", "pipe", "pipe"] });
  return withTimeout(
    new Promise((resolveUrl, reject) => {
      const onData = (d) => {
        scanLog += d.toString();
        const m = /viewer: (http:\/\/\S+)/.exec(scanLog);
        if (m) resolveUrl(m[1]);
      };
      scan.stdout.on("data", onData);
      scan.stderr.on("data", onData);
      scan.once("exit", (code) => reject(new Error(`telemesh scan exited (${code}) before printing the viewer URL:\n${scanLog}`)));
    }),
    60_000,
    "telemesh scan start",
  );
}

async function shot(page, name) {
  const png = await page.screenshot({ type: "png" });
  writeFileSync(resolve(artifacts, `${name}.png`), png);
  return decodePng(png);
}

/** Fraction of the pixels in `r` that differ from `b` by more than `level` (sum over r, g, b). */
function differing(a, b, r, level = 48) {
  let count = 0, n = 0;
  for (let y = Math.floor(r.y); y < Math.min(a.height, r.y + r.height); ++y) {
    for (let x = Math.floor(r.x); x < Math.min(a.width, r.x + r.width); ++x, ++n) {
      const i = (y * a.width + x) * 4;
      const d = Math.abs(a.rgba[i] - b.rgba[i]) + Math.abs(a.rgba[i + 1] - b.rgba[i + 1]) + Math.abs(a.rgba[i + 2] - b.rgba[i + 2]);
      if (d > level) count++;
    }
  }
  return n ? count / n : 0;
}

/** Fraction of the pixels in `r` far from the viewer's background colour (#1c2026). */
function notBackground(img, r) {
  let count = 0, n = 0;
  for (let y = Math.floor(r.y); y < Math.min(img.height, r.y + r.height); ++y) {
    for (let x = Math.floor(r.x); x < Math.min(img.width, r.x + r.width); ++x, ++n) {
      const i = (y * img.width + x) * 4;
      const d = Math.abs(img.rgba[i] - 0x1c) + Math.abs(img.rgba[i + 1] - 0x20) + Math.abs(img.rgba[i + 2] - 0x26);
      if (d > 60) count++;
    }
  }
  return n ? count / n : 0;
}

const stats = (page) => page.evaluate(() => window.telemeshStats);

async function waitStats(page, predicate, ms, what) {
  const t0 = Date.now();
  for (;;) {
    const s = await stats(page);
    if (s && s.scan && predicate(s.scan, s)) return s.scan;
    if (Date.now() - t0 > ms) throw new Error(`${what} (last scan stats: ${JSON.stringify(s && s.scan)})`);
    await page.waitForTimeout(200);
  }
}

const kMiddle = { x: 200, y: 120, width: 880, height: 480 };

async function main() {
  mkdirSync(artifacts, { recursive: true });
  const viewerUrl = await startScan();
  const url = new URL(viewerUrl);
  if (url.hostname !== "127.0.0.1") throw new Error(`the viewer is served on ${url.hostname}, not 127.0.0.1`);
  if (url.searchParams.get("mode") !== "scan") throw new Error(`the viewer URL lacks mode=scan: ${url.pathname}${url.search.replace(/token=[^&]*/, "token=***")}`);
  log(`scan viewer at ${url.origin}/?room=${url.searchParams.get("room")}&token=***&mode=scan`);

  browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking"],
  });
  const context = await browser.newContext({ viewport: { width: 1280, height: 720 }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  const consoleErrors = [];
  page.on("pageerror", (e) => consoleErrors.push(e.message));
  page.on("console", (m) => m.type() === "error" && !/Failed to load resource/.test(m.text()) && consoleErrors.push(m.text()));
  page.on("response", (r) => r.status() >= 400 && consoleErrors.push(`HTTP ${r.status()} for ${r.url()}`));
  await page.goto(viewerUrl);
  await page.waitForFunction(() => window.telemeshStats !== undefined, null, { timeout: 20_000 });

  await check("map blocks arrive and grow in number", 60_000, async () => {
    const a = await waitStats(page, (s) => s.mapBlocks >= 10 && s.snapshots >= 1, 40_000, "fewer than 10 map blocks");
    const b = await waitStats(page, (s) => s.mapBlocks > a.mapBlocks + 5, 15_000, `the map stayed near ${a.mapBlocks} blocks`);
    return `${a.mapBlocks} then ${b.mapBlocks} blocks (${b.mapTriangles} triangles, ${b.mapUpdates} updates, ${b.snapshots} snapshot, ${(b.mapBytes / 1e3).toFixed(0)} kB), frame ${b.frame}, ${b.latencyMs} ms behind the camera`;
  });

  await check("the frustum, trajectory and image panel are shown", 20_000, async () => {
    const s = await waitStats(page, (s) => s.frustumVisible && s.imageShown && s.trajectoryPoints >= 2, 15_000, "no frustum or picture");
    const panel = await page.$eval("#scan-panel", (e) => ({ hidden: e.hidden, w: e.getBoundingClientRect().width, h: e.getBoundingClientRect().height }));
    if (panel.hidden || panel.w < 100 || panel.h < 60) throw new Error(`the image panel is ${JSON.stringify(panel)}`);
    const img = await page.$eval("#scan-image", (e) => ({ w: e.naturalWidth, h: e.naturalHeight }));
    const picture = await shot(page, "scan");
    const lit = notBackground(picture, kMiddle);
    if (lit < 0.05) throw new Error(`only ${(lit * 100).toFixed(1)} % of the view shows the map`);
    return `frame ${s.frame} (${s.tracking}), ${s.trajectoryPoints} trajectory points, picture ${img.w}x${img.h}, ${(lit * 100).toFixed(0)} % of the view is map`;
  });

  await check("pause stops the map; the camera still orbits; resume restarts it", 90_000, async () => {
    await page.click("#scan-pause");
    const p = await waitStats(page, (s) => s.paused, 30_000, "the scan did not report paused");
    await page.waitForTimeout(1500); // updates already on their way
    const held = await stats(page).then((s) => s.scan);
    const before = await shot(page, "scan-paused");
    // Orbit while paused: drag across the view.
    await page.mouse.move(640, 400);
    await page.mouse.down();
    await page.mouse.move(820, 360, { steps: 8 });
    await page.mouse.up();
    await page.waitForTimeout(3000);
    const after = await shot(page, "scan-paused-orbited");
    const still = await stats(page).then((s) => s.scan);
    if (still.mapBlocks !== held.mapBlocks || still.mapUpdates !== held.mapUpdates || still.frame !== held.frame) {
      throw new Error(`paused, the map went on: ${held.mapBlocks} -> ${still.mapBlocks} blocks, ${held.mapUpdates} -> ${still.mapUpdates} updates, frame ${held.frame} -> ${still.frame}`);
    }
    const moved = differing(after, before, kMiddle);
    if (moved < 0.02) throw new Error(`the drag moved ${(moved * 100).toFixed(2)} % of the view's pixels`);
    await page.click("#scan-pause");
    await waitStats(page, (s) => !s.paused, 30_000, "the scan did not report resumed");
    const r = await waitStats(page, (s) => s.mapUpdates > still.mapUpdates + 2 && s.frame > still.frame, 20_000, "the map did not grow again after resume");
    return `paused at frame ${p.frame} (${p.latencyMs} ms behind): ${held.mapBlocks} blocks held for 3 s while the orbit moved ${(moved * 100).toFixed(0)} % of the pixels; resumed: frame ${r.frame}, ${r.mapBlocks} blocks`;
  });

  await check("bird's-eye view looks down on the map", 20_000, async () => {
    await page.click("#birds-eye");
    await waitStats(page, (s) => s.birdsEye, 5000, "bird's-eye did not turn on");
    await page.waitForTimeout(800);
    const top = await shot(page, "scan-birds-eye");
    const lit = notBackground(top, kMiddle);
    await page.click("#birds-eye");
    await waitStats(page, (s) => !s.birdsEye, 5000, "bird's-eye did not turn off");
    if (lit < 0.05) throw new Error(`only ${(lit * 100).toFixed(1)} % of the top view shows the map`);
    return `${(lit * 100).toFixed(0)} % of the top view is map`;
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
if (results.some((r) => !r.ok) && scanLog) log(`telemesh scan said:\n${scanLog.split("\n").slice(-15).join("\n")}`);
await cleanup();
clearTimeout(watchdog);
const passed = results.filter((r) => r.ok).length;
const failed = results.length - passed;
log(`screenshots in ${artifacts}`);
if (process.env.TELEMESH_JUNIT) {
  const esc = (t) => String(t).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;").replace(/"/g, "&quot;");
  const cases = results
    .map((r) => `  <testcase classname="browser-scan" name="${esc(r.name)}" time="${(r.seconds ?? 0).toFixed(1)}">` +
      (r.ok ? "" : `<failure message="${esc(r.message ?? "failed")}"/>`) + "</testcase>")
    .join("\n");
  writeFileSync(process.env.TELEMESH_JUNIT,
    `<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="browser-scan" tests="${results.length}" failures="${failed}">\n${cases}\n</testsuite>\n`);
}
log(`scan browser tests: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
