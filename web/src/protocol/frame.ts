// Mesh frame decoding (docs/codec.md; codec/frame.cpp and codec/mesh_codec.cpp): the 16-byte frame
// header, the geometry section (meshopt, draco, raw+lzf, raw+zlib) and the views appearance section.
// The input is untrusted: every size, count and index is checked before it is used, and errors name the
// section, field and value as the C++ decoder's do. Normals are recomputed from the triangles
// (TriangleMesh::ComputeVertexNormals: area-weighted, unit, zero for unused vertices).
//
// Draco policy. The C++ decoders refuse draco unless the caller passes allow_draco, because Debian's
// native libdraco 1.5.5 decoder has open crash reports on malformed input. Here draco is decoded when
// `options.allowDraco` is set or when the stream's StreamInfo announces `geometry: "draco"` (the sender
// chose it on purpose); otherwise a draco frame is refused with the C++ error. The decoder here runs as
// WebAssembly, whose memory faults end in an exception inside its own heap rather than in the page.
import { MeshoptDecoder } from "meshoptimizer";
import type { DracoDecoderModule } from "draco3d";
import type { DecodedMeshFrame, StreamInfo, TextureRegion } from "./types";
import { lzfDecompress, LzfError } from "./lzf";
import { computeReceiverUvs, uvCamerasFromRig, type UvCamera } from "./receiver_uvs";
import { MessageType, parseMessage, hex } from "./wire";

export class FrameError extends Error {
  constructor(
    /** "frame header", "geometry header", "geometry position stream", "frame views region 2", ... */
    readonly section: string,
    message: string,
    readonly kind: "corrupt" | "unsupported" | "out_of_range" = "corrupt",
  ) {
    super(message);
    this.name = "FrameError";
  }
}

function fail(section: string, what: string, kind: FrameError["kind"] = "corrupt"): never {
  throw new FrameError(section, `${section}: ${what}`, kind);
}

export const FRAME_MAGIC = 0x52464d54; // "TMFR"
export const FRAME_HEADER_SIZE = 16;
export const GEOMETRY_HEADER_SIZE = 40;
export const Backend = { meshopt: 1, draco: 2, rawLzf: 3, rawZlib: 4 } as const;
export const BACKEND_NAMES = ["", "meshopt", "draco", "raw+lzf", "raw+zlib"] as const;

export interface FrameLimits {
  maxVertices: number;
  maxTriangles: number;
  maxTexturePixels: number;
}
export const DEFAULT_FRAME_LIMITS: FrameLimits = { maxVertices: 4 << 20, maxTriangles: 8 << 20, maxTexturePixels: 1 << 25 };

export interface DecodeOptions {
  allowDraco?: boolean;
  limits?: FrameLimits;
}

/** What a geometry section holds, from its header alone (validated). */
export interface GeometryInfo {
  backend: number;
  backendName: string;
  numVertices: number;
  numTriangles: number;
  colors: boolean;
  sourceCamera: boolean;
  uvs: boolean;
  zstd: boolean;
  positionBits: number;
  colorBits: number;
  uvBits: number;
  origin: Float32Array;
  extent: Float32Array;
}

/** The geometry of a frame as decoded, before normals and receiver UVs. */
export interface DecodedGeometry {
  info: GeometryInfo;
  positions: Float32Array;
  indices: Uint32Array;
  colors: Uint8Array | null;
  sourceCamera: Uint8Array | null;
  uvs: Float32Array | null;
}

const HAS_COLORS = 1;
const HAS_CAMERA = 2;
const HAS_UVS = 4;
const ZSTD_BODY = 8;
const KNOWN_ATTRIBUTES = 15;

function view(b: Uint8Array): DataView {
  return new DataView(b.buffer, b.byteOffset, b.byteLength);
}

/** %g-like text of a float for error messages (fmt's "{}" of a float is the shortest round trip). */
function fnum(x: number): string {
  return Number.isFinite(x) ? String(x) : Number.isNaN(x) ? "nan" : x > 0 ? "inf" : "-inf";
}

