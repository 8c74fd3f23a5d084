// The viewer page: connects to a relay room (or replays a clip), shows everyone through a jitter buffer in
// the chosen display mode, plays their audio on the same timeline, and keeps the stats overlay and
// window.telemeshStats up to date. A room's kMapUpdate payloads pick the map modes: "TMMU"/"TMSS" the scan
// mode, "TMND"/"TMFR" the map mode (a fleet's map nodes and robots).
import * as THREE from "three";
import { ClipPlayer, ClipRecorder } from "./net/clip";
import { RoomClient } from "./net/room_client";
import type { StreamSource } from "./protocol/types";
import type { DecodeStats } from "./net/frame_decoder";
import { AudioPlayer } from "./view/audio";
import { decodeMapNode, fleetPayloadKind, parseFleetRobots } from "./protocol/map_node";
import { FLAG_KEYFRAME, FLAG_SNAPSHOT, HEADER_SIZE, MessageType, parseHeader } from "./protocol/wire";
import { download, stamp } from "./view/export";
import { FleetCamera, FleetOverview, FleetView, robotColour } from "./view/fleet_view";
import { JitterBuffer } from "./view/jitter";
import { matrixFromRowMajor } from "./view/people";
import { MODES, Viewer, type Mode } from "./view/viewer";
import { setupXr } from "./view/xr";

function el<T extends HTMLElement>(id: string): T {
  const e = document.getElementById(id);
  if (!e) throw new Error(`viewer page: element #${id} is missing`);
  return e as T;
}

const params = new URLSearchParams(location.search);
const scaleParam = Number(params.get("scale"));
const viewer = new Viewer(el("view"), {
  pixelRatio: scaleParam > 0 ? scaleParam : undefined,
  floor: params.has("floor") ? params.get("floor") !== "0" : undefined,
});
const jitter = new JitterBuffer();
const recorder = new ClipRecorder();
let source: (StreamSource & { readonly decodeStats: DecodeStats }) | null = null;
let sourceKind: "none" | "room" | "clip" = "none";
let connected = false;
let paused = false;
let lastLatencyMs = NaN;
let lastError = "";
const shown: number[] = []; // times (ms) frames were shown, for fps
let framesShown = 0;
const audio = new AudioPlayer(
  () => source?.nowRelayNs() ?? 0n,
  () => jitter.delayMs,
  (ms) => jitter.observe(ms, performance.now()),
);

// ----- scan mode: the map growing by block deltas, the scan's camera, its picture, pause and bird's-eye

let scanUi = false;
const scanCounters = { updates: 0, snapshots: 0, blocksApplied: 0, removed: 0, bytes: 0, states: 0, images: 0 };
let scanPaused = false;
let scanLatencyMs = NaN;
// The map and the camera redraw at most kScanRedrawMs apart: on a CPU renderer a redraw of a large map takes
// longer than the updates' interval, and the page would fall behind the scan.
const kScanRedrawMs = 250;
let scanDirty = false;
let lastScanRedrawMs = 0;
let scanImageUrl = "";
let userMovedCamera = false;
let lastAutoFitMs = 0;
viewer.controls.addEventListener("start", () => (userMovedCamera = true));

function enableScanUi(): void {
  if (scanUi) return;
  scanUi = true;
  viewer.fogEnabled = false;
  el("scan-controls").hidden = false;
  el("scan-panel").hidden = false;
  viewer.invalidate();
}

function clearScan(): void {
  viewer.map.clear();
  viewer.scan.clear();
  scanPaused = false;
  for (const k of Object.keys(scanCounters) as (keyof typeof scanCounters)[]) scanCounters[k] = 0;
  if (scanImageUrl) URL.revokeObjectURL(scanImageUrl);
  scanImageUrl = "";
}

// ----- map mode: a fleet's map (nodes: ground mesh, texture, points) and its robots, live

