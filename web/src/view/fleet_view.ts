// The map mode: a fleet's shared map and its robots, live. The map is a grid of nodes (protocol/map_node.ts):
// each node's ground mesh textured with its JPEG seen from above, its non-ground points coloured, replaced
// when a newer version of the node arrives and dropped when a node comes flagged removed. Robots are
// markers (a body, an arrow ahead, the robot's id) moved smoothly between the ~5 Hz states the map server
// sends, each with a trail of recent positions. Everything sits in the map's ENU frame (x east, y north,
// z up), turned into the scene's y-up room frame by one fixed matrix. FleetOverview draws the 2D inset.
// No WebGL is needed for the state: the tests run it in Node.
import * as THREE from "three";
import type { MapNode, RobotState } from "../protocol/types";

/** The scene's y-up room frame ← ENU: (x east, y north, z up) → (x, z, -y). */
export const T_room_enu = new THREE.Matrix4().set(1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1);

export type NodeOutcome = "added" | "replaced" | "removed" | "stale" | "missing";

export interface FleetCounters {
  /** Node payloads applied (added or replaced or removed), stale ones skipped, removals of unknown nodes. */
  nodeUpdates: number;
  added: number;
  replaced: number;
  removed: number;
  stale: number;
  missing: number;
  robotUpdates: number;
  snapshots: number;
  bytes: number;
}

/** Turns a node's JPEG into a texture (a browser: createImageBitmap; Node tests: a stub or nothing). */
export type TextureLoader = (jpeg: Uint8Array) => Promise<THREE.Texture | null>;

/** The browser's loader: the JPEG decoded off the main thread into an ImageBitmap. */
export const bitmapTextureLoader: TextureLoader = async (jpeg) => {
  if (typeof createImageBitmap !== "function") return null;
  const bitmap = await createImageBitmap(new Blob([jpeg as BlobPart], { type: "image/jpeg" }));
  const t = new THREE.Texture(bitmap as unknown as HTMLImageElement);
  // Row 0 of the picture is the node's north edge, where the vertices' v is 0: no flip.
  t.flipY = false;
  t.colorSpace = THREE.SRGBColorSpace;
  t.generateMipmaps = true;
  t.minFilter = THREE.LinearMipmapLinearFilter;
  t.needsUpdate = true;
  return t;
};

interface HeldNode {
  ix: number;
  iy: number;
  sizeM: number;
  version: number;
  originZ: number;
  updatedMs: number;
  object: THREE.Group;
  points: number;
  triangles: number;
  texture: THREE.Texture | null;
}

export function nodeKey(ix: number, iy: number): string {
  return `${ix}_${iy}`;
}

/** A pose on the map (ENU metres, yaw from east counter-clockwise). */
export interface RobotPose {
  x: number;
  y: number;
  z: number;
  yawRad: number;
}

function wrapAngle(a: number): number {
  return a - 2 * Math.PI * Math.floor((a + Math.PI) / (2 * Math.PI));
}

/**
 * One robot's states and the time it is shown at. The shown time runs behind the newest state by about
 * `delayS` (a playout delay, as for audio): it advances with the page's clock, a little faster when it falls
 * behind and slower when it nears the newest state, so the marker moves smoothly between states that come
 * unevenly, and keeps moving when the robots' clock runs slower or faster than the page's.
 */
export class RobotTrack {
  readonly samples: (RobotPose & { tS: number })[] = [];
  /** Recent positions, ENU x y z each, oldest first (at most `trailPoints`). */
  trail: number[] = [];
  shownS: number | null = null;
  constructor(
    readonly id: number,
    readonly delayS = 0.4,
    readonly trailPoints = 300,
  ) {}

  get latest(): (RobotPose & { tS: number }) | undefined {
    return this.samples[this.samples.length - 1];
  }