export function parseGeometryHeader(bytes: Uint8Array, limits: FrameLimits = DEFAULT_FRAME_LIMITS): GeometryInfo {
  const S = "geometry header";
  if (bytes.length < GEOMETRY_HEADER_SIZE) fail(S, `${bytes.length} bytes, ${GEOMETRY_HEADER_SIZE} needed`);
  const h = bytes;
  const v = view(bytes);
  if (h[0] < 1 || h[0] > 4) fail(S, `backend ${h[0]} is not 1-4`);
  if (h[1] !== 1) fail(S, `version ${h[1]} is not 1`, "unsupported");
  if ((h[2] & ~KNOWN_ATTRIBUTES) !== 0) fail(S, `attributes 0x${h[2].toString(16).padStart(2, "0")} has unknown bits`);
  const backend = h[0];
  const raw = backend === Backend.rawLzf || backend === Backend.rawZlib;
  if (h[2] & ZSTD_BODY && backend !== Backend.meshopt) fail(S, "zstd body bit set for a backend other than meshopt");
  const info: GeometryInfo = {
    backend,
    backendName: BACKEND_NAMES[backend],
    numVertices: 0,
    numTriangles: 0,
    colors: (h[2] & HAS_COLORS) !== 0,
    sourceCamera: (h[2] & HAS_CAMERA) !== 0,
    uvs: (h[2] & HAS_UVS) !== 0,
    zstd: (h[2] & ZSTD_BODY) !== 0,
    positionBits: h[3],
    colorBits: h[4],
    uvBits: h[5],
    origin: new Float32Array(3),
    extent: new Float32Array(3),
  };
  if (raw ? info.positionBits !== 0 : info.positionBits < 1 || info.positionBits > 16) {
    fail(S, `position_bits ${info.positionBits} is not ${raw ? "0" : "in 1-16"}`);
  }
  if (info.colorBits < 1 || info.colorBits > 8 || (raw && info.colorBits !== 8)) {
    fail(S, `color_bits ${info.colorBits} is not in 1-8`);
  }
  if (raw || !info.uvs ? info.uvBits !== 0 : info.uvBits < 1 || info.uvBits > 16) {
    fail(S, `uv_bits ${info.uvBits} does not fit the uv attribute`);
  }
  if (v.getUint16(6, true) !== 0) fail(S, `reserved ${v.getUint16(6, true)} is not 0`);
  info.numVertices = v.getUint32(8, true);
  info.numTriangles = v.getUint32(12, true);
  if (info.numVertices > limits.maxVertices) {
    fail(S, `num_vertices ${info.numVertices} exceeds the limit of ${limits.maxVertices}`, "out_of_range");
  }
  if (info.numTriangles > limits.maxTriangles) {
    fail(S, `num_triangles ${info.numTriangles} exceeds the limit of ${limits.maxTriangles}`, "out_of_range");
  }
  if (info.numTriangles > 0 && info.numVertices === 0) fail(S, `num_triangles ${info.numTriangles} with no vertices`);
  for (let a = 0; a < 3; ++a) {
    const o = v.getFloat32(16 + 4 * a, true);
    const e = v.getFloat32(28 + 4 * a, true);
    if (!Number.isFinite(o) || !Number.isFinite(e) || e < 0) {
      fail(S, `origin ${fnum(o)} / extent ${fnum(e)} on axis ${a} is not a finite box`);
    }
    info.origin[a] = o;
    info.extent[a] = e;
  }
  return info;
}

// ---------------------------------------------------------------------------------------------------------
// Backends.

function rawSize(nv: number, nt: number, info: GeometryInfo): number {
  return nv * 12 + (info.colors ? nv * 3 : 0) + (info.sourceCamera ? nv : 0) + (info.uvs ? nv * 8 : 0) + nt * 12;
}

