// Map updates and the scan state (docs/wire-format.md, "Map updates"; codec/map_update.cpp): the payloads
// of kMapUpdate messages. A map update lists blocks by key (3 x int32) with an operation (added, changed:
// a version and one geometry section, docs/codec.md; removed). The input is untrusted: every count and
// size is checked before it is used, and errors read as the C++ decoder's.
import { computeVertexNormals, decodeGeometry, FrameError, GEOMETRY_HEADER_SIZE } from "./frame";

export const MAP_UPDATE_MAGIC = 0x554d4d54; // "TMMU"
export const SCAN_STATE_MAGIC = 0x53534d54; // "TMSS"
export const MAP_UPDATE_HEADER_SIZE = 24;
export const MAP_BLOCK_HEADER_SIZE = 28;
export const SCAN_STATE_HEADER_SIZE = 116;
export const BlockOp = { added: 1, changed: 2, removed: 3 } as const;
export type BlockOpName = "added" | "changed" | "removed";
const OP_NAMES: BlockOpName[] = ["added", "changed", "removed"];
export const TRACKING_NAMES = ["ok", "lost", "relocalised"] as const;

export class MapUpdateError extends Error {
  constructor(
    message: string,
    readonly kind: "corrupt" | "unsupported" | "out_of_range" = "corrupt",
  ) {
    super(message);
    this.name = "MapUpdateError";
  }
}

function fail(message: string, kind: MapUpdateError["kind"] = "corrupt"): never {
  throw new MapUpdateError(message, kind);
}

function hex8(v: number): string {
  return (v >>> 0).toString(16).toUpperCase().padStart(8, "0");
}

export interface MapUpdateLimits {
  maxBlocks: number;
  maxVertices: number;
  maxTriangles: number;
}
export const DEFAULT_MAP_LIMITS: MapUpdateLimits = { maxBlocks: 1 << 20, maxVertices: 4 << 20, maxTriangles: 8 << 20 };

export interface MapBlockEntry {
  key: [number, number, number];
  op: BlockOpName;
  /** The block's version (a u64; exact up to 2^53). */
  version: number;
  geometry: Uint8Array;
}

export interface MapUpdateView {
  voxelM: number;
  blockVoxels: number;
  storeVersion: number;
  entries: MapBlockEntry[];
}

/** "x,y,z": the key MapLayer stores a block under. */
export function blockId(key: readonly [number, number, number]): string {
  return `${key[0]},${key[1]},${key[2]}`;
}

function keyText(k: readonly number[]): string {
  return `(${k[0]}, ${k[1]}, ${k[2]})`;
}

/** The kind of a kMapUpdate payload from its magic: "map", "scan" or null. */
export function mapPayloadKind(payload: Uint8Array): "map" | "scan" | null {
  if (payload.length < 4) return null;
  const m = new DataView(payload.buffer, payload.byteOffset, 4).getUint32(0, true);
  return m === MAP_UPDATE_MAGIC ? "map" : m === SCAN_STATE_MAGIC ? "scan" : null;
}