  /** Adds a state. A state older than the newest by more than a second restarts the track (a restarted run). */
  push(s: RobotState): void {
    const last = this.latest;
    if (last && s.tS <= last.tS) {
      if (s.tS < last.tS - 1) this.reset();
      else return; // a repeat (a snapshot resent) or out of order: the newer state stands
    }
    this.samples.push({ tS: s.tS, x: s.x, y: s.y, z: s.z, yawRad: s.yawRad });
    // Keep what the shown time can still reach, and always the two newest.
    const keepFrom = (this.shownS ?? s.tS) - 1;
    while (this.samples.length > 2 && this.samples[1]!.tS < keepFrom) this.samples.shift();
    this.trail.push(s.x, s.y, s.z);
    if (this.trail.length > 3 * this.trailPoints) this.trail.splice(0, this.trail.length - 3 * this.trailPoints);
  }

  reset(): void {
    this.samples.length = 0;
    this.trail = [];
    this.shownS = null;
  }

  /** Moves the shown time on by `dtS` seconds of the page's clock; returns whether the shown pose moved. */
  advance(dtS: number): boolean {
    const last = this.latest;
    if (!last) return false;
    const before = this.shownS;
    if (this.shownS === null) {
      this.shownS = this.samples[0]!.tS;
      return true;
    }
    const lag = last.tS - this.shownS;
    if (lag > this.delayS + 2) {
      this.shownS = last.tS - this.delayS; // far behind (a tab in the background): jump
    } else {
      const rate = Math.min(1.5, Math.max(0.5, 1 + 0.8 * (lag - this.delayS)));
      this.shownS = Math.min(last.tS, this.shownS + Math.max(0, dtS) * rate);
    }
    return this.shownS !== before;
  }

  /** The pose at the shown time: linear between the two states around it, the heading along the shorter arc. */
  pose(): RobotPose | null {
    const n = this.samples.length;
    if (n === 0) return null;
    const t = this.shownS ?? this.samples[0]!.tS;
    const first = this.samples[0]!;
    if (t <= first.tS || n === 1) return { x: first.x, y: first.y, z: first.z, yawRad: first.yawRad };
    for (let i = 1; i < n; ++i) {
      const b = this.samples[i]!;
      if (t > b.tS) continue;
      const a = this.samples[i - 1]!;
      const k = (t - a.tS) / (b.tS - a.tS);
      return {
        x: a.x + (b.x - a.x) * k,
        y: a.y + (b.y - a.y) * k,
        z: a.z + (b.z - a.z) * k,
        yawRad: wrapAngle(a.yawRad + wrapAngle(b.yawRad - a.yawRad) * k),
      };
    }
    const l = this.samples[n - 1]!;
    return { x: l.x, y: l.y, z: l.z, yawRad: l.yawRad };
  }
}

const kRobotColours = [0xff6b3d, 0x3db8ff, 0xffd23d, 0xb76bff, 0x4fe08a, 0xff5fa8, 0x9ee6ff, 0xffa86b];

export function robotColour(id: number): number {
  return kRobotColours[id % kRobotColours.length]!;
}

interface RobotMarker {
  track: RobotTrack;
  marker: THREE.Group;
  trail: THREE.Line<THREE.BufferGeometry, THREE.LineBasicMaterial>;
  trailLength: number;
}

function labelSprite(text: string, colour: number): THREE.Sprite | null {
  if (typeof document === "undefined") return null;
  const canvas = document.createElement("canvas");
  canvas.width = 128;
  canvas.height = 64;
  const ctx = canvas.getContext("2d");
  if (!ctx) return null;
  ctx.fillStyle = "rgba(16, 18, 22, 0.75)";
  ctx.fillRect(0, 8, 128, 48);
  ctx.font = "bold 34px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.fillStyle = `#${colour.toString(16).padStart(6, "0")}`;
  ctx.fillText(text, 64, 33);
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace;
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: texture, depthTest: false }));
  sprite.scale.set(3, 1.5, 1);
  sprite.position.set(0, 0, 3.2);
  sprite.renderOrder = 10;
  return sprite;
}