async function inflate(packed: Uint8Array, raw: number): Promise<Uint8Array> {
  const S = "geometry zlib body";
  const out = new Uint8Array(raw);
  let n = 0;
  try {
    const stream = new Blob([packed as Uint8Array<ArrayBuffer>]).stream().pipeThrough(new DecompressionStream("deflate"));
    const reader = stream.getReader();
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      if (n + value.length > raw) {
        await reader.cancel();
        fail(S, `decompresses to more than raw_size ${raw}`);
      }
      out.set(value, n);
      n += value.length;
    }
  } catch (e) {
    if (e instanceof FrameError) throw e;
    fail(S, `${(e as Error).message} (decompressed ${n} of raw_size ${raw}, ${packed.length} bytes)`);
  }
  if (n !== raw) fail(S, `decompressed ${n} of raw_size ${raw} (${packed.length} bytes)`);
  return out;
}

async function decodeRaw(body: Uint8Array, info: GeometryInfo): Promise<DecodedGeometry> {
  const nv = info.numVertices;
  const nt = info.numTriangles;
  if (body.length < 4) fail("geometry raw body", "raw_size truncated");
  const raw = view(body).getUint32(0, true);
  const expected = rawSize(nv, nt, info);
  if (raw !== expected) fail("geometry raw body", `raw_size ${raw} is not the ${expected} bytes of the header's counts`);
  const packed = body.subarray(4);
  let bytes: Uint8Array;
  if (info.backend === Backend.rawLzf) {
    if (packed.length === raw) {
      bytes = packed.slice();
    } else if (packed.length > raw) {
      fail("geometry lzf body", `${packed.length} bytes exceed raw_size ${raw}`);
    } else {
      try {
        bytes = lzfDecompress(packed, raw);
      } catch (e) {
        if (!(e instanceof LzfError)) throw e;
        // lzf_decompress returns 0 for malformed input: the C++ message says so.
        fail("geometry lzf body", `decompressed 0 bytes, raw_size is ${raw} (${e.message})`);
      }
    }
  } else {
    bytes = await inflate(packed, raw);
  }
  // Copy out into aligned arrays (little-endian loads).
  const v = view(bytes);
  let p = 0;
  const positions = new Float32Array(3 * nv);
  for (let i = 0; i < 3 * nv; ++i, p += 4) positions[i] = v.getFloat32(p, true);
  let colors: Uint8Array | null = null;
  if (info.colors) {
    colors = bytes.slice(p, p + 3 * nv);
    p += 3 * nv;
  }
  let sourceCamera: Uint8Array | null = null;
  if (info.sourceCamera) {
    sourceCamera = bytes.slice(p, p + nv);
    p += nv;
  }
  let uvs: Float32Array | null = null;
  if (info.uvs) {
    uvs = new Float32Array(2 * nv);
    for (let i = 0; i < 2 * nv; ++i, p += 4) uvs[i] = v.getFloat32(p, true);
  }
  const indices = new Uint32Array(3 * nt);
  for (let i = 0; i < 3 * nt; ++i, p += 4) {
    const k = v.getUint32(p, true);
    if (k >= nv) fail("geometry raw body", `triangle ${Math.floor(i / 3)} index ${k} is not below num_vertices ${nv}`);
    indices[i] = k;
  }
  for (let i = 0; i < nv; ++i) {
    if (!Number.isFinite(positions[3 * i]) || !Number.isFinite(positions[3 * i + 1]) || !Number.isFinite(positions[3 * i + 2])) {
      fail("geometry raw body", `position ${i} is not finite`);
    }
  }
  return { info, positions, indices, colors, sourceCamera, uvs };
}