/** The framing of a map update, validated (ParseMapUpdate); geometry sections not decoded. */
export function parseMapUpdate(payload: Uint8Array, limits: MapUpdateLimits = DEFAULT_MAP_LIMITS): MapUpdateView {
  const n = payload.length;
  if (n < MAP_UPDATE_HEADER_SIZE) fail(`map update: ${n} bytes is shorter than its ${MAP_UPDATE_HEADER_SIZE}-byte header`);
  const v = new DataView(payload.buffer, payload.byteOffset, n);
  const magic = v.getUint32(0, true);
  if (magic !== MAP_UPDATE_MAGIC) fail(`map update: magic: 0x${hex8(magic)} is not 0x${hex8(MAP_UPDATE_MAGIC)} ("TMMU")`);
  if (payload[4] !== 1) fail(`map update: version: ${payload[4]} is not 1`, "unsupported");
  if (payload[5] !== 0) fail(`map update: reserved byte 5 is ${payload[5]}, not 0`);
  const blockVoxels = v.getUint16(6, true);
  const voxelM = v.getFloat32(8, true);
  const count = v.getUint32(12, true);
  const storeVersion = Number(v.getBigUint64(16, true));
  if (blockVoxels < 1 || blockVoxels > 1024) fail(`map update: block_voxels: ${blockVoxels} is not 1-1024`);
  if (!(voxelM > 0) || !Number.isFinite(voxelM)) fail(`map update: voxel_m: ${voxelM} is not a positive size`);
  if (count > limits.maxBlocks) fail(`map update: block_count: ${count} exceeds the limit of ${limits.maxBlocks}`, "out_of_range");
  const body = n - MAP_UPDATE_HEADER_SIZE;
  if (count * MAP_BLOCK_HEADER_SIZE > body) {
    fail(`map update: block_count: ${count} blocks need at least ${count * MAP_BLOCK_HEADER_SIZE} bytes, ${body} left`);
  }
  const entries: MapBlockEntry[] = [];
  const seen = new Set<string>();
  let at = MAP_UPDATE_HEADER_SIZE;
  for (let i = 0; i < count; ++i) {
    if (n - at < MAP_BLOCK_HEADER_SIZE) fail(`map update: block ${i}: header at byte ${at} runs past the end`);
    const key: [number, number, number] = [v.getInt32(at, true), v.getInt32(at + 4, true), v.getInt32(at + 8, true)];
    const op = payload[at + 12]!;
    if (op < 1 || op > 3) fail(`map update: block ${i} ${keyText(key)}: op: ${op} is not 1 (added), 2 (changed) or 3 (removed)`);
    if (payload[at + 13] !== 0 || payload[at + 14] !== 0 || payload[at + 15] !== 0) {
      fail(`map update: block ${i} ${keyText(key)}: reserved bytes are not 0`);
    }
    const version = Number(v.getBigUint64(at + 16, true));
    const size = v.getUint32(at + 24, true);
    at += MAP_BLOCK_HEADER_SIZE;
    if (size > n - at) fail(`map update: block ${i} ${keyText(key)}: geometry_size: ${size} bytes but ${n - at} left`);
    const name = OP_NAMES[op - 1]!;
    if (name === "removed" && size !== 0) fail(`map update: block ${i} ${keyText(key)}: removed, but geometry_size is ${size}`);
    if (name !== "removed" && size < GEOMETRY_HEADER_SIZE) {
      fail(`map update: block ${i} ${keyText(key)}: ${name}, but geometry_size ${size} is below the ${GEOMETRY_HEADER_SIZE}-byte geometry header`);
    }
    const id = blockId(key);
    if (seen.has(id)) fail(`map update: block ${i} ${keyText(key)} is listed twice`);
    seen.add(id);
    entries.push({ key, op: name, version, geometry: payload.subarray(at, at + size) });
    at += size;
  }
  if (at !== n) fail(`map update: ${n - at} bytes after the last of ${count} blocks`);
  return { voxelM, blockVoxels, storeVersion, entries };
}

/** A decoded block: its mesh in the map frame (metres), normals recomputed; null geometry when removed. */
export interface DecodedBlock {
  id: string;
  key: [number, number, number];
  op: BlockOpName;
  version: number;
  positions: Float32Array | null;
  indices: Uint32Array | null;
  normals: Float32Array | null;
  colors: Uint8Array | null;
}

export interface DecodedMapUpdate {
  voxelM: number;
  blockVoxels: number;
  storeVersion: number;
  blocks: DecodedBlock[];
}

/** Decodes every block of a map update (draco refused: a map update is untrusted). */
export async function decodeMapUpdate(payload: Uint8Array, limits: MapUpdateLimits = DEFAULT_MAP_LIMITS): Promise<DecodedMapUpdate> {
  const view = parseMapUpdate(payload, limits);
  const blocks: DecodedBlock[] = [];
  const frameLimits = { maxVertices: limits.maxVertices, maxTriangles: limits.maxTriangles, maxTexturePixels: 0 };
  for (let i = 0; i < view.entries.length; ++i) {
    const e = view.entries[i]!;
    const b: DecodedBlock = { id: blockId(e.key), key: e.key, op: e.op, version: e.version, positions: null, indices: null, normals: null, colors: null };
    if (e.op !== "removed") {
      try {
        const g = await decodeGeometry(e.geometry, { allowDraco: false, limits: frameLimits });
        b.positions = g.positions;
        b.indices = g.indices;
        b.colors = g.colors;
        b.normals = computeVertexNormals(g.positions, g.indices);
      } catch (err) {
        if (err instanceof FrameError) throw new MapUpdateError(`map update: block ${i} ${keyText(e.key)}: ${err.message}`, err.kind);
        throw err;
      }
    }
    blocks.push(b);
  }
  return { voxelM: view.voxelM, blockVoxels: view.blockVoxels, storeVersion: view.storeVersion, blocks };
}