export class FleetView {
  /** In the room frame; its one child `enu` holds everything in ENU metres. */
  readonly group = new THREE.Group();
  readonly enu = new THREE.Group();
  readonly counters: FleetCounters = {
    nodeUpdates: 0, added: 0, replaced: 0, removed: 0, stale: 0, missing: 0, robotUpdates: 0, snapshots: 0, bytes: 0,
  };
  /** Non-ground points' size in metres (size attenuation: nearer points are bigger). */
  readonly pointMaterial = new THREE.PointsMaterial({ size: 0.12, sizeAttenuation: true, vertexColors: true });
  private readonly untextured = new THREE.MeshLambertMaterial({ color: 0x7d8a6a, side: THREE.DoubleSide });
  private readonly nodes = new Map<string, HeldNode>();
  private readonly robotMarkers = new Map<number, RobotMarker>();
  private pointCount = 0;
  private triangleCount = 0;

  constructor(private readonly loadTexture: TextureLoader = bitmapTextureLoader) {
    this.group.name = "fleet";
    this.group.matrixAutoUpdate = false;
    this.group.matrix.copy(T_room_enu);
    this.enu.name = "fleet-enu";
    this.group.add(this.enu);
  }

  get nodeCount(): number {
    return this.nodes.size;
  }
  get points(): number {
    return this.pointCount;
  }
  get triangles(): number {
    return this.triangleCount;
  }
  get robotCount(): number {
    return this.robotMarkers.size;
  }

  /** The version of node (ix, iy) as held, or undefined. */
  version(ix: number, iy: number): number | undefined {
    return this.nodes.get(nodeKey(ix, iy))?.version;
  }

  /** The held nodes: cell, version, size and when it last changed (page ms). */
  nodeList(): { ix: number; iy: number; sizeM: number; version: number; updatedMs: number; textured: boolean }[] {
    return [...this.nodes.values()].map((n) => ({
      ix: n.ix, iy: n.iy, sizeM: n.sizeM, version: n.version, updatedMs: n.updatedMs, textured: n.texture !== null,
    }));
  }

  object(ix: number, iy: number): THREE.Group | undefined {
    return this.nodes.get(nodeKey(ix, iy))?.object;
  }

  /**
   * Applies one node: a newer version replaces the held one, a removal (of this version or newer) drops it,
   * an older or equal version is stale and skipped. `snapshotStart` (header flags snapshot + keyframe: the
   * whole map follows) drops every node first.
   */
  applyNode(node: MapNode, nowMs: number, snapshotStart = false): NodeOutcome {
    if (snapshotStart) {
      this.clearNodes();
      this.counters.snapshots++;
    }
    this.counters.bytes += node.bytes;
    const key = nodeKey(node.ix, node.iy);
    const held = this.nodes.get(key);
    let outcome: NodeOutcome;
    if (node.removed) {
      if (!held) outcome = "missing";
      else if (node.version < held.version) outcome = "stale";
      else {
        this.drop(key);
        outcome = "removed";
      }
    } else if (held && node.version <= held.version) {
      outcome = "stale";
    } else {
      if (held) this.drop(key);
      this.nodes.set(key, this.build(node, nowMs));
      outcome = held ? "replaced" : "added";
    }
    this.counters[outcome]++;
    if (outcome !== "stale" && outcome !== "missing") this.counters.nodeUpdates++;
    return outcome;
  }

  /** Applies the robots' states (TMFR). New robots get a marker and a trail. */
  applyRobots(states: RobotState[]): void {
    this.counters.robotUpdates++;
    for (const s of states) {
      let r = this.robotMarkers.get(s.robot);
      if (!r) {
        r = this.makeRobot(s.robot);
        this.robotMarkers.set(s.robot, r);
      }
      r.track.push(s);
      this.updateTrail(r);
    }
  }

  robotTrack(id: number): RobotTrack | undefined {
    return this.robotMarkers.get(id)?.track;
  }

  robotIds(): number[] {
    return [...this.robotMarkers.keys()].sort((a, b) => a - b);
  }

  /** The robots' shown poses (ENU). */
  robotPoses(): ({ id: number } & RobotPose)[] {
    const out: ({ id: number } & RobotPose)[] = [];
    for (const id of this.robotIds()) {
      const p = this.robotMarkers.get(id)!.track.pose();
      if (p) out.push({ id, ...p });
    }
    return out;
  }