async function decodeMeshopt(body: Uint8Array, info: GeometryInfo): Promise<DecodedGeometry> {
  if (info.zstd) fail("geometry zstd body", "zstd body is not supported by this viewer", "unsupported");
  await MeshoptDecoder.ready;
  const nv = info.numVertices;
  const nt = info.numTriangles;
  const streams = body;
  const sv = view(streams);
  let at = 0;
  const readStream = (name: string): Uint8Array => {
    if (streams.length - at < 4) fail(`geometry ${name} stream`, "size field truncated");
    const size = sv.getUint32(at, true);
    at += 4;
    if (size > streams.length - at) fail(`geometry ${name} stream`, `size ${size} exceeds the ${streams.length - at} bytes left`);
    const s = streams.subarray(at, at + size);
    at += size;
    return s;
  };
  const getStream = (name: string, stride: number): Uint8Array => {
    const s = readStream(name);
    const out = new Uint8Array(nv * stride);
    try {
      MeshoptDecoder.decodeVertexBuffer(out, nv, stride, s);
    } catch {
      fail(`geometry ${name} stream`, `meshopt vertex data of ${s.length} bytes is malformed for ${nv} vertices`);
    }
    return out;
  };
  // Positions: q in the box, dequantized with the C++'s float math (origin + q * (extent / levels)).
  const pos = view(getStream("position", 8));
  const positions = new Float32Array(3 * nv);
  {
    const levels = 2 ** info.positionBits - 1;
    const step = [0, 1, 2].map((a) => Math.fround(info.extent[a] / levels));
    for (let i = 0; i < nv; ++i) {
      for (let a = 0; a < 3; ++a) {
        positions[3 * i + a] = Math.fround(info.origin[a] + Math.fround(pos.getUint16(8 * i + 2 * a, true) * step[a]));
      }
    }
  }
  let colors: Uint8Array | null = null;
  let sourceCamera: Uint8Array | null = null;
  if (info.colors || info.sourceCamera) {
    const s = getStream("attribute", 4);
    const levels = 2 ** info.colorBits - 1;
    const half = levels >> 1;
    if (info.colors) {
      colors = new Uint8Array(3 * nv);
      for (let i = 0; i < nv; ++i) {
        for (let c = 0; c < 3; ++c) colors[3 * i + c] = Math.floor((s[4 * i + c] * 255 + half) / levels) & 0xff;
      }
    }
    if (info.sourceCamera) {
      sourceCamera = new Uint8Array(nv);
      for (let i = 0; i < nv; ++i) sourceCamera[i] = s[4 * i + 3];
    }
  }
  let uvs: Float32Array | null = null;
  if (info.uvs) {
    const s = view(getStream("uv", 4));
    const levels = 2 ** info.uvBits - 1;
    uvs = new Float32Array(2 * nv);
    for (let i = 0; i < 2 * nv; ++i) uvs[i] = Math.fround(s.getUint16(2 * i, true) / levels);
  }
  const indexBytes = readStream("index");
  if (at !== streams.length) fail("geometry meshopt body", `${streams.length - at} trailing bytes`);
  const indices = new Uint32Array(3 * nt);
  try {
    MeshoptDecoder.decodeIndexBuffer(new Uint8Array(indices.buffer), 3 * nt, 4, indexBytes);
  } catch {
    fail("geometry index stream", `meshopt index data of ${indexBytes.length} bytes is malformed for ${nt} triangles`);
  }
  for (let i = 0; i < 3 * nt; ++i) {
    if (indices[i] >= nv) {
      fail("geometry index stream", `triangle ${Math.floor(i / 3)} index ${indices[i]} is not below num_vertices ${nv}`);
    }
  }
  return { info, positions, indices, colors, sourceCamera, uvs };
}

// draco3d is loaded on first use. Under Node the package finds its wasm beside itself; a browser bundle
// sets the wasm's URL first (draco_browser.ts, which holds the bundler-specific import).
let dracoWasmUrl: string | undefined;
let dracoModule: Promise<DracoDecoderModule> | undefined;
/** Where the browser fetches draco_decoder.wasm from (call before the first draco frame). */
export function setDracoWasmUrl(url: string): void {
  dracoWasmUrl = url;
  dracoModule = undefined;
}
function loadDraco(): Promise<DracoDecoderModule> {
  dracoModule ??= (async () => {
    // The decoder's own glue, not the package's main (which loads the encoder too).
    const create = (await import("draco3d/draco_decoder_nodejs.js")).default;
    if (dracoWasmUrl !== undefined) {
      const response = await fetch(dracoWasmUrl);
      if (!response.ok) throw new Error(`draco decoder: fetching ${dracoWasmUrl}: HTTP ${response.status}`);
      return create({ wasmBinary: await response.arrayBuffer() });
    }
    return create({});
  })();
  return dracoModule;
}