let fleetUi = false;
const fleet = new FleetView();
viewer.content.add(fleet.group);
const fleetCamera = new FleetCamera(viewer.camera, viewer.controls.target);
let fleetOverview: FleetOverview | null = null;
// Nodes decode in arrival order (the zlib parts inflate asynchronously): one chain.
let fleetChain: Promise<void> = Promise.resolve();
let fleetDecoding = 0;
let fleetErrors = 0;
let fleetLatencyMs = NaN;
let fleetFramed = false;
let fleetNodesAtFit = 0;
let lastFleetMs = 0;
let lastFleetRedrawMs = 0;
let lastOverviewMs = 0;
// A CPU renderer redraws the moving robots at most 10 times a second.
const kFleetRedrawMs = viewer.gpu.software ? 100 : 0;
// Set while the room client handles a fleet payload it does not know, so that its protocol error is not shown.
let fleetMessageInFlight = false;

function hideFloor(): void {
  // The room's floor grid (24 m at height 0) would cut through a map's terrain.
  viewer.scene.traverse((o) => {
    if (o instanceof THREE.GridHelper && o.parent) o.parent.visible = false;
  });
  viewer.invalidate();
}

function enableFleetUi(): void {
  if (fleetUi) return;
  fleetUi = true;
  // A fleet room is no scan: the scan's controls go.
  scanUi = false;
  el("scan-controls").hidden = true;
  el("scan-panel").hidden = true;
  el("fleet-controls").hidden = false;
  el("fleet-panel").hidden = false;
  viewer.fogEnabled = false;
  hideFloor();
  // Maps span hundreds of metres.
  viewer.camera.near = 0.3;
  viewer.camera.far = Math.max(viewer.camera.far, 5000);
  viewer.camera.updateProjectionMatrix();
  fleetOverview = new FleetOverview(el<HTMLCanvasElement>("fleet-overview"), fleet, (ix, iy) => {
    const centre = fleet.nodeCentre(ix, iy);
    if (!centre) return;
    followSelect.value = "";
    fleetCamera.flyTo(centre, performance.now());
    userMovedCamera = true;
  });
  viewer.invalidate();
}

function clearFleet(): void {
  fleet.clear();
  fleetChain = Promise.resolve();
  fleetDecoding = 0;
  fleetErrors = 0;
  fleetLatencyMs = NaN;
  fleetFramed = false;
  fleetNodesAtFit = 0;
  fleetCamera.follow = null;
}

function fitFleet(): void {
  const box = fleet.bounds();
  if (!box) return;
  fleetCamera.frame(box);
  viewer.controls.update();
  viewer.invalidate();
  fleetFramed = true;
  fleetNodesAtFit = fleet.nodeCount;
}

/** The raw hook: a kMapUpdate message whose payload is a map node (TMND) or the robots' state (TMFR). */
function onFleetMessage(s: StreamSource, message: Uint8Array): void {
  if (message.byteLength < HEADER_SIZE + 4 || message[5] !== MessageType.mapUpdate) return;
  let header;
  try {
    header = parseHeader(message);
  } catch {
    return; // the source reports it
  }
  const payload = message.subarray(HEADER_SIZE, HEADER_SIZE + header.payloadSize);
  const kind = fleetPayloadKind(payload);
  if (!kind) return;
  fleetMessageInFlight = true;
  queueMicrotask(() => (fleetMessageInFlight = false));
  enableFleetUi();
  if (header.captureTimeNs > 0n) fleetLatencyMs = Number(s.nowRelayNs() - header.captureTimeNs) / 1e6;
  const snapshotStart = (header.flags & FLAG_SNAPSHOT) !== 0 && (header.flags & FLAG_KEYFRAME) !== 0;
  if (kind === "robots") {
    try {
      fleet.applyRobots(parseFleetRobots(payload).robots);
    } catch (err) {
      fleetErrors++;
      showError("decode", err instanceof Error ? err.message : String(err));
    }
    return;
  }
  const bytes = payload.slice();
  fleetDecoding++;
  fleetChain = fleetChain
    .then(async () => {
      const node = await decodeMapNode(bytes);
      if (source !== s) return; // another source took over meanwhile
      fleet.applyNode(node, performance.now(), snapshotStart);
      scanDirty = true;
    })
    .catch((err) => {
      if (source !== s) return;
      fleetErrors++;
      showError("decode", err instanceof Error ? err.message : String(err));
    })
    .finally(() => {
      if (source === s) fleetDecoding--;
    });
}

// ----- errors, in words