  /** Advances every robot's shown time by `dtS` and moves the markers; returns whether any moved. */
  advance(dtS: number): boolean {
    let moved = false;
    for (const r of this.robotMarkers.values()) {
      if (!r.track.advance(dtS)) continue;
      const p = r.track.pose();
      if (!p) continue;
      r.marker.position.set(p.x, p.y, p.z);
      r.marker.rotation.set(0, 0, p.yawRad);
      r.marker.visible = true;
      r.marker.updateMatrix();
      moved = true;
    }
    return moved;
  }

  /** ENU → room (the scene's frame). */
  toRoom(x: number, y: number, z: number): THREE.Vector3 {
    return new THREE.Vector3(x, y, z).applyMatrix4(T_room_enu);
  }

  /** Robot `id`'s shown position in the room frame, or null. */
  robotInRoom(id: number): THREE.Vector3 | null {
    const p = this.robotMarkers.get(id)?.track.pose();
    return p ? this.toRoom(p.x, p.y, p.z) : null;
  }

  /** The nodes' bounds in the room frame (robots too when there is no node yet), or null when empty. */
  bounds(): THREE.Box3 | null {
    const box = new THREE.Box3();
    for (const n of this.nodes.values()) {
      box.expandByPoint(this.toRoom(n.ix * n.sizeM, n.iy * n.sizeM, n.originZ - 1));
      box.expandByPoint(this.toRoom((n.ix + 1) * n.sizeM, (n.iy + 1) * n.sizeM, n.originZ + 3));
    }
    if (box.isEmpty()) {
      for (const p of this.robotPoses()) {
        box.expandByPoint(this.toRoom(p.x - 10, p.y - 10, p.z - 1));
        box.expandByPoint(this.toRoom(p.x + 10, p.y + 10, p.z + 3));
      }
    }
    return box.isEmpty() ? null : box;
  }

  /** The centre of node (ix, iy)'s cell in the room frame (at its origin height), or null when not held. */
  nodeCentre(ix: number, iy: number): THREE.Vector3 | null {
    const n = this.nodes.get(nodeKey(ix, iy));
    return n ? this.toRoom((ix + 0.5) * n.sizeM, (iy + 0.5) * n.sizeM, n.originZ) : null;
  }

  clearNodes(): void {
    for (const key of [...this.nodes.keys()]) this.drop(key);
  }

  clear(): void {
    this.clearNodes();
    for (const r of this.robotMarkers.values()) {
      this.enu.remove(r.marker, r.trail);
      r.trail.geometry.dispose();
      r.trail.material.dispose();
      r.marker.traverse((o) => {
        const m = o as THREE.Mesh | THREE.Sprite;
        if ((m as THREE.Mesh).isMesh || (m as THREE.Sprite).isSprite) {
          m.geometry.dispose();
          const mat = m.material as THREE.Material & { map?: THREE.Texture | null };
          mat.map?.dispose();
          mat.dispose();
        }
      });
    }
    this.robotMarkers.clear();
    for (const k of Object.keys(this.counters) as (keyof FleetCounters)[]) this.counters[k] = 0;
  }

