// Fleet map payloads of kMapUpdate messages, told apart from the scan's ("TMMU", "TMSS") by their magic:
// "TMND", one map node of the shared map (its coloured non-ground points, the ground's texture as a JPEG
// seen from above, the ground's height-field mesh; docs/viewer.md, "Map mode"), and "TMFR", the robots'
// state. All little-endian. The input is untrusted: every count and size is checked before it is used,
// and an error names the field and its value. zlib parts are inflated by the browser's (and Node's)
// DecompressionStream("deflate"), so the node decoder is async.
import type { FleetRobots, MapNode, RobotState } from "./types";

export const MAP_NODE_MAGIC = 0x444e4d54; // "TMND"
export const FLEET_ROBOTS_MAGIC = 0x52464d54; // "TMFR" (as a kMapUpdate payload; mesh frames share the bytes)
export const MAP_NODE_HEADER_SIZE = 40;
export const MAP_NODE_PART_HEADER_SIZE = 12;
export const FLEET_ROBOTS_HEADER_SIZE = 12;
export const FLEET_ROBOT_SIZE = 48;
export const MAX_FLEET_ROBOTS = 4096;
export const MAX_PART_RAW_SIZE = 64 << 20;
export const MAP_NODE_FLAG_REMOVED = 1;

export const PartKind = { points: 1, texture: 2, vertices: 3, indices: 4 } as const;
export type PartName = keyof typeof PartKind;
const PART_NAMES: PartName[] = ["points", "texture", "vertices", "indices"];
export const Compression = { none: 0, zlib: 1, jpeg: 2 } as const;

export class MapNodeError extends Error {
  constructor(
    message: string,
    readonly kind: "corrupt" | "unsupported" | "out_of_range" = "corrupt",
  ) {
    super(message);
    this.name = "MapNodeError";
  }
}

function fail(message: string, kind: MapNodeError["kind"] = "corrupt"): never {
  throw new MapNodeError(message, kind);
}

function hex8(v: number): string {
  return (v >>> 0).toString(16).toUpperCase().padStart(8, "0");
}

/** The fleet kind of a kMapUpdate payload from its magic: "node" (TMND), "robots" (TMFR) or null. */
export function fleetPayloadKind(payload: Uint8Array): "node" | "robots" | null {
  if (payload.length < 4) return null;
  const m = new DataView(payload.buffer, payload.byteOffset, 4).getUint32(0, true);
  return m === MAP_NODE_MAGIC ? "node" : m === FLEET_ROBOTS_MAGIC ? "robots" : null;
}

/** One part of a node as framed (stored bytes, not yet inflated). */
export interface MapNodePart {
  kind: PartName;
  compression: number;
  rawSize: number;
  stored: Uint8Array;
}

/** The framing of a node, validated: header fields and parts (parts not yet inflated or parsed). */
export interface MapNodeView {
  ix: number;
  iy: number;
  sizeM: number;
  removed: boolean;
  /** The node's version (a u64; exact up to 2^53). */
  version: number;
  originZ: number;
  parts: MapNodePart[];
}

