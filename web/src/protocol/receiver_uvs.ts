// Receiver-side UVs (texture::ComputeReceiverUvs, seed 002 Algorithm 1): a "views" frame sent without
// UVs carries each vertex's source camera; the UV is that camera's projection of the vertex (through the
// lens distortion), clamped into its image, moved by its tile of the tiled texture, over the texture's
// size. The cameras come from the rig JSON of the stream's StreamInfo (docs/formats.md, rig.json), each
// colour camera at T_rig_color = T_rig_depth * T_color_depth^-1, the rig frame being the mesh's.

export const NO_CAMERA = 255;

export interface Intrinsics {
  width: number;
  height: number;
  fx: number;
  fy: number;
  cx: number;
  cy: number;
  /** OpenCV order k1 k2 p1 p2 k3 k4 k5 k6. */
  distortion: number[];
}

/** A camera as the receiver knows it: colour lens and T_color_rig (rig → colour camera, row-major 3x4). */
export interface UvCamera {
  intrinsics: Intrinsics;
  /** Rotation (row-major 3x3) and translation of T_color_rig. */
  R: Float64Array;
  t: Float64Array;
}

export class RigError extends Error {
  constructor(
    readonly field: string,
    message: string,
  ) {
    super(message);
    this.name = "RigError";
  }
}

function fail(field: string, what: string): never {
  throw new RigError(field, `stream info message: rig: ${field}: ${what}`);
}

function num(v: unknown, field: string): number {
  if (typeof v !== "number" || !Number.isFinite(v)) fail(field, `${JSON.stringify(v)} is not a finite number`);
  return v;
}

function parseCamera(v: unknown, field: string): Intrinsics {
  if (v === null || typeof v !== "object" || Array.isArray(v)) fail(field, "is not an object");
  const o = v as Record<string, unknown>;
  const size = (k: string) => {
    const x = num(o[k], `${field}.${k}`);
    if (!Number.isInteger(x) || x < 1 || x > 65535) fail(`${field}.${k}`, `${x} is not an integer in 1-65535`);
    return x;
  };
  const width = size("width");
  const height = size("height");
  const fx = num(o.fx, `${field}.fx`);
  const fy = num(o.fy, `${field}.fy`);
  if (fx <= 0) fail(`${field}.fx`, `${fx} is not positive`);
  if (fy <= 0) fail(`${field}.fy`, `${fy} is not positive`);
  const cx = num(o.cx, `${field}.cx`);
  const cy = num(o.cy, `${field}.cy`);
  const distortion = [0, 0, 0, 0, 0, 0, 0, 0];
  if (o.distortion !== undefined && o.distortion !== null) {
    if (!Array.isArray(o.distortion) || o.distortion.length > 8) {
      fail(`${field}.distortion`, "is not an array of at most 8 numbers");
    }
    (o.distortion as unknown[]).forEach((d, i) => (distortion[i] = num(d, `${field}.distortion[${i}]`)));
  }
  return { width, height, fx, fy, cx, cy, distortion };
}

// Row-major 4x4 -> rotation (3x3) and translation; identity when absent.
function parsePose(v: unknown, field: string): { R: Float64Array; t: Float64Array } {
  const R = new Float64Array([1, 0, 0, 0, 1, 0, 0, 0, 1]);
  const t = new Float64Array(3);
  if (v === undefined || v === null) return { R, t };
  if (!Array.isArray(v) || v.length !== 16) fail(field, "is not an array of 16 numbers");
  const m = (v as unknown[]).map((x, i) => num(x, `${field}[${i}]`));
  for (let r = 0; r < 3; ++r) {
    for (let c = 0; c < 3; ++c) R[r * 3 + c] = m[r * 4 + c];
    t[r] = m[r * 4 + 3];
  }
  let orth = 0;
  for (let a = 0; a < 3; ++a) {
    for (let b = 0; b < 3; ++b) {
      let d = 0;
      for (let k = 0; k < 3; ++k) d += R[k * 3 + a] * R[k * 3 + b];
      orth = Math.max(orth, Math.abs(d - (a === b ? 1 : 0)));
    }
  }
  if (orth > 1e-4 || Math.abs(m[12]) > 1e-4 || Math.abs(m[13]) > 1e-4 || Math.abs(m[14]) > 1e-4 || Math.abs(m[15] - 1) > 1e-4) {
    fail(field, "is not a rigid transform");
  }
  return { R, t };
}

// a * b for rigid (R, t) pairs: (Ra Rb, Ra tb + ta).
function compose(a: { R: Float64Array; t: Float64Array }, b: { R: Float64Array; t: Float64Array }) {
  const R = new Float64Array(9);
  const t = new Float64Array(3);
  for (let r = 0; r < 3; ++r) {
    for (let c = 0; c < 3; ++c) {
      R[r * 3 + c] = a.R[r * 3] * b.R[c] + a.R[r * 3 + 1] * b.R[3 + c] + a.R[r * 3 + 2] * b.R[6 + c];
    }
    t[r] = a.R[r * 3] * b.t[0] + a.R[r * 3 + 1] * b.t[1] + a.R[r * 3 + 2] * b.t[2] + a.t[r];
  }
  return { R, t };
}
function inverse(a: { R: Float64Array; t: Float64Array }) {
  const R = new Float64Array(9);
  for (let r = 0; r < 3; ++r) for (let c = 0; c < 3; ++c) R[r * 3 + c] = a.R[c * 3 + r];
  const t = new Float64Array(3);
  for (let r = 0; r < 3; ++r) t[r] = -(R[r * 3] * a.t[0] + R[r * 3 + 1] * a.t[1] + R[r * 3 + 2] * a.t[2]);
  return { R, t };
}