  private build(node: MapNode, nowMs: number): HeldNode {
    const object = new THREE.Group();
    object.name = `node-${nodeKey(node.ix, node.iy)}`;
    object.position.set(node.ix * node.sizeM, node.iy * node.sizeM, node.originZ);
    object.updateMatrix();
    object.matrixAutoUpdate = false;
    const held: HeldNode = {
      ix: node.ix, iy: node.iy, sizeM: node.sizeM, version: node.version, originZ: node.originZ, updatedMs: nowMs,
      object, points: 0, triangles: 0, texture: null,
    };
    if (node.mesh) {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(node.mesh.positions, 3));
      g.setAttribute("uv", new THREE.BufferAttribute(node.mesh.uvs, 2));
      g.setIndex(new THREE.BufferAttribute(node.mesh.indices, 1));
      g.computeVertexNormals();
      g.computeBoundingSphere();
      const mesh = new THREE.Mesh<THREE.BufferGeometry, THREE.Material>(g, this.untextured);
      mesh.name = "ground";
      object.add(mesh);
      held.triangles = node.mesh.indices.length / 3;
      if (node.jpeg) {
        const jpeg = node.jpeg;
        void this.loadTexture(jpeg)
          .then((texture) => {
            if (!texture) return;
            // Replaced or removed meanwhile: the texture belongs to nobody.
            if (this.nodes.get(nodeKey(node.ix, node.iy)) !== held) return texture.dispose();
            held.texture = texture;
            mesh.material = new THREE.MeshBasicMaterial({ map: texture, side: THREE.DoubleSide });
          })
          .catch(() => {}); // a picture the browser cannot decode: the ground stays plain
      }
    }
    if (node.points && node.points.positions.length > 0) {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(node.points.positions, 3));
      g.setAttribute("color", new THREE.BufferAttribute(node.points.colors, 3, true));
      g.computeBoundingSphere();
      const pts = new THREE.Points(g, this.pointMaterial);
      pts.name = "points";
      object.add(pts);
      held.points = node.points.positions.length / 3;
    }
    this.enu.add(object);
    this.pointCount += held.points;
    this.triangleCount += held.triangles;
    return held;
  }

  private drop(key: string): void {
    const n = this.nodes.get(key);
    if (!n) return;
    this.enu.remove(n.object);
    n.object.traverse((o) => {
      const m = o as THREE.Mesh;
      if (m.isMesh || (o as THREE.Points).isPoints) {
        m.geometry.dispose();
        const mat = m.material as THREE.Material;
        if (mat !== this.untextured && mat !== this.pointMaterial) mat.dispose();
      }
    });
    n.texture?.dispose();
    this.pointCount -= n.points;
    this.triangleCount -= n.triangles;
    this.nodes.delete(key);
  }

  private makeRobot(id: number): RobotMarker {
    const colour = robotColour(id);
    const marker = new THREE.Group();
    marker.name = `robot-${id}`;
    marker.matrixAutoUpdate = false;
    marker.visible = false; // until its first shown pose
    const material = new THREE.MeshLambertMaterial({ color: colour });
    // base_link: x forward, z up. A body and an arrow ahead of it, big enough to see over a whole map.
    const body = new THREE.Mesh(new THREE.BoxGeometry(1.6, 1.0, 0.8), material);
    body.position.set(0, 0, 0.4);
    body.updateMatrix();
    const arrow = new THREE.Mesh(new THREE.ConeGeometry(0.6, 1.4, 12), material.clone());
    arrow.rotation.set(0, 0, -Math.PI / 2); // the cone's +y to base_link's +x
    arrow.position.set(1.5, 0, 0.4);
    arrow.updateMatrix();
    marker.add(body, arrow);
    const label = labelSprite(String(id), colour);
    if (label) marker.add(label);
    const g = new THREE.BufferGeometry();
    const trailPoints = 300;
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * trailPoints), 3));
    g.setDrawRange(0, 0);
    const trail = new THREE.Line(g, new THREE.LineBasicMaterial({ color: colour, transparent: true, opacity: 0.8 }));
    trail.name = `trail-${id}`;
    trail.frustumCulled = false;
    this.enu.add(marker, trail);
    return { track: new RobotTrack(id, 0.4, trailPoints), marker, trail, trailLength: 0 };
  }

  private updateTrail(r: RobotMarker): void {
    const a = r.trail.geometry.getAttribute("position") as THREE.BufferAttribute;
    const t = r.track.trail;
    // Slightly above the ground so the line is not hidden in it.
    for (let i = 0; i < t.length / 3; ++i) a.setXYZ(i, t[3 * i]!, t[3 * i + 1]!, t[3 * i + 2]! + 0.3);
    a.needsUpdate = true;
    r.trailLength = t.length / 3;
    r.trail.geometry.setDrawRange(0, r.trailLength);
  }
}