export interface ScanState {
  frameIndex: number;
  tracking: (typeof TRACKING_NAMES)[number];
  paused: boolean;
  fused: boolean;
  /** Row-major 4x4, map ← camera. */
  T_world_cam: Float32Array;
  fx: number;
  fy: number;
  cx: number;
  cy: number;
  width: number;
  height: number;
  framesFused: number;
  framesLost: number;
  /** Camera centres, x y z each. */
  trajectory: Float32Array;
  /** The current colour image (downscaled), or null when this state carries none. */
  jpeg: Uint8Array | null;
}

export function parseScanState(payload: Uint8Array, limits = { maxTrajectory: 1 << 16, maxJpegBytes: 4 << 20 }): ScanState {
  const n = payload.length;
  if (n < SCAN_STATE_HEADER_SIZE) fail(`scan state: ${n} bytes is shorter than its ${SCAN_STATE_HEADER_SIZE}-byte header`);
  const v = new DataView(payload.buffer, payload.byteOffset, n);
  const magic = v.getUint32(0, true);
  if (magic !== SCAN_STATE_MAGIC) fail(`scan state: magic: 0x${hex8(magic)} is not 0x${hex8(SCAN_STATE_MAGIC)} ("TMSS")`);
  if (payload[4] !== 1) fail(`scan state: version: ${payload[4]} is not 1`, "unsupported");
  const tracking = payload[5]!;
  if (tracking > 2) fail(`scan state: tracking: ${tracking} is not 0 (ok), 1 (lost) or 2 (relocalised)`);
  const flags = payload[6]! | (payload[7]! << 8);
  if ((flags & ~3) !== 0) fail(`scan state: flags: 0x${flags.toString(16).toUpperCase().padStart(2, "0")} has unknown bits`);
  const points = v.getUint32(108, true);
  const jpegSize = v.getUint32(112, true);
  if (points > limits.maxTrajectory) fail(`scan state: trajectory_points: ${points} exceeds the limit of ${limits.maxTrajectory}`, "out_of_range");
  if (jpegSize > limits.maxJpegBytes) fail(`scan state: jpeg_size: ${jpegSize} exceeds the limit of ${limits.maxJpegBytes}`, "out_of_range");
  const want = SCAN_STATE_HEADER_SIZE + points * 12 + jpegSize;
  if (want !== n) fail(`scan state: ${points} trajectory points and a ${jpegSize}-byte JPEG need ${want} bytes, the payload has ${n}`);
  const T = new Float32Array(16);
  for (let i = 0; i < 16; ++i) {
    T[i] = v.getFloat32(16 + 4 * i, true);
    if (!Number.isFinite(T[i])) fail(`scan state: T_world_cam[${i}] is not finite`);
  }
  const trajectory = new Float32Array(points * 3);
  for (let i = 0; i < trajectory.length; ++i) trajectory[i] = v.getFloat32(SCAN_STATE_HEADER_SIZE + 4 * i, true);
  const j0 = SCAN_STATE_HEADER_SIZE + points * 12;
  const jpeg = jpegSize > 0 ? payload.slice(j0, j0 + jpegSize) : null;
  if (jpeg && (jpeg.length < 3 || jpeg[0] !== 0xff || jpeg[1] !== 0xd8)) fail("scan state: jpeg: does not start with the JPEG marker FF D8");
  return {
    frameIndex: Number(v.getBigUint64(8, true)),
    tracking: TRACKING_NAMES[tracking]!,
    paused: (flags & 1) !== 0,
    fused: (flags & 2) !== 0,
    T_world_cam: T,
    fx: v.getFloat32(80, true),
    fy: v.getFloat32(84, true),
    cx: v.getFloat32(88, true),
    cy: v.getFloat32(92, true),
    width: v.getUint16(96, true),
    height: v.getUint16(98, true),
    framesFused: v.getUint32(100, true),
    framesLost: v.getUint32(104, true),
    trajectory,
    jpeg,
  };
}