async function decodeDraco(body: Uint8Array, info: GeometryInfo, limits: FrameLimits): Promise<DecodedGeometry> {
  const S = "geometry draco body";
  const draco = await loadDraco();
  const decoder = new draco.Decoder();
  const mesh = new draco.Mesh();
  try {
    const status = decoder.DecodeArrayToMesh(body, body.length, mesh);
    if (!status.ok()) fail(S, status.error_msg());
    const nv = mesh.num_points();
    const nt = mesh.num_faces();
    if (nv > limits.maxVertices || nt > limits.maxTriangles) fail(S, `${nv} vertices, ${nt} triangles exceed the limits`);
    const attr = (type: number) => {
      const id = decoder.GetAttributeId(mesh, type);
      return id < 0 ? null : decoder.GetAttribute(mesh, id);
    };
    const pos = attr(draco.POSITION);
    if (pos === null || pos.num_components() !== 3) fail(S, "no 3-component position attribute");
    const col = attr(draco.COLOR);
    const cam = attr(draco.GENERIC);
    const uv = attr(draco.TEX_COORD);
    if (info.colors !== (col !== null) || info.sourceCamera !== (cam !== null) || info.uvs !== (uv !== null)) {
      fail(S, "attributes differ from the header's");
    }
    const read = <T extends Float32Array | Uint8Array | Uint32Array>(
      make: (n: number) => T,
      count: number,
      get: (bytes: number, ptr: number) => boolean,
    ): T => {
      const out = make(count);
      const bytes = out.byteLength;
      const ptr = draco._malloc(Math.max(bytes, 4));
      try {
        if (!get(bytes, ptr)) fail(S, "attribute data could not be read");
        out.set(new (out.constructor as new (b: ArrayBuffer, o: number, n: number) => T)(draco.HEAPU8.buffer as ArrayBuffer, ptr, count));
      } finally {
        draco._free(ptr);
      }
      return out;
    };
    const positions = read((n) => new Float32Array(n), 3 * nv, (b, p) =>
      decoder.GetAttributeDataArrayForAllPoints(mesh, pos, draco.DT_FLOAT32, b, p),
    );
    const colors =
      col && col.num_components() === 3
        ? read((n) => new Uint8Array(n), 3 * nv, (b, p) => decoder.GetAttributeDataArrayForAllPoints(mesh, col, draco.DT_UINT8, b, p))
        : col
          ? fail(S, `colour attribute has ${col.num_components()} components, not 3`)
          : null;
    const sourceCamera =
      cam && cam.num_components() === 1
        ? read((n) => new Uint8Array(n), nv, (b, p) => decoder.GetAttributeDataArrayForAllPoints(mesh, cam, draco.DT_UINT8, b, p))
        : cam
          ? fail(S, `camera attribute has ${cam.num_components()} components, not 1`)
          : null;
    const uvs =
      uv && uv.num_components() === 2
        ? read((n) => new Float32Array(n), 2 * nv, (b, p) => decoder.GetAttributeDataArrayForAllPoints(mesh, uv, draco.DT_FLOAT32, b, p))
        : uv
          ? fail(S, `uv attribute has ${uv.num_components()} components, not 2`)
          : null;
    const indices = read((n) => new Uint32Array(n), 3 * nt, (b, p) => decoder.GetTrianglesUInt32Array(mesh, b, p));
    for (let i = 0; i < 3 * nt; ++i) {
      if (indices[i] >= nv) fail(S, `triangle ${Math.floor(i / 3)} index ${indices[i]} is not below the ${nv} vertices`);
    }
    return { info: { ...info, numVertices: nv, numTriangles: nt }, positions, indices, colors, sourceCamera, uvs };
  } finally {
    draco.destroy(mesh);
    draco.destroy(decoder);
  }
}