/** Checks a TMND payload's header and part framing (sizes against the payload and the limits). */
export function parseMapNode(payload: Uint8Array): MapNodeView {
  const n = payload.length;
  if (n < MAP_NODE_HEADER_SIZE) fail(`map node: ${n} bytes is shorter than its ${MAP_NODE_HEADER_SIZE}-byte header`);
  const v = new DataView(payload.buffer, payload.byteOffset, n);
  const magic = v.getUint32(0, true);
  if (magic !== MAP_NODE_MAGIC) fail(`map node: magic: 0x${hex8(magic)} is not 0x${hex8(MAP_NODE_MAGIC)} ("TMND")`);
  if (payload[4] !== 1) fail(`map node: version: ${payload[4]} is not 1`, "unsupported");
  const flags = payload[5]!;
  if ((flags & ~MAP_NODE_FLAG_REMOVED) !== 0) fail(`map node: flags: 0x${flags.toString(16).toUpperCase().padStart(2, "0")} has unknown bits`, "unsupported");
  const reserved = v.getUint16(6, true);
  if (reserved !== 0) fail(`map node: reserved: ${reserved} is not 0`);
  const ix = v.getInt32(8, true);
  const iy = v.getInt32(12, true);
  const where = `map node (${ix}, ${iy})`;
  const sizeM = v.getFloat32(16, true);
  if (!(sizeM > 0) || !Number.isFinite(sizeM)) fail(`${where}: size_m: ${sizeM} is not a positive finite size`);
  const count = v.getUint32(20, true);
  if (count > 4) fail(`${where}: part_count: ${count} is more than 4`);
  const removed = (flags & MAP_NODE_FLAG_REMOVED) !== 0;
  if (removed && count !== 0) fail(`${where}: removed, but part_count is ${count}`);
  const version = Number(v.getBigUint64(24, true));
  const originZ = v.getFloat64(32, true);
  if (!Number.isFinite(originZ)) fail(`${where}: origin_z: ${originZ} is not finite`);
  const parts: MapNodePart[] = [];
  let at = MAP_NODE_HEADER_SIZE;
  for (let i = 0; i < count; ++i) {
    if (n - at < MAP_NODE_PART_HEADER_SIZE) fail(`${where}: part ${i}: header at byte ${at} runs past the end (${n} bytes)`);
    const kindCode = payload[at]!;
    if (kindCode < 1 || kindCode > 4) fail(`${where}: part ${i}: kind: ${kindCode} is not 1 (points), 2 (texture), 3 (vertices) or 4 (indices)`, "unsupported");
    const kind = PART_NAMES[kindCode - 1]!;
    const what = `${where}: part ${i} (${kind})`;
    if (parts.some((p) => p.kind === kind)) fail(`${what}: the node has a second ${kind} part`);
    const compression = payload[at + 1]!;
    if (compression > 2) fail(`${what}: compression: ${compression} is not 0 (none), 1 (zlib) or 2 (jpeg)`, "unsupported");
    if (kind === "texture" && compression !== Compression.jpeg) fail(`${what}: compression: ${compression} is not 2 (jpeg)`);
    if (kind !== "texture" && compression === Compression.jpeg) fail(`${what}: compression: 2 (jpeg) is for the texture only`);
    const partReserved = v.getUint16(at + 2, true);
    if (partReserved !== 0) fail(`${what}: reserved: ${partReserved} is not 0`);
    const rawSize = v.getUint32(at + 4, true);
    const storedSize = v.getUint32(at + 8, true);
    at += MAP_NODE_PART_HEADER_SIZE;
    if (rawSize > MAX_PART_RAW_SIZE) fail(`${what}: raw_size: ${rawSize} exceeds the limit of ${MAX_PART_RAW_SIZE}`, "out_of_range");
    if (storedSize > n - at) fail(`${what}: stored_size: ${storedSize} bytes but ${n - at} left`);
    if (compression !== Compression.zlib && rawSize !== storedSize) {
      fail(`${what}: raw_size ${rawSize} differs from stored_size ${storedSize} (compression ${compression} stores the raw bytes)`);
    }
    parts.push({ kind, compression, rawSize, stored: payload.subarray(at, at + storedSize) });
    at += storedSize;
  }
  if (at !== n) fail(`${where}: ${n - at} bytes after the last of ${count} parts`);
  return { ix, iy, sizeM, removed, version, originZ, parts };
}

