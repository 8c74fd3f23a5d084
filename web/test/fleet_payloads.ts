// Builds fleet payloads ("TMND" map nodes, "TMFR" robot states) byte by byte from the format's table
// (docs/viewer.md, "Map mode"), for the decoder and view tests.
import { deflateSync } from "node:zlib";

export interface PartSpec {
  kind: number;
  compression: number;
  raw: Uint8Array;
  /** Overrides of the part header (for malformed payloads). */
  rawSize?: number;
  stored?: Uint8Array;
  reserved?: number;
}

export interface NodeSpec {
  ix?: number;
  iy?: number;
  sizeM?: number;
  version?: number;
  flags?: number;
  originZ?: number;
  parts?: PartSpec[];
  partCount?: number;
  formatVersion?: number;
  trailing?: number;
}

class Writer {
  private readonly bytes: number[] = [];
  private readonly scratch = new DataView(new ArrayBuffer(8));
  u8(v: number): this {
    this.bytes.push(v & 0xff);
    return this;
  }
  private put(n: number): this {
    for (let i = 0; i < n; ++i) this.bytes.push(this.scratch.getUint8(i));
    return this;
  }
  u16(v: number): this { this.scratch.setUint16(0, v, true); return this.put(2); }
  u32(v: number): this { this.scratch.setUint32(0, v >>> 0, true); return this.put(4); }
  i32(v: number): this { this.scratch.setInt32(0, v, true); return this.put(4); }
  f32(v: number): this { this.scratch.setFloat32(0, v, true); return this.put(4); }
  f64(v: number): this { this.scratch.setFloat64(0, v, true); return this.put(8); }
  u64(v: number): this { this.scratch.setBigUint64(0, BigInt(v), true); return this.put(8); }
  raw(b: Uint8Array): this {
    for (const x of b) this.bytes.push(x);
    return this;
  }
  done(): Uint8Array {
    return Uint8Array.from(this.bytes);
  }
}

export function pointsRaw(xyz: number[], rgb: number[]): Uint8Array {
  const w = new Writer().u32(xyz.length / 3);
  for (const v of xyz) w.f32(v);
  for (const c of rgb) w.u8(c);
  return w.done();
}

/** x y z u v per vertex. */
export function verticesRaw(xyzuv: number[]): Uint8Array {
  const w = new Writer().u32(xyzuv.length / 5);
  for (const v of xyzuv) w.f32(v);
  return w.done();
}

export function indicesRaw(idx: number[]): Uint8Array {
  const w = new Writer().u32(idx.length / 3);
  for (const i of idx) w.u32(i);
  return w.done();
}

/** Not a decodable picture: enough of a JPEG (SOI, EOI) for the decoder, which keeps the bytes. */
export const FAKE_JPEG = Uint8Array.from([0xff, 0xd8, 0xff, 0xe0, 0, 0x10, 0x4a, 0x46, 0x49, 0x46, 0, 0xff, 0xd9]);

export function zlib(raw: Uint8Array): Uint8Array {
  return new Uint8Array(deflateSync(raw));
}

export function part(kind: number, raw: Uint8Array, compression = 0): PartSpec {
  return { kind, compression, raw };
}

export function mapNodePayload(s: NodeSpec = {}): Uint8Array {
  const parts = s.parts ?? [];
  const w = new Writer()
    .raw(Uint8Array.from([0x54, 0x4d, 0x4e, 0x44])) // "TMND"
    .u8(s.formatVersion ?? 1)
    .u8(s.flags ?? 0)
    .u16(0)
    .i32(s.ix ?? 0)
    .i32(s.iy ?? 0)
    .f32(s.sizeM ?? 12.7)
    .u32(s.partCount ?? parts.length)
    .u64(s.version ?? 1)
    .f64(s.originZ ?? 0);
  for (const p of parts) {
    const stored = p.stored ?? (p.compression === 1 ? zlib(p.raw) : p.raw);
    w.u8(p.kind).u8(p.compression).u16(p.reserved ?? 0).u32(p.rawSize ?? p.raw.length).u32(stored.length).raw(stored);
  }
  for (let i = 0; i < (s.trailing ?? 0); ++i) w.u8(0);
  return w.done();
}

/** A flat node: a 2 x 2-quad grid over the cell at height `h`, three points above it, and a texture. */
export function flatNode(ix: number, iy: number, version: number, opts: { h?: number; zlibbed?: boolean; sizeM?: number } = {}): Uint8Array {
  const s = opts.sizeM ?? 12.7;
  const h = opts.h ?? 0;
  const c = opts.zlibbed ? 1 : 0;
  const xyzuv: number[] = [];
  for (let j = 0; j <= 2; ++j) for (let i = 0; i <= 2; ++i) xyzuv.push((i * s) / 2, (j * s) / 2, h, i / 2, 1 - j / 2);
  const idx: number[] = [];
  for (let j = 0; j < 2; ++j) {
    for (let i = 0; i < 2; ++i) {
      const a = j * 3 + i;
      idx.push(a, a + 1, a + 4, a, a + 4, a + 3);
    }
  }
  return mapNodePayload({
    ix, iy, version, sizeM: s, originZ: 100,
    parts: [
      part(1, pointsRaw([1, 1, h + 1, 2, 2, h + 2, 3, 3, h + 3], [255, 0, 0, 0, 255, 0, 0, 0, 255]), c),
      part(2, FAKE_JPEG, 2),
      part(3, verticesRaw(xyzuv), c),
      part(4, indicesRaw(idx), c),
    ],
  });
}

export function removedNode(ix: number, iy: number, version: number): Uint8Array {
  return mapNodePayload({ ix, iy, version, flags: 1 });
}

export interface RobotSpec {
  robot: number;
  tS: number;
  x: number;
  y: number;
  z?: number;
  yawRad?: number;
  reserved?: number;
}

export function robotsPayload(robots: RobotSpec[], opts: { count?: number; version?: number } = {}): Uint8Array {
  const w = new Writer()
    .raw(Uint8Array.from([0x54, 0x4d, 0x46, 0x52])) // "TMFR"
    .u8(opts.version ?? 1)
    .u8(0)
    .u16(0)
    .u32(opts.count ?? robots.length);
  for (const r of robots) w.u32(r.robot).u32(r.reserved ?? 0).f64(r.tS).f64(r.x).f64(r.y).f64(r.z ?? 0).f64(r.yawRad ?? 0);
  return w.done();
}
