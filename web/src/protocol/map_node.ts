// Fleet map payloads of kMapUpdate messages, told apart from the scan's ("TMMU", "TMSS") by their magic:
// "TMND", one map node of the shared map (its coloured non-ground points, the ground's texture as a JPEG
// seen from above, the ground's height-field mesh; docs/viewer.md, "Map mode"), and "TMFR", the robots'
// state. All little-endian. The input is untrusted: every count and size is checked before it is used,
// and an error names the field and its value, in the C++ decoder's words (codec/map_node.cpp) where the
// two can agree (a float prints as JavaScript writes it; a zlib failure says what the stream said). zlib
// parts are inflated by the browser's (and Node's) DecompressionStream("deflate"), so the node decoder is
// async.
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
  if ((flags & ~MAP_NODE_FLAG_REMOVED) !== 0) fail(`map node: flags: 0x${flags.toString(16).toUpperCase().padStart(2, "0")} has unknown bits`);
  const reserved = v.getUint16(6, true);
  if (reserved !== 0) fail(`map node: reserved: ${reserved} is not 0`);
  const ix = v.getInt32(8, true);
  const iy = v.getInt32(12, true);
  const where = "map node";
  const sizeM = v.getFloat32(16, true);
  if (!(sizeM > 0) || !Number.isFinite(sizeM)) fail(`${where}: size_m: ${sizeM} is not a positive size`);
  const count = v.getUint32(20, true);
  const version = Number(v.getBigUint64(24, true));
  const originZ = v.getFloat64(32, true);
  if (!Number.isFinite(originZ)) fail(`${where}: origin_z: ${originZ} is not finite`);
  const removed = (flags & MAP_NODE_FLAG_REMOVED) !== 0;
  if (count > 4) fail(`${where}: part_count: ${count} is not 0-4`);
  if (removed && count !== 0) fail(`${where}: part_count: ${count} on a removed node (must be 0)`);
  const parts: MapNodePart[] = [];
  let at = MAP_NODE_HEADER_SIZE;
  for (let i = 0; i < count; ++i) {
    if (n - at < MAP_NODE_PART_HEADER_SIZE) fail(`${where}: part ${i}: header at byte ${at} runs past the end (${n} bytes)`);
    const kindCode = payload[at]!;
    if (kindCode < 1 || kindCode > 4) fail(`${where}: part ${i}: kind: ${kindCode} is not 1-4`, "unsupported");
    const kind = PART_NAMES[kindCode - 1]!;
    const what = `${where}: ${kind} part`;
    if (parts.some((p) => p.kind === kind)) fail(`${where}: part ${i}: kind ${kindCode} (${kind}) is listed twice`);
    const compression = payload[at + 1]!;
    if (compression > 2) fail(`${what}: compression: ${compression} is not 0-2`, "unsupported");
    if ((kind === "texture") !== (compression === Compression.jpeg)) {
      fail(`${what}: compression: ${compression} is not allowed (${kind === "texture" ? "the texture must be 2, jpeg" : "jpeg is for the texture only"})`);
    }
    const partReserved = v.getUint16(at + 2, true);
    if (partReserved !== 0) fail(`${what}: reserved: ${partReserved} is not 0`);
    const rawSize = v.getUint32(at + 4, true);
    const storedSize = v.getUint32(at + 8, true);
    at += MAP_NODE_PART_HEADER_SIZE;
    if (rawSize > MAX_PART_RAW_SIZE) fail(`${what}: raw_size: ${rawSize} exceeds the limit of ${MAX_PART_RAW_SIZE}`, "out_of_range");
    if (storedSize > n - at) fail(`${what}: stored_size: ${storedSize} bytes but ${n - at} left`);
    if (compression !== Compression.zlib && rawSize !== storedSize) {
      fail(`${what}: stored_size ${storedSize} differs from raw_size ${rawSize} without zlib`);
    }
    parts.push({ kind, compression, rawSize, stored: payload.subarray(at, at + storedSize) });
    at += storedSize;
  }
  if (at !== n) fail(`${where}: ${n - at} trailing bytes after the last part`);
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
      if (value.length > rawSize - got) fail(`${what}: zlib stream of ${stored.length} bytes does not inflate to raw_size ${rawSize} (it inflates to more)`);
      out.set(value, got);
      got += value.length;
    }
  } catch (err) {
    if (err instanceof MapNodeError) {
      await reader.cancel().catch(() => {});
      throw err;
    }
    fail(`${what}: zlib stream of ${stored.length} bytes does not inflate to raw_size ${rawSize} (${err instanceof Error ? err.message : String(err)})`);
  }
  if (got !== rawSize) fail(`${what}: zlib stream of ${stored.length} bytes does not inflate to raw_size ${rawSize} (${got} bytes out)`);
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