const kErrorWords: Record<string, string> = {
  auth: "The relay refused the token",
  room: "The relay refused the room",
  limit: "The relay is full",
  protocol: "The relay and the viewer disagree on the protocol",
  behind: "The viewer fell behind and was disconnected",
  unreachable: "Cannot reach the relay",
  closed: "The relay closed the connection",
  decode: "A frame could not be decoded",
  clip: "The clip cannot be played",
};

function showError(code: string, message: string): void {
  const words = kErrorWords[code] ?? `Error (${code})`;
  lastError = `${words}: ${message}`;
  const box = el("error");
  box.textContent = lastError;
  box.hidden = false;
}

function clearError(): void {
  lastError = "";
  el("error").hidden = true;
}

// ----- sources

function attach(s: StreamSource & { readonly decodeStats: DecodeStats }, kind: "room" | "clip"): void {
  source?.close();
  audio.close();
  jitter.clear();
  viewer.people.clear();
  clearScan();
  clearFleet();
  source = s;
  sourceKind = kind;
  connected = false;
  s.on("welcome", () => {
    connected = true;
    clearError();
  });
  s.on("streamInfo", (info) => {
    if (info.kind === "map") {
      // A scan's map (its first update turns the scan's controls on) or a fleet's (the map mode).
      viewer.map.place(matrixFromRowMajor(info.T_room_rig));
    } else if (info.kind === "scan") {
      viewer.scan.place(matrixFromRowMajor(info.T_room_rig));
      enableScanUi();
    } else {
      viewer.people.setInfo(info);
    }
  });
  s.on("mapUpdate", (u) => {
    enableScanUi();
    const r = viewer.map.applyBlocks(u.blocks, u.snapshotStart);
    scanCounters.updates++;
    if (u.snapshotStart) scanCounters.snapshots++;
    scanCounters.blocksApplied += r.added + r.replaced;
    scanCounters.removed += r.removed;
    scanCounters.bytes += u.bytes;
    scanDirty = true;
    // Follow the growing map until the user takes the camera.
    const now = performance.now();
    if (!userMovedCamera && now - lastAutoFitMs > 2000) {
      lastAutoFitMs = now;
      viewer.fitCamera();
    }
  });
  s.on("scanState", (state, _info, latencyMs) => {
    scanLatencyMs = latencyMs;
    viewer.scan.show(state);
    scanDirty = true;
    scanCounters.states++;
    scanPaused = state.paused;
    scanPauseButton.textContent = scanPaused ? "resume scan" : "pause scan";
    scanPauseButton.classList.toggle("active", scanPaused);
    if (state.jpeg) {
      scanCounters.images++;
      if (scanImageUrl) URL.revokeObjectURL(scanImageUrl);
      scanImageUrl = URL.createObjectURL(new Blob([state.jpeg as BlobPart], { type: "image/jpeg" }));
      el<HTMLImageElement>("scan-image").src = scanImageUrl;
    }
    el("scan-info").textContent =
      `frame ${state.frameIndex} · ${state.tracking}${state.paused ? " · paused" : ""}\n` +
      `${viewer.map.size} blocks · ${viewer.map.triangles.toLocaleString("en")} triangles`;
  });
  s.on("mesh", (frame, latencyMs) => {
    lastLatencyMs = latencyMs;
    jitter.push(frame, latencyMs, performance.now());
  });
  s.on("audio", (packet) => {
    // The packet's last sample was captured one packet duration after its stamp.
    const durationMs = (packet.samplesPerChannel / packet.sampleRate) * 1000;
    jitter.observe(Number(s.nowRelayNs() - packet.captureTimeNs) / 1e6 - durationMs, performance.now());
    audio.push(packet);
  });
  s.on("raw", (message) => {
    recorder.observe(message);
    onFleetMessage(s, message);
  });
  s.on("error", (e) => {
    // The room client does not know the fleet's payloads; the raw hook above handled them.
    if (fleetMessageInFlight && e.code === "protocol") return;
    // A decode error on one frame is reported but the stream goes on.
    showError(e.code, e.message);
  });
  s.on("close", (e) => {
    if (source !== s) return;
    const wasConnected = connected;
    connected = false;
    if (wasConnected && kind === "room") showError("closed", e.reason);
  });
}