/** The rig JSON's colour cameras (index = the rig's sensor index), as UvCamerasFromRig builds them. */
export function uvCamerasFromRig(rig: unknown): UvCamera[] {
  if (rig === null || typeof rig !== "object" || Array.isArray(rig)) fail("rig", "is not an object");
  const sensors = (rig as Record<string, unknown>).sensors;
  if (!Array.isArray(sensors) || sensors.length < 1 || sensors.length > 64) {
    fail("sensors", "is not an array of 1-64 sensors");
  }
  return sensors.map((s: unknown, i: number) => {
    if (s === null || typeof s !== "object") fail(`sensors[${i}]`, "is not an object");
    const o = s as Record<string, unknown>;
    const depth = parseCamera(o.depth_camera, `sensors[${i}].depth_camera`);
    const color = o.color_camera === undefined || o.color_camera === null ? depth : parseCamera(o.color_camera, `sensors[${i}].color_camera`);
    const T_rig_depth = parsePose(o.T_rig_depth, `sensors[${i}].T_rig_depth`);
    const T_color_depth = parsePose(o.T_color_depth, `sensors[${i}].T_color_depth`);
    const T_rig_color = compose(T_rig_depth, inverse(T_color_depth));
    const T_color_rig = inverse(T_rig_color);
    return { intrinsics: color, R: T_color_rig.R, t: T_color_rig.t };
  });
}

export interface TileLayout {
  tileWidth: number;
  tileHeight: number;
  columns: number;
  rows: number;
}
/** texture::MakeTileLayout: a grid of ceil(sqrt(n)) columns of tiles as large as the largest image. */
export function makeTileLayout(cameras: UvCamera[]): TileLayout {
  const n = cameras.length;
  const l = { tileWidth: 0, tileHeight: 0, columns: 0, rows: 0 };
  if (n === 0) return l;
  for (const c of cameras) {
    l.tileWidth = Math.max(l.tileWidth, c.intrinsics.width);
    l.tileHeight = Math.max(l.tileHeight, c.intrinsics.height);
  }
  l.columns = Math.ceil(Math.sqrt(n) - 1e-9);
  l.rows = Math.floor((n + l.columns - 1) / l.columns);
  return l;
}

// CameraModel::Distort (Brown-Conrady, OpenCV's rational form) then the pinhole.
function project(k: Intrinsics, x: number, y: number, z: number): [number, number] {
  const d = k.distortion;
  const xn = x / z;
  const yn = y / z;
  const r2 = xn * xn + yn * yn;
  const r4 = r2 * r2;
  const r6 = r4 * r2;
  const radial = (1 + d[0] * r2 + d[1] * r4 + d[4] * r6) / (1 + d[5] * r2 + d[6] * r4 + d[7] * r6);
  const xd = xn * radial + 2 * d[2] * xn * yn + d[3] * (r2 + 2 * xn * xn);
  const yd = yn * radial + d[2] * (r2 + 2 * yn * yn) + 2 * d[3] * xn * yn;
  return [k.fx * xd + k.cx, k.fy * yd + k.cy];
}

/**
 * UVs (u, v per vertex, origin top-left, v down) of `positions` (rig frame) from `sourceCamera`;
 * vertices with NO_CAMERA get (0, 0). Throws naming the vertex for a camera index out of range.
 */
export function computeReceiverUvs(positions: Float32Array, sourceCamera: Uint8Array, cameras: UvCamera[]): Float32Array {
  const n = positions.length / 3;
  if (sourceCamera.length !== n) {
    throw new RangeError(`receiver UVs: source_camera has ${sourceCamera.length} entries for ${n} vertices`);
  }
  const layout = makeTileLayout(cameras);
  const W = layout.tileWidth * layout.columns;
  const H = layout.tileHeight * layout.rows;
  const cols = Math.max(layout.columns, 1);
  const uvs = new Float32Array(2 * n);
  for (let i = 0; i < n; ++i) {
    const c = sourceCamera[i];
    if (c === NO_CAMERA) continue;
    if (c >= cameras.length) {
      throw new RangeError(`receiver UVs: vertex ${i} has source_camera ${c} but there are ${cameras.length} cameras`);
    }
    const cam = cameras[c];
    const { R, t } = cam;
    const k = cam.intrinsics;
    const px = positions[3 * i];
    const py = positions[3 * i + 1];
    const pz = positions[3 * i + 2];
    const x = R[0] * px + R[1] * py + R[2] * pz + t[0];
    const y = R[3] * px + R[4] * py + R[5] * pz + t[1];
    const z = R[6] * px + R[7] * py + R[8] * pz + t[2];
    let u = 0;
    let v = 0;
    if (z > 1e-9) [u, v] = project(k, x, y, z);
    u = Math.min(Math.max(u, 0), k.width - 1);
    v = Math.min(Math.max(v, 0), k.height - 1);
    const col = c % cols;
    const row = Math.floor(c / cols);
    uvs[2 * i] = (col * layout.tileWidth + u + 0.5) / W;
    uvs[2 * i + 1] = (row * layout.tileHeight + v + 0.5) / H;
  }
  return uvs;
}