function checkFinite(a: Float32Array, field: string): void {
  for (let i = 0; i < a.length; ++i) {
    if (!Number.isFinite(a[i]!)) fail(`map node: ${field}[${i}]: ${a[i]} is not finite`);
  }
}

/** Decodes a TMND payload: framing, then every part inflated and checked (counts against raw_size, indices < n). */
export async function decodeMapNode(payload: Uint8Array): Promise<MapNode> {
  const view = parseMapNode(payload);
  const node: MapNode = {
    ix: view.ix, iy: view.iy, sizeM: view.sizeM, removed: view.removed, version: view.version, originZ: view.originZ,
    points: null, jpeg: null, mesh: null, bytes: payload.length,
  };
  let vertexCount = 0;
  let vertices: { positions: Float32Array; uvs: Float32Array } | null = null;
  let indices: Uint32Array | null = null;
  for (let i = 0; i < view.parts.length; ++i) {
    const p = view.parts[i]!;
    const what = `map node: ${p.kind} part`;
    if (p.kind === "texture") {
      const jpeg = p.stored;
      if (jpeg.length < 2 || jpeg[0] !== 0xff || jpeg[1] !== 0xd8) fail(`${what}: does not start with a JPEG SOI marker`);
      node.jpeg = jpeg.slice();
      continue;
    }
    const raw = await rawOf(p, what);
    const dv = new DataView(raw.buffer, raw.byteOffset, raw.byteLength);
    if (raw.length < 4) fail(`${what}: raw_size: ${raw.length} lacks its count`);
    const count = dv.getUint32(0, true);
    const want = 4 + (p.kind === "points" ? 15 : p.kind === "vertices" ? 20 : 12) * count;
    if (want !== raw.length) fail(`${what}: count ${count} needs ${want} bytes, raw_size is ${raw.length}`);
    if (p.kind === "points") {
      const positions = f32s(raw, 4, 3 * count);
      checkFinite(positions, "points");
      node.points = { positions, colors: raw.slice(4 + 12 * count, want) };
    } else if (p.kind === "vertices") {
      const all = f32s(raw, 4, 5 * count);
      checkFinite(all, "vertices");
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
      indices = new Uint32Array(3 * count);
      for (let k = 0; k < indices.length; ++k) indices[k] = dv.getUint32(4 + 4 * k, true);
    }
  }
  // As the C++ decoder: each part may come alone; an index must be below the vertex count (0 without vertices).
  if (indices) {
    for (let k = 0; k < indices.length; ++k) {
      if (indices[k]! >= vertexCount) fail(`map node: indices[${k}]: ${indices[k]} is not below the vertex count ${vertexCount}`);
    }
  }
  if (vertices) node.mesh = { positions: vertices.positions, uvs: vertices.uvs, indices: indices ?? new Uint32Array(0) };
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
  if (count > MAX_FLEET_ROBOTS) fail(`fleet robots: robot_count: ${count} exceeds ${MAX_FLEET_ROBOTS}`, "out_of_range");
  const want = FLEET_ROBOTS_HEADER_SIZE + FLEET_ROBOT_SIZE * count;
  if (want !== n) fail(`fleet robots: robot_count: ${count} robots need ${want} bytes, the payload has ${n}`);
  const robots: RobotState[] = [];
  for (let i = 0; i < count; ++i) {
    const at = FLEET_ROBOTS_HEADER_SIZE + FLEET_ROBOT_SIZE * i;
    const robot = v.getUint32(at, true);
    if (v.getUint32(at + 4, true) !== 0) fail(`fleet robots: robots[${i}]: reserved is not 0`);
    const r: RobotState = {
      robot,
      tS: v.getFloat64(at + 8, true),
      x: v.getFloat64(at + 16, true),
      y: v.getFloat64(at + 24, true),
      z: v.getFloat64(at + 32, true),
      yawRad: v.getFloat64(at + 40, true),
    };
    for (const key of ["tS", "x", "y", "z", "yawRad"] as const) {
      if (!Number.isFinite(r[key])) fail(`fleet robots: robots[${i}].${{ tS: "t_s", x: "x", y: "y", z: "z", yawRad: "yaw_rad" }[key]}: ${r[key]} is not finite`);
    }
    robots.push(r);
  }
  return { robots };
}