function connect(room: string, token: string): void {
  room = room.trim();
  if (!/^[A-Za-z0-9_.-]{1,64}$/.test(room)) {
    showError("room", `'${room}' is not a room name (1-64 characters of A-Z a-z 0-9 _ . -)`);
    return;
  }
  const relay = params.get("relay") ?? `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}`;
  const url = `${relay.replace(/\/$/, "")}/room/${room}`;
  const maxKbps = Number(params.get("maxKbps") ?? 0) || 0;
  try {
    attach(new RoomClient({ url, token, name: "web viewer", maxKbps }), "room");
    tierSelect.value = "-1";
  } catch (err) {
    showError("unreachable", err instanceof Error ? err.message : String(err));
  }
}

// ----- controls

const roomInput = el<HTMLInputElement>("room");
const tokenInput = el<HTMLInputElement>("token");
roomInput.value = params.get("room") ?? "demo";
tokenInput.value = params.get("token") ?? "";
el<HTMLFormElement>("connect").addEventListener("submit", (e) => {
  e.preventDefault();
  clearError();
  connect(roomInput.value, tokenInput.value);
});

// The room picker: the rooms the relay has now (its status page lists names, never tokens).
void fetch(new URL("status", location.href))
  .then((r) => (r.ok ? r.json() : null))
  .then((status: { rooms?: { name?: string }[] } | null) => {
    const list = el("rooms");
    for (const room of status?.rooms ?? []) {
      if (typeof room.name !== "string") continue;
      const option = document.createElement("option");
      option.value = room.name;
      list.appendChild(option);
    }
  })
  .catch(() => {});

const tierSelect = el<HTMLSelectElement>("tier");
tierSelect.addEventListener("change", () => {
  source?.setTier(Number(tierSelect.value)); // -1: back to the best tier the link holds
});

const modeSelect = el<HTMLSelectElement>("mode");
function setMode(mode: Mode): void {
  viewer.setMode(mode);
  if (fleetUi) hideFloor();
  modeSelect.value = mode;
  const holo = mode === "hologram-pyramid" || mode === "hologram-z";
  el("holo-controls").hidden = !holo;
  for (const e of document.querySelectorAll<HTMLElement>(".pyramid-only")) e.hidden = mode !== "hologram-pyramid";
  el("xr-controls").hidden = mode !== "xr";
  const url = new URL(location.href);
  url.searchParams.set("mode", mode);
  history.replaceState(null, "", url);
}
modeSelect.addEventListener("change", () => setMode(modeSelect.value as Mode));