/** Where the overview draws the map: ENU x y → canvas px (y up on the map is up on the canvas). */
export interface OverviewLayout {
  scale: number;
  /** The ENU point at the canvas's centre. */
  cx: number;
  cy: number;
  width: number;
  height: number;
}

/** Fits the nodes (and robots) into a canvas of `width` x `height` px with a margin. */
export function overviewLayout(view: FleetView, width: number, height: number): OverviewLayout {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const n of view.nodeList()) {
    x0 = Math.min(x0, n.ix * n.sizeM); y0 = Math.min(y0, n.iy * n.sizeM);
    x1 = Math.max(x1, (n.ix + 1) * n.sizeM); y1 = Math.max(y1, (n.iy + 1) * n.sizeM);
  }
  for (const p of view.robotPoses()) {
    x0 = Math.min(x0, p.x - 5); y0 = Math.min(y0, p.y - 5);
    x1 = Math.max(x1, p.x + 5); y1 = Math.max(y1, p.y + 5);
  }
  if (!Number.isFinite(x0)) return { scale: 1, cx: 0, cy: 0, width, height };
  const margin = 8;
  const scale = Math.min((width - 2 * margin) / Math.max(x1 - x0, 1), (height - 2 * margin) / Math.max(y1 - y0, 1));
  return { scale, cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, width, height };
}

export function overviewToCanvas(l: OverviewLayout, x: number, y: number): [number, number] {
  return [l.width / 2 + (x - l.cx) * l.scale, l.height / 2 - (y - l.cy) * l.scale];
}

export function overviewToEnu(l: OverviewLayout, px: number, py: number): [number, number] {
  return [l.cx + (px - l.width / 2) / l.scale, l.cy - (py - l.height / 2) / l.scale];
}

/** The held node under canvas point (px, py), or null. */
export function overviewPick(view: FleetView, l: OverviewLayout, px: number, py: number): { ix: number; iy: number } | null {
  const [x, y] = overviewToEnu(l, px, py);
  for (const n of view.nodeList()) {
    if (x >= n.ix * n.sizeM && x < (n.ix + 1) * n.sizeM && y >= n.iy * n.sizeM && y < (n.iy + 1) * n.sizeM) return { ix: n.ix, iy: n.iy };
  }
  return null;
}

/** A node's colour in the overview: bright green when just updated, fading to slate over a minute; lighter for higher versions. */
export function nodeColour(ageMs: number, version: number): string {
  const k = Math.min(1, Math.max(0, ageMs / 60_000));
  const hue = 130 + 80 * k;
  const light = 30 + Math.min(25, 4 * Math.log2(1 + version)) - 10 * k;
  return `hsl(${hue.toFixed(0)}, ${(70 - 45 * k).toFixed(0)}%, ${light.toFixed(0)}%)`;
}

/** The 2D overview: nodes as cells coloured by age and version, robots as arrows; a click picks a node. */
export class FleetOverview {
  layout: OverviewLayout;
  constructor(
    readonly canvas: HTMLCanvasElement,
    readonly view: FleetView,
    onPick: (ix: number, iy: number) => void,
  ) {
    this.layout = overviewLayout(view, canvas.width, canvas.height);
    canvas.addEventListener("click", (e) => {
      const r = canvas.getBoundingClientRect();
      const px = ((e.clientX - r.left) / r.width) * canvas.width;
      const py = ((e.clientY - r.top) / r.height) * canvas.height;
      const hit = overviewPick(view, this.layout, px, py);
      if (hit) onPick(hit.ix, hit.iy);
    });
  }