/**
 * Decodes a geometry section that fills `bytes` (GeometryDecoder::Decode). Draco only with `allowDraco`.
 */
export async function decodeGeometry(
  bytes: Uint8Array,
  options: { allowDraco?: boolean; limits?: FrameLimits } = {},
): Promise<DecodedGeometry> {
  const limits = options.limits ?? DEFAULT_FRAME_LIMITS;
  const info = parseGeometryHeader(bytes, limits);
  const body = bytes.subarray(GEOMETRY_HEADER_SIZE);
  switch (info.backend) {
    case Backend.draco:
      if (!options.allowDraco) {
        fail("geometry backend", "draco is not decoded here (not hardened against untrusted input)", "unsupported");
      }
      return decodeDraco(body, info, limits);
    case Backend.rawLzf:
    case Backend.rawZlib:
      return decodeRaw(body, info);
    default:
      return decodeMeshopt(body, info);
  }
}

/** TriangleMesh::ComputeVertexNormals in float arithmetic: sums of face cross products, normalized. */
export function computeVertexNormals(positions: Float32Array, indices: Uint32Array): Float32Array {
  const f = Math.fround;
  const sum = new Float32Array(positions.length);
  for (let t = 0; t < indices.length; t += 3) {
    const a = 3 * indices[t];
    const b = 3 * indices[t + 1];
    const c = 3 * indices[t + 2];
    const e1x = f(positions[b] - positions[a]);
    const e1y = f(positions[b + 1] - positions[a + 1]);
    const e1z = f(positions[b + 2] - positions[a + 2]);
    const e2x = f(positions[c] - positions[a]);
    const e2y = f(positions[c + 1] - positions[a + 1]);
    const e2z = f(positions[c + 2] - positions[a + 2]);
    const nx = f(f(e1y * e2z) - f(e1z * e2y));
    const ny = f(f(e1z * e2x) - f(e1x * e2z));
    const nz = f(f(e1x * e2y) - f(e1y * e2x));
    for (const v of [a, b, c]) {
      sum[v] += nx;
      sum[v + 1] += ny;
      sum[v + 2] += nz;
    }
  }
  for (let v = 0; v < sum.length; v += 3) {
    const len = f(Math.sqrt(f(f(f(sum[v] * sum[v]) + f(sum[v + 1] * sum[v + 1])) + f(sum[v + 2] * sum[v + 2]))));
    if (len > 0) {
      sum[v] = sum[v] / len;
      sum[v + 1] = sum[v + 1] / len;
      sum[v + 2] = sum[v + 2] / len;
    } else {
      sum[v] = sum[v + 1] = sum[v + 2] = 0;
    }
  }
  return sum;
}

// ---------------------------------------------------------------------------------------------------------
// Views appearance.

/** Width and height from a JPEG's SOF marker, or null when the bytes are not a JPEG with one. */
export function jpegSize(jpeg: Uint8Array): { width: number; height: number } | null {
  if (jpeg.length < 4 || jpeg[0] !== 0xff || jpeg[1] !== 0xd8) return null;
  let p = 2;
  while (p + 4 <= jpeg.length) {
    if (jpeg[p] !== 0xff) return null;
    const marker = jpeg[p + 1];
    if (marker === 0xff) {
      ++p;
      continue;
    }
    if (marker === 0xd8 || marker === 0x01 || (marker >= 0xd0 && marker <= 0xd7)) {
      p += 2;
      continue;
    }
    const len = (jpeg[p + 2] << 8) | jpeg[p + 3];
    if (len < 2 || p + 2 + len > jpeg.length) return null;
    const sof = marker >= 0xc0 && marker <= 0xcf && marker !== 0xc4 && marker !== 0xc8 && marker !== 0xcc;
    if (sof) {
      if (len < 7) return null;
      return { height: (jpeg[p + 5] << 8) | jpeg[p + 6], width: (jpeg[p + 7] << 8) | jpeg[p + 8] };
    }
    if (marker === 0xda || marker === 0xd9) return null;
    p += 2 + len;
  }
  return null;
}