const prismSize = el<HTMLInputElement>("prism-size");
const prismDistance = el<HTMLInputElement>("prism-distance");
const onPrism = () => {
  viewer.pyramid = { size: Number(prismSize.value), distance: Number(prismDistance.value) };
  viewer.invalidate();
};
prismSize.addEventListener("input", onPrism);
prismDistance.addEventListener("input", onPrism);
const mirror = el<HTMLInputElement>("mirror");
mirror.addEventListener("change", () => {
  viewer.mirror = mirror.checked;
  viewer.invalidate();
});
el("fullscreen").addEventListener("click", () => {
  if (document.fullscreenElement) void document.exitFullscreen();
  else void document.documentElement.requestFullscreen();
});
el("fit").addEventListener("click", () => (fleetUi ? fitFleet() : viewer.fitCamera()));
const followSelect = el<HTMLSelectElement>("follow");
followSelect.addEventListener("change", () => {
  fleetCamera.follow = followSelect.value === "" ? null : Number(followSelect.value);
  if (fleetCamera.follow !== null) {
    userMovedCamera = true;
    // From the whole map's distance a robot is a dot: come closer, keeping the direction.
    const offset = viewer.camera.position.clone().sub(viewer.controls.target);
    if (offset.length() > 60) viewer.camera.position.copy(viewer.controls.target).add(offset.setLength(40));
  }
  viewer.invalidate();
});
const followParam = params.get("follow");
/** Adds a "follow robot N" choice for every robot seen; applies ?follow=N once robot N exists. */
function updateFollowChoices(): void {
  for (const id of fleet.robotIds()) {
    if (followSelect.querySelector(`option[value="${id}"]`)) continue;
    const option = document.createElement("option");
    option.value = String(id);
    option.textContent = `follow robot ${id}`;
    option.style.color = `#${robotColour(id).toString(16).padStart(6, "0")}`;
    followSelect.appendChild(option);
    if (followParam === String(id)) {
      followSelect.value = option.value;
      fleetCamera.follow = id;
      userMovedCamera = true;
    }
  }
}
const pauseButton = el<HTMLButtonElement>("pause");
pauseButton.addEventListener("click", () => {
  paused = !paused;
  viewer.paused = paused;
  pauseButton.textContent = paused ? "play" : "pause";
  pauseButton.classList.toggle("active", paused);
});
const scanPauseButton = el<HTMLButtonElement>("scan-pause");
scanPauseButton.addEventListener("click", () => {
  if (source instanceof RoomClient) source.control(scanPaused ? "resume" : "pause");
});
const birdsEyeButton = el<HTMLButtonElement>("birds-eye");
birdsEyeButton.addEventListener("click", () => {
  viewer.setBirdsEye(!viewer.birdsEye);
  birdsEyeButton.classList.toggle("active", viewer.birdsEye);
});
const soundButton = el<HTMLButtonElement>("sound");
soundButton.addEventListener("click", async () => {
  await audio.toggle();
  soundButton.textContent = audio.state === "playing" ? "sound off" : "sound on";
});
if (!audio.supported) soundButton.disabled = true;
el("save-glb").addEventListener("click", async () => {
  if (viewer.people.count === 0) return showError("decode", "no frame to save yet");
  try {
    const snapshot = viewer.people.snapshot();
    const { exportGlb } = await import("./view/glb");
    download(await exportGlb(snapshot), `telemesh-${stamp()}.glb`);
  } catch (err) {
    showError("decode", `saving the GLB failed: ${err instanceof Error ? err.message : String(err)}`);
  }
});
const recordButton = el<HTMLButtonElement>("record");
recordButton.addEventListener("click", () => {
  if (!recorder.recording) {
    recorder.start();
    recordButton.textContent = "stop";
    recordButton.classList.add("active");
    return;
  }
  const blob = recorder.stop();
  recordButton.textContent = "record";
  recordButton.classList.remove("active");
  if (blob) download(blob, `telemesh-${stamp()}.tmrec`);
});
el<HTMLInputElement>("open-clip").addEventListener("change", async (e) => {
  const input = e.target as HTMLInputElement;
  const file = input.files?.[0];
  input.value = "";
  if (!file) return;
  try {
    const player = new ClipPlayer(new Uint8Array(await file.arrayBuffer()), file.name);
    clearError();
    attach(player, "clip");
  } catch (err) {
    showError("clip", err instanceof Error ? err.message : String(err));
  }
});
window.addEventListener("keydown", (e) => {
  if (e.target instanceof HTMLInputElement && (e.target.type === "text" || e.target.type === "password")) return;
  if (e.key === "h") document.body.classList.toggle("ui-hidden");
});
if (params.get("ui") === "0") document.body.classList.add("ui-hidden");
setupXr(viewer, el("xr-ar"), el("xr-vr"), el("xr-note"));

// "scan" is the 3d mode with the scan's controls (they also appear by themselves for a scan's room).
const scanParam = params.get("mode") === "scan";
if (scanParam) enableScanUi();
// "map" is the 3d mode with the map mode's controls (they also appear by themselves for a fleet's room).
const mapParam = params.get("mode") === "map";
if (mapParam) enableFleetUi();
const startMode = (scanParam || mapParam ? "3d" : params.get("mode") ?? "3d") as Mode;
if (!MODES.includes(startMode)) showError("room", `mode '${startMode}' is not one of ${MODES.join(", ")}`);
setMode(MODES.includes(startMode) ? startMode : "3d");
if (mapParam) {
  // setMode keeps the mode=map the page was opened with.
  const url = new URL(location.href);
  url.searchParams.set("mode", "map");
  history.replaceState(null, "", url);
}

// ----- the render loop

