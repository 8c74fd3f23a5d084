// Browser tests of the viewer's map mode: headless Chromium through playwright-core, as e2e/scan.mjs does for
// the scan mode. Two ways to feed the page:
//   node e2e/fleet.mjs          live: starts the fleet's map server (TELEMESH_BIN, default
//                               ../build/apps/telemesh/telemesh; its command line in TELEMESH_FLEET_ARGS, default
//                               `fleet run --robots 2 --source sim://terrain --frames 40 --no-pace --serve --port 0
//                               --web DIST --out TMP --linger 240`: the map stays served after the run, until
//                               the checks end)
//                               and opens the viewer URL it prints ("viewer: http://127.0.0.1:PORT/?...").
//   node e2e/fleet.mjs --clip   self-contained: serves web/dist on 127.0.0.1 itself and opens a clip (.tmrec) built
//                               here byte by byte: a 3 x 3 grid of map nodes (height-field ground, a JPEG the
//                               page's own encoder made, coloured points) of which one is replaced by a newer
//                               version and one removed, and two robots driving circles, their state at 5 Hz.
//   node e2e/fleet.mjs --relay  the same map and robots through a relay (`TELEMESH_BIN serve --port 0`): a second
//                               page publishes them over WebSocket as a map server would (a snapshot when the
//                               relay asks for one, then deltas), and the viewer joins the room.
// Checks that the page switches to the map mode, that nodes and robots appear (with the counts the clip holds),
// that robots move smoothly, that the overview and "follow robot" move the camera, and that the page logged no
// errors; saves screenshots to TELEMESH_ARTIFACTS. Bounded (4.5 minutes). Exit code 0 only when every check passes.
import { spawn } from "node:child_process";
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { createServer } from "node:http";
import { tmpdir } from "node:os";
import { dirname, extname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { deflateSync } from "node:zlib";
import { chromium } from "playwright-core";
import { decodePng } from "./png.mjs";

const webDir = resolve(dirname(fileURLToPath(import.meta.url)), "..");
const dist = resolve(webDir, "dist");
const bin = process.env.TELEMESH_BIN ?? resolve(webDir, "../build/apps/telemesh/telemesh");
const artifacts = process.env.TELEMESH_ARTIFACTS ?? "/tmp/telemesh-browser-artifacts";
const relayMode = process.argv.includes("--relay");
const clipMode = process.argv.includes("--clip") || relayMode; // both know the map they sent
const kRunLimitMs = 270_000;
const results = [];
let server = null; // the map server (live) or the static server (clip)
let browser = null;
let serverLog = "";
let publisherPage = null; // --relay: the page that publishes the map
let runDir = null; // live: the fleet run's output folder (TMP in TELEMESH_FLEET_ARGS), removed at the end

const log = (...a) => console.log(...a);

async function cleanup() {
  if (browser) await browser.close().catch(() => {});
  browser = null;
  if (server && typeof server.close === "function" && !server.kill) {
    await new Promise((r) => server.close(() => r()));
  } else if (server && server.exitCode === null) {
    server.kill("SIGTERM");
    const exited = await Promise.race([
      new Promise((r) => server.once("exit", () => r(true))),
      new Promise((r) => setTimeout(() => r(false), 5000)),
    ]);
    if (!exited) server.kill("SIGKILL");
  }
  server = null;
  if (runDir) rmSync(runDir, { recursive: true, force: true });
  runDir = null;
}

const watchdog = setTimeout(async () => {
  console.error(`map mode browser tests: the run passed its ${kRunLimitMs / 1000} s limit; stopping`);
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

// ----- live: the map server

function startMapServer() {
  if (!existsSync(bin)) throw new Error(`telemesh program not found at ${bin} (set TELEMESH_BIN)`);
  runDir = mkdtempSync(resolve(tmpdir(), "telemesh-fleet-"));
  const args = process.env.TELEMESH_FLEET_ARGS
    ? process.env.TELEMESH_FLEET_ARGS.split(/\s+/).filter(Boolean).map((a) => a.replace("DIST", dist).replace("TMP", runDir))
    : ["fleet", "run", "--robots", "2", "--source", "sim://terrain", "--frames", "40", "--no-pace", "--serve", "--port", "0",
      "--web", dist, "--out", runDir, "--no-progress", "--linger", "240"];
  const child = spawn(bin, args, { stdio: ["ignore", "pipe", "pipe"] });
  server = child;
  return withTimeout(
    new Promise((resolveUrl, reject) => {
      const onData = (d) => {
        serverLog += d.toString();
        const m = /viewer: (http:\/\/\S+)/.exec(serverLog);
        if (m) resolveUrl(m[1]);
      };
      child.stdout.on("data", onData);
      child.stderr.on("data", onData);
      child.once("exit", (code) => reject(new Error(`telemesh ${args.slice(0, 2).join(" ")} exited (${code}) before printing the viewer URL:\n${serverLog}`)));
    }),
    60_000,
    "map server start",
  );
}

// ----- relay: `telemesh serve` and a publisher page

const kPublishToken = "fleet-publish";
const kViewToken = "fleet-view";

function startRelay() {
  if (!existsSync(bin)) throw new Error(`telemesh program not found at ${bin} (set TELEMESH_BIN)`);
  const args = ["serve", "--port", "0", "--web", dist, "--publish-token", kPublishToken, "--subscribe-token", kViewToken, "--duration", "170"];
  const child = spawn(bin, args, { stdio: ["ignore", "pipe", "pipe"] });
  server = child;
  return withTimeout(
    new Promise((resolveUrl, reject) => {
      const onData = (d) => {
        serverLog += d.toString();
        const m = /relay listening on (127\.0\.0\.1:\d+)/.exec(serverLog);
        if (m) resolveUrl(`http://${m[1]}/`);
      };
      child.stdout.on("data", onData);
      child.stderr.on("data", onData);
      child.once("exit", (code) => reject(new Error(`telemesh serve exited (${code}) before listening:\n${serverLog}`)));
    }),
    30_000,
    "relay start",
  );
}

/**
 * Runs in a page: publishes the map to the relay's room as a map server does. Every message of the stream is
 * framed here (the header's capture time on this page's clock). A Control "keyframe" (a viewer joined) is
 * answered with a snapshot of the nodes held now, its first message flagged snapshot + keyframe; two seconds
 * after the first snapshot node (1, 1) gets version 2, three seconds after it node (2, 2) is removed. The robots'
 * state goes out every 200 ms.
 */
async function publish({ url, token, nodes, newer, removal, robots }) {
  const table = new Uint32Array(256);
  for (let i = 0; i < 256; ++i) {
    let c = i;
    for (let k = 0; k < 8; ++k) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1;
    table[i] = c >>> 0;
  }
  const crc = (bytes, seed = 0) => {
    let c = ~seed >>> 0;
    for (const b of bytes) c = table[(c ^ b) & 0xff] ^ (c >>> 8);
    return ~c >>> 0;
  };
  const nowNs = () => BigInt(Math.round((performance.timeOrigin + performance.now()) * 1e6));
  let sequence = 0;
  let clientId = 0; // the welcome's: every message after the hello carries it as sender_id
  const frame = (type, payload, flags = 0) => {
    const out = new Uint8Array(40 + payload.length);
    const v = new DataView(out.buffer);
    v.setUint32(0, 0x48534d54, true);
    out[4] = 1;
    out[5] = type;
    v.setUint16(6, flags, true);
    v.setUint32(8, type === 1 ? 0 : 1, true);
    v.setUint32(12, clientId, true);
    v.setBigUint64(16, BigInt(sequence++), true);
    v.setBigInt64(24, nowNs(), true);
    v.setUint32(32, payload.length, true);
    out.set(payload, 40);
    v.setUint32(36, crc(payload, crc(out.subarray(0, 36))), true);
    return out;
  };
  const json = (o) => new TextEncoder().encode(JSON.stringify(o));
  const held = new Map(nodes.map((n, i) => [i, Uint8Array.from(n)]));
  const ws = new WebSocket(url);
  ws.binaryType = "arraybuffer";
  const log = [];
  window.publisherLog = log;
  await new Promise((resolve, reject) => {
    ws.onopen = () => ws.send(frame(1, json({ role: "publisher", room: "fleet", token, name: "map server (test)", client_time_ns: Number(nowNs()) })));
    ws.onerror = () => reject(new Error("publisher: no WebSocket connection"));
    ws.onmessage = (e) => {
      const b = new Uint8Array(e.data);
      if (b[5] === 2) {
        clientId = JSON.parse(new TextDecoder().decode(b.subarray(40))).client_id;
        resolve();
      }
      if (b[5] === 10) reject(new Error(`publisher refused: ${new TextDecoder().decode(b.subarray(40))}`));
    };
  });
  ws.send(frame(3, json({ stream_id: 1, kind: "map" })));
  log.push("welcomed");
  let snapshots = 0;
  const snapshot = () => {
    const list = [...held.values()];
    list.forEach((p, i) => ws.send(frame(8, p, i === 0 ? 3 : 2)));
    log.push(`snapshot of ${list.length} nodes`);
    if (snapshots++ === 0) {
      setTimeout(() => {
        held.set(4, Uint8Array.from(newer));
        ws.send(frame(8, held.get(4)));
        log.push("node (1, 1) version 2");
      }, 2000);
      setTimeout(() => {
        held.delete(8);
        ws.send(frame(8, Uint8Array.from(removal)));
        log.push("node (2, 2) removed");
      }, 3000);
    }
  };
  ws.onmessage = (e) => {
    const b = new Uint8Array(e.data);
    if (b[5] === 10) log.push(`refused: ${new TextDecoder().decode(b.subarray(40))}`);
    if (b[5] !== 7) return;
    const control = JSON.parse(new TextDecoder().decode(b.subarray(40)));
    if (control.action === "keyframe") snapshot();
  };
  let k = 0;
  setInterval(() => {
    if (ws.readyState === WebSocket.OPEN) ws.send(frame(8, Uint8Array.from(robots[k++ % robots.length])));
  }, 200);
}

// ----- clip: the page served from dist, a clip built from the formats (docs/wire-format.md, docs/viewer.md)

const kTypes = { ".html": "text/html", ".js": "text/javascript", ".css": "text/css", ".wasm": "application/wasm", ".json": "application/json" };

function startStaticServer() {
  return new Promise((resolveUrl, reject) => {
    const s = createServer((req, res) => {
      const path = decodeURIComponent(new URL(req.url, "http://x").pathname);
      if (path === "/status") {
        res.writeHead(200, { "content-type": "application/json" }).end('{"rooms":[]}');
        return;
      }
      const file = resolve(dist, "." + (path === "/" ? "/index.html" : path));
      if (!file.startsWith(dist) || !existsSync(file)) {
        res.writeHead(404).end();
        return;
      }
      res.writeHead(200, { "content-type": kTypes[extname(file)] ?? "application/octet-stream" }).end(readFileSync(file));
    });
    server = s;
    s.once("error", reject);
    s.listen(0, "127.0.0.1", () => resolveUrl(`http://127.0.0.1:${s.address().port}/`));
  });
}

// CRC-32C (Castagnoli), as the wire header's checksum.
const kCrcTable = (() => {
  const t = new Uint32Array(256);
  for (let i = 0; i < 256; ++i) {
    let c = i;
    for (let k = 0; k < 8; ++k) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1;
    t[i] = c >>> 0;
  }
  return t;
})();
function crc32c(bytes, seed = 0) {
  let c = ~seed >>> 0;
  for (const b of bytes) c = kCrcTable[(c ^ b) & 0xff] ^ (c >>> 8);
  return ~c >>> 0;
}

/** A wire message: the 40-byte header (magic "TMSH", version 1, type, flags, stream, sender, sequence, time) and the payload. */
function message(type, payload, { flags = 0, streamId = 1, senderId = 7, sequence = 0, timeNs = 0n } = {}) {
  const out = new Uint8Array(40 + payload.length);
  const v = new DataView(out.buffer);
  v.setUint32(0, 0x48534d54, true);
  out[4] = 1;
  out[5] = type;
  v.setUint16(6, flags, true);
  v.setUint32(8, streamId, true);
  v.setUint32(12, senderId, true);
  v.setBigUint64(16, BigInt(sequence), true);
  v.setBigInt64(24, BigInt(timeNs), true);
  v.setUint32(32, payload.length, true);
  out.set(payload, 40);
  v.setUint32(36, crc32c(payload, crc32c(out.subarray(0, 36))), true);
  return out;
}

class Bytes {
  constructor() {
    this.parts = [];
  }
  push(size, write) {
    const b = new Uint8Array(size);
    write(new DataView(b.buffer));
    this.parts.push(b);
    return this;
  }
  u8(x) { return this.push(1, (v) => v.setUint8(0, x)); }
  u16(x) { return this.push(2, (v) => v.setUint16(0, x, true)); }
  u32(x) { return this.push(4, (v) => v.setUint32(0, x, true)); }
  i32(x) { return this.push(4, (v) => v.setInt32(0, x, true)); }
  f32(x) { return this.push(4, (v) => v.setFloat32(0, x, true)); }
  f64(x) { return this.push(8, (v) => v.setFloat64(0, x, true)); }
  u64(x) { return this.push(8, (v) => v.setBigUint64(0, BigInt(x), true)); }
  bytes(b) { this.parts.push(Uint8Array.from(b)); return this; }
  done() {
    const n = this.parts.reduce((s, p) => s + p.length, 0);
    const out = new Uint8Array(n);
    let at = 0;
    for (const p of this.parts) out.set(p, at), (at += p.length);
    return out;
  }
}

const kNodeM = 12.7;
const kGrid = 8; // quads per node side
const height = (x, y) => 1.5 * Math.sin(x / 9) + 1.2 * Math.cos(y / 7);

/** A map node (TMND) of the clip: the ground's height field (zlib), the JPEG, a few coloured posts of points (zlib). */
function mapNode(ix, iy, version, jpeg, originZ = 0) {
  const verts = new Bytes().u32((kGrid + 1) ** 2);
  for (let j = 0; j <= kGrid; ++j) {
    for (let i = 0; i <= kGrid; ++i) {
      const x = (i / kGrid) * kNodeM, y = (j / kGrid) * kNodeM;
      verts.f32(x).f32(y).f32(height(ix * kNodeM + x, iy * kNodeM + y) - originZ).f32(i / kGrid).f32(1 - j / kGrid);
    }
  }
  const idx = new Bytes().u32(2 * kGrid * kGrid);
  for (let j = 0; j < kGrid; ++j) {
    for (let i = 0; i < kGrid; ++i) {
      const a = j * (kGrid + 1) + i;
      idx.u32(a).u32(a + 1).u32(a + kGrid + 2).u32(a).u32(a + kGrid + 2).u32(a + kGrid + 1);
    }
  }
  const xyz = [], rgb = [];
  for (let p = 0; p < 4; ++p) {
    const px = 2 + ((p * 3.1 + version) % 9), py = 2 + ((p * 5.3) % 9);
    for (let k = 0; k < 60; ++k) {
      xyz.push(px + 0.2 * Math.cos(k), py + 0.2 * Math.sin(k), height(ix * kNodeM + px, iy * kNodeM + py) - originZ + k * 0.05);
      rgb.push(200, 60 + 3 * k, 40);
    }
  }
  const pts = new Bytes().u32(xyz.length / 3);
  for (const v of xyz) pts.f32(v);
  const points = pts.bytes(rgb).done();
  const parts = [
    [1, 1, points],
    [2, 2, jpeg],
    [3, 1, verts.done()],
    [4, 1, idx.done()],
  ];
  const b = new Bytes().bytes([0x54, 0x4d, 0x4e, 0x44]).u8(1).u8(0).u16(0).i32(ix).i32(iy).f32(kNodeM).u32(parts.length).u64(version).f64(originZ);
  for (const [kind, compression, raw] of parts) {
    const stored = compression === 1 ? new Uint8Array(deflateSync(raw)) : raw;
    b.u8(kind).u8(compression).u16(0).u32(raw.length).u32(stored.length).bytes(stored);
  }
  return { payload: b.done(), points: xyz.length / 3, triangles: 2 * kGrid * kGrid };
}

function removedNode(ix, iy, version) {
  return new Bytes().bytes([0x54, 0x4d, 0x4e, 0x44]).u8(1).u8(1).u16(0).i32(ix).i32(iy).f32(kNodeM).u32(0).u64(version).f64(0).done();
}

/** Robot r at time t: circling the map's middle, radius 8 + 6 r, 2.5 m/s. */
function robotAt(r, t) {
  const radius = 8 + 6 * r, w = 2.5 / radius, a = w * t + r * 2;
  const x = 19 + radius * Math.cos(a), y = 19 + radius * Math.sin(a);
  return { x, y, z: height(x, y) + 0.3, yaw: a + Math.PI / 2 };
}

function robotsPayload(t) {
  const b = new Bytes().bytes([0x54, 0x4d, 0x46, 0x52]).u8(1).u8(0).u16(0).u32(2);
  for (const r of [1, 2]) {
    const p = robotAt(r, t);
    b.u32(r).u32(0).f64(t).f64(p.x).f64(p.y).f64(p.z).f64(p.yaw);
  }
  return b.done();
}

/** The map as the relay's publisher sends it: the 3 x 3 nodes (index iy * 3 + ix), node (1, 1)'s version 2, node (2, 2)'s removal, 60 s of robots. */
function buildStream(jpeg) {
  const nodes = [];
  for (let iy = 0; iy < 3; ++iy) for (let ix = 0; ix < 3; ++ix) nodes.push(Array.from(mapNode(ix, iy, 1, jpeg).payload));
  const robots = [];
  for (let k = 0; k <= 300; ++k) robots.push(Array.from(robotsPayload(k * 0.2)));
  return { nodes, newer: Array.from(mapNode(1, 1, 2, jpeg, 0.5).payload), removal: Array.from(removedNode(2, 2, 2)), robots };
}

/** The clip, and what the page should hold after one pass of it. */
function buildClip(jpeg) {
  const messages = [message(3, new TextEncoder().encode('{"stream_id":1,"kind":"map"}'), { timeNs: 0n })];
  const t0 = 1_000_000_000n;
  let seq = 0;
  const put = (payload, tS, flags = 0) => messages.push(message(8, payload, { flags, sequence: seq++, timeNs: t0 + BigInt(Math.round(tS * 1e9)) }));
  const want = { nodes: 0, points: 0, triangles: 0, replaced: 0, removed: 0 };
  const held = new Map();
  let n = 0;
  for (let iy = 0; iy < 3; ++iy) {
    for (let ix = 0; ix < 3; ++ix) {
      const node = mapNode(ix, iy, 1, jpeg);
      put(node.payload, 0.3 * n++, n === 1 ? 3 : 2); // a snapshot, its first message the start
      held.set(`${ix},${iy}`, node);
    }
  }
  const newer = mapNode(1, 1, 2, jpeg, 0.5);
  put(newer.payload, 4);
  held.set("1,1", newer);
  want.replaced = 1;
  put(removedNode(2, 2, 2), 5);
  held.delete("2,2");
  want.removed = 1;
  for (let k = 0; k <= 300; ++k) put(robotsPayload(k * 0.2), k * 0.2); // 60 s: the checks end within one pass
  messages.sort((a, b) => Number(new DataView(a.buffer).getBigInt64(24, true) - new DataView(b.buffer).getBigInt64(24, true)));
  want.nodes = held.size;
  for (const node of held.values()) want.points += node.points, want.triangles += node.triangles;
  const size = messages.reduce((s, m) => s + m.length, 0);
  const clip = new Uint8Array(size);
  let at = 0;
  for (const m of messages) clip.set(m, at), (at += m.length);
  return { clip, want };
}

// ----- checks

async function shot(page, name) {
  const png = await page.screenshot({ type: "png" });
  writeFileSync(resolve(artifacts, `${name}.png`), png);
  return decodePng(png);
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

async function waitFleet(page, predicate, ms, what) {
  const t0 = Date.now();
  for (;;) {
    const s = await stats(page);
    if (s && s.fleet && predicate(s.fleet, s)) return s.fleet;
    if (Date.now() - t0 > ms) throw new Error(`${what} (last map stats: ${JSON.stringify(s && s.fleet)}${s && s.error ? `, error: ${s.error}` : ""})`);
    await page.waitForTimeout(200);
  }
}

/** Live: the map server's nodes with a view and those whose view has a texture part (GET /fleet/nodes, /fleet/node/). */
async function serverNodes(pageUrl) {
  const token = encodeURIComponent(pageUrl.searchParams.get("token") ?? "");
  const list = await (await fetch(`${pageUrl.origin}/fleet/nodes?token=${token}`)).json();
  let nodes = 0, textured = 0;
  for (const { ix, iy } of list) {
    const r = await fetch(`${pageUrl.origin}/fleet/node/${ix}_${iy}?token=${token}`);
    if (r.status === 404) continue; // no view yet
    if (!r.ok) throw new Error(`GET /fleet/node/${ix}_${iy}: HTTP ${r.status}`);
    const b = Buffer.from(await r.arrayBuffer());
    if (b.readUInt32LE(0) !== 0x444e4d54 || (b[5] & 1)) continue; // not a node, or removed
    nodes++;
    for (let i = 0, at = 40; i < b.readUInt32LE(20); ++i) {
      if (b[at] === 2) textured++;
      at += 12 + b.readUInt32LE(at + 8);
    }
  }
  return { nodes, textured };
}

const kMiddle = { x: 200, y: 120, width: 640, height: 420 };
const dist2 = (a, b) => Math.hypot(a.x - b.x, a.y - b.y);

async function main() {
  mkdirSync(artifacts, { recursive: true });
  if (!existsSync(resolve(dist, "index.html"))) throw new Error(`${dist}/index.html is missing: run npm run build first`);
  const pageUrl = relayMode ? await startRelay() : clipMode ? await startStaticServer() : await startMapServer();
  const url = new URL(pageUrl);
  if (url.hostname !== "127.0.0.1") throw new Error(`the viewer is served on ${url.hostname}, not 127.0.0.1`);
  log(`map viewer at ${url.origin}${relayMode ? " (relay)" : clipMode ? " (clip)" : `/?room=${url.searchParams.get("room")}&token=***`}`);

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
  await page.goto(relayMode ? `${pageUrl}status` : pageUrl);

  let want = null;
  let jpeg = null;
  if (clipMode) {
    // The ground's picture, encoded by the browser's own JPEG encoder: a checkerboard with a road across.
    jpeg = await page.evaluate(async () => {
      const c = new OffscreenCanvas(128, 128);
      const g = c.getContext("2d");
      for (let y = 0; y < 8; ++y) for (let x = 0; x < 8; ++x) {
        g.fillStyle = (x + y) % 2 ? "#6f9a4a" : "#9cc06a";
        g.fillRect(x * 16, y * 16, 16, 16);
      }
      g.fillStyle = "#505358";
      g.fillRect(0, 56, 128, 16);
      const blob = await c.convertToBlob({ type: "image/jpeg", quality: 0.85 });
      return Array.from(new Uint8Array(await blob.arrayBuffer()));
    });
  }
  if (relayMode) {
    // The publisher first (in a page of its own), then the viewer joins the room.
    want = buildClip(Uint8Array.from(jpeg)).want;
    const publisher = (publisherPage = await context.newPage());
    publisher.on("pageerror", (e) => consoleErrors.push(`publisher: ${e.message}`));
    await publisher.goto(`${pageUrl}status`);
    const wsUrl = `ws://${new URL(pageUrl).host}/room/fleet`;
    void publisher.evaluate(publish, { url: wsUrl, token: kPublishToken, ...buildStream(Uint8Array.from(jpeg)) })
      .catch((err) => { log(`publisher failed: ${err.message}`); consoleErrors.push(`publisher: ${err.message}`); });
    await publisher.waitForTimeout(1500);
    await page.goto(`${pageUrl}?room=fleet&token=${kViewToken}`);
    await page.bringToFront(); // a page in the background gets few animation frames
  } else {
    await page.goto(pageUrl);
  }
  await page.waitForFunction(() => window.telemeshStats !== undefined, null, { timeout: 20_000 });
  if (clipMode && !relayMode) {
    const built = buildClip(Uint8Array.from(jpeg));
    want = built.want;
    writeFileSync(resolve(artifacts, "fleet.tmrec"), built.clip);
    await page.setInputFiles("#open-clip", { name: "fleet.tmrec", mimeType: "application/octet-stream", buffer: Buffer.from(built.clip) });
  }

  await check("the page switches to the map mode; nodes arrive", 60_000, async () => {
    const f = clipMode
      ? await waitFleet(page, (f) => f.nodes === want.nodes && f.nodesReplaced >= 1 && f.nodesRemoved >= 1 && f.decoding === 0, 40_000,
        `the map did not reach ${want.nodes} nodes with one replaced and one removed`)
      : await waitFleet(page, (f) => f.nodes >= 2, 50_000, "fewer than 2 map nodes");
    if (clipMode && (f.points !== want.points || f.triangles !== want.triangles)) {
      throw new Error(`${f.points} points and ${f.triangles} triangles, the clip holds ${want.points} and ${want.triangles}`);
    }
    const ui = await page.evaluate(() => ({
      scan: !document.getElementById("scan-controls").hidden,
      fleet: !document.getElementById("fleet-controls").hidden,
      panel: !document.getElementById("fleet-panel").hidden,
    }));
    if (ui.scan || !ui.fleet || !ui.panel) throw new Error(`map-mode controls: ${JSON.stringify(ui)}`);
    return `${f.nodes} nodes (${f.nodesAdded} added, ${f.nodesReplaced} replaced, ${f.nodesRemoved} removed, ${f.staleNodes} stale), ${f.points} points, ${f.triangles} triangles, ${(f.nodeBytes / 1e3).toFixed(0)} kB`;
  });

  // Before the pictures: a live run's robots drive only while their sources last.
  await check("robots appear and move smoothly", 40_000, async () => {
    const a = await waitFleet(page, (f) => f.robots >= 2 && f.robotPoses.length >= 2, 30_000, "fewer than 2 robots");
    // The overlay's numbers change four times a second: sample them for 4 s, each change once, with its time.
    const samples = [];
    const t0 = Date.now();
    while (Date.now() - t0 < 4000) {
      const s = await stats(page);
      if (!samples.length || s.updatedAtMs !== samples[samples.length - 1].t) samples.push({ t: s.updatedAtMs, poses: s.fleet.robotPoses });
      await page.waitForTimeout(60);
    }
    const moved = [], speeds = [];
    for (const id of a.robotPoses.map((p) => p.id)) {
      const track = samples.map((s) => ({ t: s.t, p: s.poses.find((p) => p.id === id) })).filter((s) => s.p);
      moved.push(dist2(track[0].p, track[track.length - 1].p));
      // Speeds over windows of at least 0.6 s (a frame's timing blurs shorter ones).
      for (let i = 0, j = 0; i < track.length; ++i) {
        while (j < track.length && track[j].t - track[i].t < 600) ++j;
        if (j === track.length) break;
        speeds.push(dist2(track[i].p, track[j].p) / ((track[j].t - track[i].t) / 1000));
      }
    }
    if (Math.min(...moved) < 1) throw new Error(`in 4 s the robots moved ${moved.map((m) => m.toFixed(2)).join(", ")} m`);
    const lo = Math.min(...speeds), hi = Math.max(...speeds);
    // Smooth: the robots drive 2.5 m/s; the shown time runs at 0.5-1.5 times the page's clock. A marker that
    // stood and jumped would show near 0 and far above.
    if (clipMode && (lo < 1 || hi > 5)) throw new Error(`speeds over 0.6 s windows from ${lo.toFixed(2)} to ${hi.toFixed(2)} m/s (driving 2.5 m/s)`);
    return `${a.robots} robots moved ${moved.map((m) => m.toFixed(1)).join(", ")} m in 4 s; ${speeds.length} speeds over 0.6 s windows ${lo.toFixed(2)}-${hi.toFixed(2)} m/s (${samples.length} samples)`;
  });

  await check("the ground is textured and the map fills the view", clipMode ? 30_000 : 190_000, async () => {
    let f;
    if (clipMode) {
      f = await waitFleet(page, (f) => f.texturedNodes === f.nodes && f.nodes > 0, 20_000, "not every node's picture was decoded");
    } else {
      // Live, the map grows while the robots drive, and a node no camera has seen has no picture: once the run has
      // ended, a viewer that joins then (this page, reloaded) gets the snapshot, every node's view once; the map
      // server's region queries tell which nodes it holds and which carry a texture, until the page shows the same.
      // (The page decodes node versions in the order they come, each one: a page that watched the whole run
      // still has hundreds of superseded versions to decode when it ends, on a CPU-rendered headless Chromium.)
      const t0 = Date.now();
      while (!/serving the map/.test(serverLog)) {
        if (Date.now() - t0 > 90_000) throw new Error("the fleet run did not end within 90 s");
        await page.waitForTimeout(500);
      }
      await page.reload();
      await page.waitForFunction(() => window.telemeshStats !== undefined, null, { timeout: 20_000 });
      let want = null;
      for (;;) {
        f = (await stats(page)).fleet;
        if (f.decoding === 0) {
          want = await serverNodes(url);
          if (f.nodes === want.nodes && f.texturedNodes === want.textured) break;
        }
        if (Date.now() - t0 > 180_000) {
          throw new Error(`the page shows ${f.nodes} nodes, ${f.texturedNodes} textured (${f.decoding} decoding); the server holds ${want ? `${want.nodes}, ${want.textured} textured` : "?"}`);
        }
        await page.waitForTimeout(2000);
      }
    }
    await page.waitForTimeout(500);
    const lit = notBackground(await shot(page, "fleet"), kMiddle);
    // The clip's 3 x 3 nodes fill the view; a live run's two robots map two patches about 180 m apart.
    if (lit < (clipMode ? 0.2 : 0.03)) throw new Error(`only ${(lit * 100).toFixed(1)} % of the view shows the map`);
    return `${f.texturedNodes} of ${f.nodes} nodes textured, ${(lit * 100).toFixed(0)} % of the view is map`;
  });

  await check("a click on the overview flies the camera to that node", clipMode ? 20_000 : 45_000, async () => {
    const before = (await stats(page)).fleet.cameraTarget;
    const box = await page.$eval("#fleet-overview", (e) => {
      const r = e.getBoundingClientRect();
      return { x: r.x, y: r.y, w: r.width, h: r.height };
    });
    // The canvas's cell under each point is the page's business: try points until one lands on a node.
    let target = null;
    // Live, the nodes cover only parts of the overview: try a grid of points after the clip's five.
    const points = [[0.2, 0.2], [0.5, 0.5], [0.8, 0.8], [0.2, 0.8], [0.8, 0.2]];
    if (!clipMode) for (let fy = 0.1; fy < 1; fy += 0.2) for (let fx = 0.1; fx < 1; fx += 0.2) points.push([fx, fy]);
    for (const [fx, fy] of points) {
      await page.mouse.click(box.x + fx * box.w, box.y + fy * box.h);
      await page.waitForTimeout(1200);
      const t = (await stats(page)).fleet.cameraTarget;
      if (Math.hypot(t[0] - before[0], t[2] - before[2]) > 2) {
        target = t;
        break;
      }
    }
    if (!target) throw new Error(`the camera target stayed at ${before.join(", ")}`);
    await shot(page, "fleet-overview-click");
    // The target is a node's centre: ENU x = room x, ENU y = -room z, on the 12.7 m grid.
    const ex = target[0] / kNodeM - 0.5, ey = -target[2] / kNodeM - 0.5;
    if (clipMode && (Math.abs(ex - Math.round(ex)) > 0.02 || Math.abs(ey - Math.round(ey)) > 0.02)) {
      throw new Error(`the camera went to ${target.join(", ")}, not a node's centre`);
    }
    return `camera target ${before.join(", ")} -> ${target.join(", ")}`;
  });

  await check("following a robot keeps it at the centre", 20_000, async () => {
    await page.selectOption("#follow", "1");
    await page.waitForTimeout(1500);
    const s = (await stats(page)).fleet;
    const p = s.robotPoses.find((r) => r.id === 1);
    const t = s.cameraTarget;
    const off = Math.hypot(t[0] - p.x, t[2] + p.y);
    if (s.follow !== 1 || off > 0.5) throw new Error(`following ${s.follow}: the target is ${off.toFixed(2)} m from robot 1`);
    await shot(page, "fleet-follow");
    await page.selectOption("#follow", "");
    return `target within ${off.toFixed(2)} m of robot 1`;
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
if (results.some((r) => !r.ok) && publisherPage) {
  const said = await publisherPage.evaluate(() => window.publisherLog).catch(() => null);
  log(`the publisher: ${JSON.stringify(said)}`);
}
if (results.some((r) => !r.ok) && serverLog) log(`the map server said:\n${serverLog.split("\n").slice(-15).join("\n")}`);
await cleanup();
clearTimeout(watchdog);
const passed = results.filter((r) => r.ok).length;
const failed = results.length - passed;
log(`screenshots in ${artifacts}`);
if (process.env.TELEMESH_JUNIT) {
  const esc = (t) => String(t).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;").replace(/"/g, "&quot;");
  const cases = results
    .map((r) => `  <testcase classname="browser-fleet" name="${esc(r.name)}" time="${(r.seconds ?? 0).toFixed(1)}">` +
      (r.ok ? "" : `<failure message="${esc(r.message ?? "failed")}"/>`) + "</testcase>")
    .join("\n");
  writeFileSync(process.env.TELEMESH_JUNIT,
    `<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="browser-fleet" tests="${results.length}" failures="${failed}">\n${cases}\n</testsuite>\n`);
}
log(`map mode browser tests: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