  /** Redraws; `lookAt`: the 3D camera's target on the map (ENU x y), marked with a ring. */
  draw(nowMs: number, lookAt: [number, number] | null): void {
    const ctx = this.canvas.getContext("2d");
    if (!ctx) return;
    const l = (this.layout = overviewLayout(this.view, this.canvas.width, this.canvas.height));
    ctx.clearRect(0, 0, l.width, l.height);
    ctx.fillStyle = "rgba(20, 23, 28, 0.85)";
    ctx.fillRect(0, 0, l.width, l.height);
    for (const n of this.view.nodeList()) {
      const [x, y] = overviewToCanvas(l, n.ix * n.sizeM, (n.iy + 1) * n.sizeM);
      const s = n.sizeM * l.scale;
      ctx.fillStyle = nodeColour(nowMs - n.updatedMs, n.version);
      ctx.fillRect(x + 0.5, y + 0.5, Math.max(1, s - 1), Math.max(1, s - 1));
    }
    for (const p of this.view.robotPoses()) {
      const [x, y] = overviewToCanvas(l, p.x, p.y);
      ctx.save();
      ctx.translate(x, y);
      ctx.rotate(-p.yawRad); // the canvas's y points down
      ctx.beginPath();
      ctx.moveTo(9, 0);
      ctx.lineTo(-6, 5.5);
      ctx.lineTo(-3, 0);
      ctx.lineTo(-6, -5.5);
      ctx.closePath();
      ctx.fillStyle = `#${robotColour(p.id).toString(16).padStart(6, "0")}`;
      ctx.fill();
      ctx.strokeStyle = "#101216";
      ctx.stroke();
      ctx.restore();
    }
    if (lookAt) {
      const [x, y] = overviewToCanvas(l, lookAt[0], lookAt[1]);
      ctx.strokeStyle = "rgba(255, 255, 255, 0.8)";
      ctx.beginPath();
      ctx.arc(x, y, 5, 0, 2 * Math.PI);
      ctx.stroke();
    }
  }
}

/**
 * The map mode's camera moves on an orbit camera: framing the map, flying to a point, following a robot.
 * The orbit stays the user's: a flight or a follow moves the target and the camera together.
 */
export class FleetCamera {
  follow: number | null = null;
  private flight: { from: THREE.Vector3; to: THREE.Vector3; startMs: number; ms: number } | null = null;

  constructor(
    readonly camera: THREE.PerspectiveCamera,
    readonly target: THREE.Vector3,
  ) {}

  /** Looks down at the box from the south-east, at about 40 degrees, all of it in view. */
  frame(box: THREE.Box3): void {
    const sphere = box.getBoundingSphere(new THREE.Sphere());
    const half = THREE.MathUtils.degToRad(this.camera.fov / 2);
    const dist = Math.max(8, (sphere.radius * 1.1) / Math.sin(Math.min(half, Math.atan(Math.tan(half) * (this.camera.aspect || 1)))));
    const dir = new THREE.Vector3(0.35, 0.75, 0.55).normalize(); // room frame: east, up, south
    this.flight = null;
    this.target.copy(sphere.center);
    this.camera.position.copy(sphere.center).addScaledVector(dir, dist);
    this.ensureFar(dist + sphere.radius * 2);
  }

  /** Moves the orbit's target to `to` (room frame) over `ms`, the camera keeping its offset. */
  flyTo(to: THREE.Vector3, nowMs: number, ms = 800): void {
    this.follow = null;
    this.flight = { from: this.target.clone(), to: to.clone(), startMs: nowMs, ms };
  }

  get flying(): boolean {
    return this.flight !== null;
  }

  /** Moves on a flight, or to the followed robot; returns whether the camera moved. */
  update(nowMs: number, view: FleetView): boolean {
    let want: THREE.Vector3 | null = null;
    if (this.flight) {
      const k = Math.min(1, (nowMs - this.flight.startMs) / this.flight.ms);
      const e = k * k * (3 - 2 * k); // smoothstep
      want = this.flight.from.clone().lerp(this.flight.to, e);
      if (k >= 1) this.flight = null;
    } else if (this.follow !== null) {
      want = view.robotInRoom(this.follow);
    }
    if (!want) return false;
    const delta = want.clone().sub(this.target);
    if (delta.lengthSq() < 1e-10) return false;
    this.target.add(delta);
    this.camera.position.add(delta);
    return true;
  }

  private ensureFar(distance: number): void {
    if (this.camera.far >= distance * 1.5) return;
    this.camera.far = distance * 1.5;
    this.camera.updateProjectionMatrix();
  }
}