viewer.renderer.setAnimationLoop((t: number) => {
  if (fleetUi) {
    const dtS = lastFleetMs ? (t - lastFleetMs) / 1000 : 0;
    lastFleetMs = t;
    const robotsMoved = fleet.advance(dtS);
    const cameraMoved = fleetCamera.update(t, fleet);
    // Frame the first nodes (or robots), then follow the growing map until the user takes the camera.
    const grew = fleet.nodeCount > fleetNodesAtFit;
    if (!fleetFramed || (!userMovedCamera && fleetCamera.follow === null && !fleetCamera.flying && grew && t - lastAutoFitMs > 2000)) {
      lastAutoFitMs = t;
      fitFleet();
    }
    if ((robotsMoved || cameraMoved) && t - lastFleetRedrawMs >= kFleetRedrawMs) {
      lastFleetRedrawMs = t;
      viewer.invalidate();
    }
    if (fleetOverview && t - lastOverviewMs >= 250) {
      lastOverviewMs = t;
      const target = viewer.controls.target;
      fleetOverview.draw(performance.now(), [target.x, -target.z]);
    }
  }
  if (scanDirty && t - lastScanRedrawMs >= kScanRedrawMs) {
    scanDirty = false;
    lastScanRedrawMs = t;
    viewer.invalidate();
  }
  if (source && !paused) {
    for (const f of jitter.take(source.nowRelayNs())) {
      viewer.people.show(f);
      viewer.invalidate();
      shown.push(performance.now());
      framesShown++;
    }
  }
  viewer.render(t);
});

// ----- stats

declare global {
  interface Window {
    telemeshStats: Record<string, unknown>;
  }
}