/** Parses a views appearance section into the texture's size and its JPEG crops (checked as the C++). */
export function parseViewsSection(
  appearance: Uint8Array,
  limits: FrameLimits = DEFAULT_FRAME_LIMITS,
): { width: number; height: number; regions: TextureRegion[] } {
  const S = "frame views section";
  if (appearance.length < 8) fail(S, `${appearance.length} bytes, 8 needed`);
  const v = view(appearance);
  const tw = v.getUint16(0, true);
  const th = v.getUint16(2, true);
  const count = v.getUint16(4, true);
  if (tw * th > limits.maxTexturePixels) {
    fail(S, `texture of ${tw} x ${th} pixels exceeds the limit of ${limits.maxTexturePixels}`, "out_of_range");
  }
  if (v.getUint16(6, true) !== 0) fail(S, `reserved ${v.getUint16(6, true)} is not 0`);
  if (count > 255 || count * 16 > appearance.length - 8) fail(S, `region_count ${count} does not fit the ${appearance.length} bytes`);
  const dataAt = 8 + 16 * count;
  let total = 0;
  const regions: TextureRegion[] = [];
  for (let i = 0; i < count; ++i) {
    const e = 8 + 16 * i;
    const R = `frame views region ${i}`;
    if (appearance[e + 1] !== 0 || appearance[e + 2] !== 0 || appearance[e + 3] !== 0) fail(R, "reserved bytes are not 0");
    const x = v.getUint16(e + 4, true);
    const y = v.getUint16(e + 6, true);
    const width = v.getUint16(e + 8, true);
    const height = v.getUint16(e + 10, true);
    if (width === 0 || height === 0 || x + width > tw || y + height > th) {
      fail(R, `(${x}, ${y}, ${width} x ${height}) is empty or outside the ${tw} x ${th} texture`);
    }
    const js = v.getUint32(e + 12, true);
    const left = appearance.length - dataAt - total;
    if (js > left) fail(R, `jpeg_size ${js} exceeds the ${left} bytes left`);
    regions.push({ camera: appearance[e], x, y, width, height, jpeg: appearance.subarray(dataAt + total, dataAt + total + js) });
    total += js;
  }
  if (dataAt + total !== appearance.length) fail(S, `${appearance.length - dataAt - total} trailing bytes`);
  for (let i = 0; i < regions.length; ++i) {
    const r = regions[i];
    const R = `frame views region ${i}`;
    const size = jpegSize(r.jpeg);
    if (size === null) fail(R, "not a JPEG file (no SOI marker or frame header)");
    if (size.width !== r.width || size.height !== r.height) {
      fail(R, `JPEG of ${size.width} x ${size.height} pixels does not fill the ${r.width} x ${r.height} pixels given`, "out_of_range");
    }
  }
  return { width: tw, height: th, regions };
}

// ---------------------------------------------------------------------------------------------------------
// Whole frames.

const cameraCache = new WeakMap<object, UvCamera[]>();
function camerasOf(rig: unknown): UvCamera[] {
  if (rig !== null && typeof rig === "object") {
    const hit = cameraCache.get(rig);
    if (hit) return hit;
    const cams = uvCamerasFromRig(rig);
    cameraCache.set(rig, cams);
    return cams;
  }
  return uvCamerasFromRig(rig);
}

/** A decoded frame payload, with what the header said (for tests and tools). */
export interface DecodedFramePayload extends DecodedGeometry {
  appearance: "none" | "vertex" | "views";
  uvsSent: boolean;
  texture: { width: number; height: number; regions: TextureRegion[] } | null;
  geometryBytes: number;
  appearanceBytes: number;
}