/** Inflates a zlib stream (RFC 1950) to exactly `rawSize` bytes; refuses a stream that inflates to more or less. */
export async function inflateZlib(stored: Uint8Array, rawSize: number, what: string): Promise<Uint8Array> {
  const out = new Uint8Array(rawSize);
  let got = 0;
  const stream = new Blob([stored as BlobPart]).stream().pipeThrough(new DecompressionStream("deflate"));
  const reader = stream.getReader();
  try {
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      if (value.length > rawSize - got) fail(`${what}: the zlib stream inflates past raw_size ${rawSize}`);
      out.set(value, got);
      got += value.length;
    }
  } catch (err) {
    if (err instanceof MapNodeError) {
      await reader.cancel().catch(() => {});
      throw err;
    }
    fail(`${what}: the zlib stream is corrupt (${err instanceof Error ? err.message : String(err)})`);
  }
  if (got !== rawSize) fail(`${what}: the zlib stream inflates to ${got} bytes, raw_size is ${rawSize}`);
  return out;
}

async function rawOf(p: MapNodePart, what: string): Promise<Uint8Array> {
  return p.compression === Compression.zlib ? inflateZlib(p.stored, p.rawSize, what) : p.stored;
}

function f32s(raw: Uint8Array, offset: number, count: number): Float32Array {
  const out = new Float32Array(count);
  const v = new DataView(raw.buffer, raw.byteOffset + offset, count * 4);
  for (let i = 0; i < count; ++i) out[i] = v.getFloat32(4 * i, true);
  return out;
}

function checkFinite(a: Float32Array, what: string, stride: number, names: string): void {
  for (let i = 0; i < a.length; ++i) {
    if (!Number.isFinite(a[i]!)) fail(`${what}: ${names[i % stride]} of element ${Math.floor(i / stride)} is not finite`);
  }
}

/** Decodes a TMND payload: framing, then every part inflated and checked (counts against raw_size, indices < n). */
export async function decodeMapNode(payload: Uint8Array): Promise<MapNode> {
  const view = parseMapNode(payload);
  const where = `map node (${view.ix}, ${view.iy})`;
  const node: MapNode = {
    ix: view.ix, iy: view.iy, sizeM: view.sizeM, removed: view.removed, version: view.version, originZ: view.originZ,
    points: null, jpeg: null, mesh: null, bytes: payload.length,
  };
  let vertexCount = -1;
  let vertices: { positions: Float32Array; uvs: Float32Array } | null = null;
  let indices: Uint32Array | null = null;
  for (let i = 0; i < view.parts.length; ++i) {
    const p = view.parts[i]!;
    const what = `${where}: part ${i} (${p.kind})`;
    const raw = await rawOf(p, what);
    const dv = new DataView(raw.buffer, raw.byteOffset, raw.byteLength);
    if (p.kind === "texture") {
      if (raw.length < 3 || raw[0] !== 0xff || raw[1] !== 0xd8) fail(`${what}: does not start with the JPEG marker FF D8`);
      node.jpeg = raw.slice();
      continue;
    }
    if (raw.length < 4) fail(`${what}: raw_size: ${raw.length} is shorter than its 4-byte count`);
    const count = dv.getUint32(0, true);
    if (p.kind === "points") {
      const want = 4 + 15 * count;
      if (want !== raw.length) fail(`${what}: n: ${count} points need ${want} bytes, raw_size is ${raw.length}`);
      const positions = f32s(raw, 4, 3 * count);
      checkFinite(positions, what, 3, "xyz");
      node.points = { positions, colors: raw.slice(4 + 12 * count, want) };
    } else if (p.kind === "vertices") {
      const want = 4 + 20 * count;
      if (want !== raw.length) fail(`${what}: n: ${count} vertices need ${want} bytes, raw_size is ${raw.length}`);
      const all = f32s(raw, 4, 5 * count);
      checkFinite(all, what, 5, "xyzuv");
      const positions = new Float32Array(3 * count);
      const uvs = new Float32Array(2 * count);
      for (let k = 0; k < count; ++k) {
        positions[3 * k] = all[5 * k]!;
        positions[3 * k + 1] = all[5 * k + 1]!;
        positions[3 * k + 2] = all[5 * k + 2]!;
        uvs[2 * k] = all[5 * k + 3]!;
        uvs[2 * k + 1] = all[5 * k + 4]!;
      }
      vertexCount = count;
      vertices = { positions, uvs };
    } else {
      const want = 4 + 12 * count;
      if (want !== raw.length) fail(`${what}: m: ${count} triangles need ${want} bytes, raw_size is ${raw.length}`);
      indices = new Uint32Array(3 * count);
      for (let k = 0; k < indices.length; ++k) indices[k] = dv.getUint32(4 + 4 * k, true);
    }
  }
  if (indices && !vertices) fail(`${where}: an indices part without a vertices part`);
  if (vertices && !indices) fail(`${where}: a vertices part without an indices part`);
  if (vertices && indices) {
    for (let k = 0; k < indices.length; ++k) {
      if (indices[k]! >= vertexCount) {
        fail(`${where}: indices: index ${indices[k]} of triangle ${Math.floor(k / 3)} is not below the ${vertexCount} vertices`, "out_of_range");
      }
    }
    node.mesh = { positions: vertices.positions, uvs: vertices.uvs, indices };
  }
  return node;
}