const statsBox = el("stats");
function updateStats(): void {
  const now = performance.now();
  while (shown.length > 0 && shown[0]! < now - 1000) shown.shift();
  const s = source?.stats;
  const audioWords = {
    unsupported: "off (this browser has no WebCodecs AudioDecoder)",
    waiting: "waiting for 'sound on'",
    muted: "muted",
    playing: "playing",
  }[audio.state];
  const stats = {
    source: sourceKind,
    connected,
    mode: viewer.mode,
    senders: viewer.people.count,
    fps: shown.length,
    kbps: Math.round(s?.kbps ?? 0),
    latencyMs: Number.isFinite(lastLatencyMs) ? Math.round(lastLatencyMs * 10) / 10 : null,
    playoutDelayMs: Math.round(jitter.delayMs),
    triangles: viewer.people.triangles,
    meshFrames: s?.meshFrames ?? 0,
    framesShown,
    droppedFrames: s?.droppedFrames ?? 0,
    decoderDropped: source?.decodeStats.dropped ?? 0,
    decodeMs: Math.round((source?.decodeStats.decodeMs ?? 0) * 10) / 10,
    textureMs: Math.round((source?.decodeStats.textureMs ?? 0) * 10) / 10,
    skippedFrames: jitter.skipped,
    audio: audio.state,
    audioPackets: s?.audioPackets ?? 0,
    audioDecoded: audio.decoded,
    audioScheduled: audio.scheduled,
    audioLatencyMs: Number.isFinite(audio.latencyMs) ? Math.round(audio.latencyMs) : null,
    audioLate: audio.late,
    audioTrimmed: audio.trimmed,
    recording: recorder.recording,
    recordedBytes: recorder.bytes,
    paused,
    scan: scanUi
      ? {
          mapBlocks: viewer.map.size,
          mapTriangles: viewer.map.triangles,
          mapUpdates: scanCounters.updates,
          snapshots: scanCounters.snapshots,
          blocksApplied: scanCounters.blocksApplied,
          blocksRemoved: scanCounters.removed,
          mapBytes: scanCounters.bytes,
          states: scanCounters.states,
          images: scanCounters.images,
          frame: viewer.scan.state?.frameIndex ?? null,
          tracking: viewer.scan.state?.tracking ?? null,
          paused: scanPaused,
          latencyMs: Number.isFinite(scanLatencyMs) ? Math.round(scanLatencyMs) : null,
          trajectoryPoints: (viewer.scan.state?.trajectory.length ?? 0) / 3,
          frustumVisible: viewer.scan.frustum.visible,
          birdsEye: viewer.birdsEye,
          imageShown: (el<HTMLImageElement>("scan-image").naturalWidth ?? 0) > 0,
        }
      : null,
    fleet: fleetUi
      ? {
          nodes: fleet.nodeCount,
          points: fleet.points,
          triangles: fleet.triangles,
          robots: fleet.robotCount,
          updates: fleet.counters.nodeUpdates + fleet.counters.robotUpdates,
          nodeUpdates: fleet.counters.nodeUpdates,
          robotUpdates: fleet.counters.robotUpdates,
          nodesAdded: fleet.counters.added,
          nodesReplaced: fleet.counters.replaced,
          nodesRemoved: fleet.counters.removed,
          staleNodes: fleet.counters.stale,
          snapshots: fleet.counters.snapshots,
          nodeBytes: fleet.counters.bytes,
          texturedNodes: fleet.nodeList().filter((n) => n.textured).length,
          decoding: fleetDecoding,
          errors: fleetErrors,
          latencyMs: Number.isFinite(fleetLatencyMs) ? Math.round(fleetLatencyMs) : null,
          follow: fleetCamera.follow,
          robotPoses: fleet.robotPoses().map((p) => ({
            id: p.id,
            x: Math.round(p.x * 100) / 100,
            y: Math.round(p.y * 100) / 100,
            z: Math.round(p.z * 100) / 100,
            yawRad: Math.round(p.yawRad * 1000) / 1000,
          })),
          cameraTarget: viewer.controls.target.toArray().map((v) => Math.round(v * 100) / 100),
          overviewShown: !el("fleet-panel").hidden,
        }
      : null,
    error: lastError,
    personRect: viewer.peopleRect(),
    pyramidViews: viewer.pyramidViews(),
    viewport: viewer.size,
    renderer: viewer.gpu.name,
    softwareRenderer: viewer.gpu.software,
    updatedAtMs: Math.round(now),
  };
  window.telemeshStats = stats;
  if (fleetUi) {
    updateFollowChoices();
    el("fleet-info").textContent = `${fleet.nodeCount} nodes · ${fleet.robotCount} robots\n` +
      `${Number.isFinite(fleetLatencyMs) ? `${Math.round(fleetLatencyMs)} ms behind the map server` : "-"}`;
  }
  const lat = stats.latencyMs === null ? "-" : `${stats.latencyMs.toFixed(1)} ms`;
  statsBox.textContent = [
    `${sourceKind === "clip" ? "clip" : connected ? "connected" : sourceKind === "room" ? "connecting" : "not connected"}` +
      `  ·  ${stats.senders} ${stats.senders === 1 ? "person" : "people"}`,
    `fps        ${stats.fps}`,
    `bitrate    ${stats.kbps} kbit/s`,
    `latency    ${lat} (playout delay ${stats.playoutDelayMs} ms)`,
    `triangles  ${stats.triangles.toLocaleString("en")}`,
    `frames     ${stats.meshFrames} decoded, ${stats.droppedFrames} dropped`,
    `decode     ${stats.decodeMs} ms + texture ${stats.textureMs} ms a frame`,
    `audio      ${audioWords}${stats.audioPackets ? `, ${stats.audioPackets} packets` : ""}`,
    ...(scanUi ? [`map        ${viewer.map.size} blocks, ${viewer.map.triangles.toLocaleString("en")} triangles, ${scanCounters.updates} updates`,
      `scan       frame ${viewer.scan.state?.frameIndex ?? "-"}, ${Number.isFinite(scanLatencyMs) ? Math.round(scanLatencyMs) : "-"} ms behind the camera`] : []),
    ...(fleetUi ? [`fleet map  ${fleet.nodeCount} nodes, ${fleet.points.toLocaleString("en")} points, ${fleet.triangles.toLocaleString("en")} triangles`,
      `robots     ${fleet.robotCount}${fleetCamera.follow !== null ? `, following robot ${fleetCamera.follow}` : ""}, ${fleet.counters.nodeUpdates + fleet.counters.robotUpdates} updates`] : []),
    ...(viewer.renderNote ? [`render     ${viewer.renderNote}`] : []),
    ...(recorder.recording ? [`recording  ${(recorder.bytes / 1e6).toFixed(1)} MB`] : []),
  ].join("\n");
}
setInterval(updateStats, 250);
updateStats();

if (params.get("room") && params.get("token") !== null) connect(roomInput.value, tokenInput.value);