/** Decodes a mesh frame payload (FrameDecoder::Decode), without normals or receiver UVs. */
export async function decodeFramePayload(payload: Uint8Array, options: DecodeOptions = {}): Promise<DecodedFramePayload> {
  const limits = options.limits ?? DEFAULT_FRAME_LIMITS;
  const S = "frame header";
  if (payload.length < FRAME_HEADER_SIZE) fail(S, `${payload.length} bytes, ${FRAME_HEADER_SIZE} needed`);
  const h = payload;
  const v = view(payload);
  const magic = v.getUint32(0, true);
  if (magic !== FRAME_MAGIC) fail(S, `magic ${hex(magic, 8)} is not ${hex(FRAME_MAGIC, 8)}`);
  if (h[4] !== 1) fail(S, `version ${h[4]} is not 1`, "unsupported");
  if (h[5] > 2) fail(S, `appearance ${h[5]} is not 0-2`);
  if ((h[6] & ~3) !== 0 || !(h[6] & 1)) fail(S, `flags 0x${h[6].toString(16).padStart(2, "0")} are not a keyframe's`);
  if (h[7] !== 0) fail(S, `reserved ${h[7]} is not 0`);
  const gsize = v.getUint32(8, true);
  const asize = v.getUint32(12, true);
  const left = payload.length - FRAME_HEADER_SIZE;
  if (gsize > left || asize !== left - gsize) {
    fail(S, `geometry_size ${gsize} + appearance_size ${asize} is not the ${left} bytes after the header`);
  }
  const appearance = (["none", "vertex", "views"] as const)[h[5]];
  const uvsSent = (h[6] & 2) !== 0;
  const geometryBytes = payload.subarray(FRAME_HEADER_SIZE, FRAME_HEADER_SIZE + gsize);
  const appearanceBytes = payload.subarray(FRAME_HEADER_SIZE + gsize);
  const info = parseGeometryHeader(geometryBytes, limits);
  if (info.uvs !== uvsSent) fail(S, "the uvs-sent flag differs from the geometry's");
  const geometry = await decodeGeometry(geometryBytes, { allowDraco: options.allowDraco, limits });
  let texture: DecodedFramePayload["texture"] = null;
  if (appearance !== "views") {
    if (asize !== 0) fail(`frame appearance ${appearance}`, `appearance_size ${asize} is not 0`);
  } else {
    texture = parseViewsSection(appearanceBytes, limits);
  }
  return { ...geometry, appearance, uvsSent, texture, geometryBytes: gsize, appearanceBytes: asize };
}

/**
 * Decodes one mesh-frame wire message (header checked, then the payload) into what three.js draws:
 * normals recomputed, UVs recomputed from the StreamInfo's rig when a views frame has none. Draco is
 * decoded when `options.allowDraco` or when `info.geometry` is "draco" (see the policy above).
 */
export async function decodeMeshFrame(
  message: Uint8Array,
  info: StreamInfo | undefined,
  options: { allowDraco?: boolean; limits?: FrameLimits } = {},
): Promise<DecodedMeshFrame> {
  const { header, payload } = parseMessage(message);
  if (header.type !== MessageType.meshFrame) {
    throw new FrameError("wire message", `wire message: type ${header.type} is not a mesh frame`);
  }
  const allowDraco = options.allowDraco === true || info?.geometry === "draco";
  const f = await decodeFramePayload(payload, { allowDraco, limits: options.limits });
  let uvs = f.uvs;
  if (f.appearance === "views" && uvs === null && f.sourceCamera !== null) {
    if (info?.rig === undefined) {
      throw new FrameError(
        "receiver UVs",
        `receiver UVs: stream ${header.streamId} of sender ${header.senderId} sends views without UVs, and its stream info has no rig`,
      );
    }
    uvs = computeReceiverUvs(f.positions, f.sourceCamera, camerasOf(info.rig));
  }
  return {
    senderId: header.senderId,
    streamId: header.streamId,
    sequence: Number(header.sequence),
    captureTimeNs: header.captureTimeNs,
    positions: f.positions,
    indices: f.indices,
    normals: computeVertexNormals(f.positions, f.indices),
    colors: f.colors,
    sourceCamera: f.sourceCamera,
    uvs,
    texture: f.texture,
    image: null,
    bytes: message.length,
  };
}