/** Decodes a TMFR payload: the robots' latest states (ENU metres, yaw from east, counter-clockwise). */
export function parseFleetRobots(payload: Uint8Array): FleetRobots {
  const n = payload.length;
  if (n < FLEET_ROBOTS_HEADER_SIZE) fail(`fleet robots: ${n} bytes is shorter than its ${FLEET_ROBOTS_HEADER_SIZE}-byte header`);
  const v = new DataView(payload.buffer, payload.byteOffset, n);
  const magic = v.getUint32(0, true);
  if (magic !== FLEET_ROBOTS_MAGIC) fail(`fleet robots: magic: 0x${hex8(magic)} is not 0x${hex8(FLEET_ROBOTS_MAGIC)} ("TMFR")`);
  if (payload[4] !== 1) fail(`fleet robots: version: ${payload[4]} is not 1`, "unsupported");
  if (payload[5] !== 0 || v.getUint16(6, true) !== 0) fail("fleet robots: reserved bytes 5-7 are not 0");
  const count = v.getUint32(8, true);
  if (count > MAX_FLEET_ROBOTS) fail(`fleet robots: robot_count: ${count} exceeds the limit of ${MAX_FLEET_ROBOTS}`, "out_of_range");
  const want = FLEET_ROBOTS_HEADER_SIZE + FLEET_ROBOT_SIZE * count;
  if (want !== n) fail(`fleet robots: robot_count: ${count} robots need ${want} bytes, the payload has ${n}`);
  const robots: RobotState[] = [];
  const seen = new Set<number>();
  for (let i = 0; i < count; ++i) {
    const at = FLEET_ROBOTS_HEADER_SIZE + FLEET_ROBOT_SIZE * i;
    const robot = v.getUint32(at, true);
    if (seen.has(robot)) fail(`fleet robots: robot ${robot} is listed twice`);
    seen.add(robot);
    const robotReserved = v.getUint32(at + 4, true);
    if (robotReserved !== 0) fail(`fleet robots: robot ${robot}: reserved: ${robotReserved} is not 0`);
    const r: RobotState = {
      robot,
      tS: v.getFloat64(at + 8, true),
      x: v.getFloat64(at + 16, true),
      y: v.getFloat64(at + 24, true),
      z: v.getFloat64(at + 32, true),
      yawRad: v.getFloat64(at + 40, true),
    };
    for (const key of ["tS", "x", "y", "z", "yawRad"] as const) {
      if (!Number.isFinite(r[key])) fail(`fleet robots: robot ${robot}: ${{ tS: "t_s", x: "x", y: "y", z: "z", yawRad: "yaw_rad" }[key]}: ${r[key]} is not finite`);
    }
    robots.push(r);
  }
  return { robots };
}
