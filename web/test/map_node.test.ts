import { existsSync, readdirSync, readFileSync } from "node:fs";
import { join } from "node:path";
import { describe, expect, it } from "vitest";
import { decodeMapNode, fleetPayloadKind, MapNodeError, parseFleetRobots, parseMapNode } from "../src/protocol/map_node";
import { mapPayloadKind } from "../src/protocol/map_update";
import { parseMessage } from "../src/protocol/wire";
import {
  FAKE_JPEG, flatNode, type PartSpec, indicesRaw, mapNodePayload, part, pointsRaw, removedNode, robotsPayload, verticesRaw, zlib,
} from "./fleet_payloads";
import { VECTOR_DIR } from "./vectors";

async function error(p: Uint8Array): Promise<string> {
  try {
    await decodeMapNode(p);
    return "";
  } catch (err) {
    return (err as Error).message;
  }
}

function robotsError(p: Uint8Array): string {
  try {
    parseFleetRobots(p);
    return "";
  } catch (err) {
    return (err as Error).message;
  }
}

const tri = () => [part(3, verticesRaw([0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 0, 1, 0, 0, 0])), part(4, indicesRaw([0, 1, 2]))];

describe("TMND map nodes", () => {
  it("decodes every part, stored raw and zlib-compressed alike", async () => {
    for (const zlibbed of [false, true]) {
      const payload = flatNode(-3, 7, 42, { h: 1.5, zlibbed });
      expect(fleetPayloadKind(payload)).toBe("node");
      expect(mapPayloadKind(payload)).toBeNull();
      const n = await decodeMapNode(payload);
      expect([n.ix, n.iy, n.version, n.removed, n.originZ]).toEqual([-3, 7, 42, false, 100]);
      expect(n.sizeM).toBeCloseTo(12.7, 5);
      expect(n.points!.positions).toEqual(new Float32Array([1, 1, 2.5, 2, 2, 3.5, 3, 3, 4.5]));
      expect([...n.points!.colors]).toEqual([255, 0, 0, 0, 255, 0, 0, 0, 255]);
      expect(n.jpeg).toEqual(FAKE_JPEG);
      expect(n.mesh!.positions.length).toBe(27);
      expect(n.mesh!.uvs.length).toBe(18);
      expect(n.mesh!.indices.length).toBe(24);
      expect(n.mesh!.positions[3 * 8]).toBeCloseTo(12.7, 5);
      expect(n.mesh!.positions[3 * 8 + 2]).toBe(1.5);
      expect([n.mesh!.uvs[16], n.mesh!.uvs[17]]).toEqual([1, 0]);
      expect(n.bytes).toBe(payload.length);
    }
  });

  it("compresses: the zlib payload of a large node is smaller and decodes to the same arrays", async () => {
    const xyz: number[] = [], rgb: number[] = [];
    for (let i = 0; i < 5000; ++i) xyz.push(i % 13, (i * 7) % 13, 0.5), rgb.push(i % 256, 0, 128);
    const raw = mapNodePayload({ parts: [part(1, pointsRaw(xyz, rgb))] });
    const packed = mapNodePayload({ parts: [part(1, pointsRaw(xyz, rgb), 1)] });
    expect(packed.length).toBeLessThan(raw.length / 2);
    const a = await decodeMapNode(raw), b = await decodeMapNode(packed);
    expect(b.points!.positions).toEqual(a.points!.positions);
    expect(b.points!.colors).toEqual(a.points!.colors);
    expect(a.points!.positions.length).toBe(15000);
  });

  it("decodes a removed node (no parts) and a node without parts", async () => {
    const r = await decodeMapNode(removedNode(4, -2, 9));
    expect([r.removed, r.version, r.points, r.mesh, r.jpeg]).toEqual([true, 9, null, null, null]);
    const e = await decodeMapNode(mapNodePayload({ ix: 1, iy: 1 }));
    expect(e.removed).toBe(false);
  });

  it("names the field and value of a malformed header", async () => {
    const good = flatNode(2, 3, 1);
    const edit = (f: (p: Uint8Array, v: DataView) => void) => {
      const p = good.slice();
      f(p, new DataView(p.buffer));
      return error(p);
    };
    expect(await error(good.subarray(0, 39))).toBe("map node: 39 bytes is shorter than its 40-byte header");
    expect(await edit((p) => (p[0] = 0x55))).toBe('map node: magic: 0x444E4D55 is not 0x444E4D54 ("TMND")');
    expect(await edit((p) => (p[4] = 2))).toBe("map node: version: 2 is not 1");
    expect(await edit((p) => (p[5] = 4))).toBe("map node: flags: 0x04 has unknown bits");
    expect(await edit((_, v) => v.setUint16(6, 3, true))).toBe("map node: reserved: 3 is not 0");
    expect(await edit((_, v) => v.setFloat32(16, -1, true))).toBe("map node: size_m: -1 is not a positive size");
    expect(await edit((_, v) => v.setFloat32(16, NaN, true))).toBe("map node: size_m: NaN is not a positive size");
    expect(await edit((_, v) => v.setUint32(20, 5, true))).toBe("map node: part_count: 5 is not 0-4");
    expect(await edit((_, v) => v.setFloat64(32, Infinity, true))).toBe("map node: origin_z: Infinity is not finite");
    expect(await edit((p) => (p[5] = 1))).toBe("map node: part_count: 4 on a removed node (must be 0)");
    expect(await error(mapNodePayload({ ix: 2, iy: 3, trailing: 3 }))).toBe("map node: 3 trailing bytes after the last part");
    expect(await edit((p) => (p[5] = 2))).toBe("map node: flags: 0x02 has unknown bits");
    expect(await error(mapNodePayload({ partCount: 1 }))).toBe("map node: part 0: header at byte 40 runs past the end (40 bytes)");
  });

  it("names the part and field of a malformed part", async () => {
    const one = (p: PartSpec) => error(mapNodePayload({ parts: [p] }));
    const pts = pointsRaw([1, 2, 3], [4, 5, 6]);
    expect(await one({ kind: 5, compression: 0, raw: pts })).toBe(
      "map node: part 0: kind: 5 is not 1-4");
    expect(await one({ kind: 1, compression: 3, raw: pts })).toBe(
      "map node: points part: compression: 3 is not 0-2");
    expect(await one({ kind: 2, compression: 0, raw: FAKE_JPEG })).toBe("map node: texture part: compression: 0 is not allowed (the texture must be 2, jpeg)");
    expect(await one({ kind: 1, compression: 2, raw: pts })).toBe("map node: points part: compression: 2 is not allowed (jpeg is for the texture only)");
    expect(await one({ kind: 1, compression: 0, raw: pts, reserved: 1 })).toBe("map node: points part: reserved: 1 is not 0");
    expect(await one({ kind: 1, compression: 1, raw: pts, rawSize: 65 << 20 })).toBe(
      "map node: points part: raw_size: 68157440 exceeds the limit of 67108864");
    expect(await one({ kind: 1, compression: 0, raw: pts, rawSize: 20 })).toBe(
      "map node: points part: stored_size 19 differs from raw_size 20 without zlib");
    expect(await one({ kind: 1, compression: 0, raw: pointsRaw([1, 2, 3, 4], [1, 2, 3]) })).toBe(
      "map node: points part: count 1 needs 19 bytes, raw_size is 23");
    expect(await one({ kind: 1, compression: 0, raw: pointsRaw([1, NaN, 3], [1, 2, 3]) })).toBe(
      "map node: points[1]: NaN is not finite");
    expect(await one({ kind: 2, compression: 2, raw: Uint8Array.from([1, 2, 3]) })).toBe(
      "map node: texture part: does not start with a JPEG SOI marker");
    expect(await one({ kind: 3, compression: 0, raw: Uint8Array.from([1, 0]) })).toBe(
      "map node: vertices part: raw_size: 2 lacks its count");
    // zlib: raw_size checked against what the stream inflates to; a corrupt stream is named.
    expect(await one({ kind: 1, compression: 1, raw: pts, rawSize: 18 })).toBe(
      `map node: points part: zlib stream of ${zlib(pts).length} bytes does not inflate to raw_size 18 (it inflates to more)`);
    expect(await one({ kind: 1, compression: 1, raw: pts, rawSize: 30 })).toBe(
      `map node: points part: zlib stream of ${zlib(pts).length} bytes does not inflate to raw_size 30 (19 bytes out)`);
    const broken = zlib(pts);
    broken[5] ^= 0xff;
    broken[6] ^= 0xff;
    expect(await one({ kind: 1, compression: 1, raw: pts, stored: broken })).toMatch(new RegExp(`^map node: points part: zlib stream of ${zlib(pts).length} bytes does not inflate to raw_size 19 \\(`));
    // A stored size past the end.
    const p = mapNodePayload({ parts: [part(1, pts)] });
    expect(await error(p.subarray(0, p.length - 1))).toBe("map node: points part: stored_size: 19 bytes but 18 left");
  });

  it("checks the mesh: indices below the vertex count, each kind once", async () => {
    expect((await decodeMapNode(mapNodePayload({ parts: tri() }))).mesh!.indices).toEqual(new Uint32Array([0, 1, 2]));
    expect(await error(mapNodePayload({ parts: [tri()[0]!, part(4, indicesRaw([0, 1, 3]))] }))).toBe(
      "map node: indices[2]: 3 is not below the vertex count 3");
    expect(await error(mapNodePayload({ parts: [tri()[0]!, part(4, indicesRaw([0, 1, 2, 2]))] }))).toBe(
      "map node: indices part: count 1 needs 16 bytes, raw_size is 20");
    // As the C++ decoder: indices alone index no vertex; vertices alone are a mesh without triangles.
    expect(await error(mapNodePayload({ parts: [tri()[1]!] }))).toBe("map node: indices[0]: 0 is not below the vertex count 0");
    const alone = await decodeMapNode(mapNodePayload({ parts: [tri()[0]!] }));
    expect([alone.mesh!.positions.length, alone.mesh!.indices.length]).toEqual([9, 0]);
    expect(await error(mapNodePayload({ parts: [...tri(), tri()[0]!] }))).toBe("map node: part 2: kind 3 (vertices) is listed twice");
    expect(await error(mapNodePayload({ parts: [part(3, verticesRaw([0, 0, 0, 0, Infinity])), tri()[1]!] }))).toBe(
      "map node: vertices[4]: Infinity is not finite");
  });

  it("reads the framing without inflating (parseMapNode)", () => {
    const v = parseMapNode(flatNode(1, 2, 3, { zlibbed: true }));
    expect(v.parts.map((p) => [p.kind, p.compression])).toEqual([["points", 1], ["texture", 2], ["vertices", 1], ["indices", 1]]);
  });
});

describe("TMFR robot states", () => {
  it("decodes every robot", () => {
    const p = robotsPayload([
      { robot: 1, tS: 12.5, x: 10, y: -20, z: 1.25, yawRad: 0.5 },
      { robot: 7, tS: 12.5, x: -3, y: 4, z: 0, yawRad: -3 },
    ]);
    expect(fleetPayloadKind(p)).toBe("robots");
    expect(parseFleetRobots(p).robots).toEqual([
      { robot: 1, tS: 12.5, x: 10, y: -20, z: 1.25, yawRad: 0.5 },
      { robot: 7, tS: 12.5, x: -3, y: 4, z: 0, yawRad: -3 },
    ]);
    expect(parseFleetRobots(robotsPayload([])).robots).toEqual([]);
  });

  it("names the field and value of malformed states", () => {
    const r = { robot: 3, tS: 1, x: 0, y: 0 };
    expect(robotsError(robotsPayload([r]).subarray(0, 11))).toBe("fleet robots: 11 bytes is shorter than its 12-byte header");
    expect(robotsError(robotsPayload([r], { version: 2 }))).toBe("fleet robots: version: 2 is not 1");
    expect(robotsError(robotsPayload([r], { count: 2 }))).toBe("fleet robots: robot_count: 2 robots need 108 bytes, the payload has 60");
    expect(robotsError(robotsPayload([], { count: 5000 }))).toBe("fleet robots: robot_count: 5000 exceeds 4096");
    expect(robotsError(robotsPayload([{ ...r, yawRad: NaN }]))).toBe("fleet robots: robots[0].yaw_rad: NaN is not finite");
    expect(robotsError(robotsPayload([{ ...r, reserved: 1 }]))).toBe("fleet robots: robots[0]: reserved is not 0");
    const bad = robotsPayload([r]);
    bad[1] = 0x4e;
    expect(robotsError(bad)).toBe('fleet robots: magic: 0x52464E54 is not 0x52464D54 ("TMFR")');
  });
});

describe("the decoders refuse damaged payloads with their own errors", () => {
  // A seeded generator (xorshift32), so that a failure repeats.
  let seed = 0x2545f491;
  const rand = (n: number) => {
    seed ^= seed << 13;
    seed ^= seed >>> 17;
    seed ^= seed << 5;
    return (seed >>> 0) % n;
  };
  const damage = (good: Uint8Array): Uint8Array => {
    const p = good.slice(0, rand(4) === 0 ? rand(good.length + 1) : good.length);
    for (let k = 1 + rand(3); k > 0 && p.length > 0; --k) p[rand(p.length)] = rand(256);
    return p;
  };

  it("TMND: truncations and flipped bytes decode or throw MapNodeError, never another error", async () => {
    const goods = [flatNode(1, -1, 3), flatNode(2, 2, 1, { zlibbed: true }), removedNode(0, 0, 1)];
    let refused = 0, decoded = 0;
    for (let i = 0; i < 600; ++i) {
      try {
        await decodeMapNode(damage(goods[i % goods.length]!));
        decoded++;
      } catch (err) {
        expect(err).toBeInstanceOf(MapNodeError);
        refused++;
      }
    }
    expect(refused).toBeGreaterThan(300);
    expect(refused + decoded).toBe(600);
  });

  it("TMFR: the same", () => {
    const good = robotsPayload([{ robot: 1, tS: 1, x: 2, y: 3 }, { robot: 2, tS: 1, x: 4, y: 5 }]);
    for (let i = 0; i < 600; ++i) {
      try {
        parseFleetRobots(damage(good));
      } catch (err) {
        expect(err).toBeInstanceOf(MapNodeError);
      }
    }
  });
});

// The C++ encoder's vectors (tests/vectors/map_node*): a wire message or a bare payload, with an optional JSON
// document beside it. Skipped until they exist.
const vectorFiles = existsSync(VECTOR_DIR)
  ? readdirSync(VECTOR_DIR).filter((f) => /^(corrupt_)?map_node.*\.(bin|tmmsg)$/.test(f)).sort()
  : [];

describe.skipIf(vectorFiles.length === 0)("TMND map nodes: the C++ encoder's vectors", () => {
  for (const file of vectorFiles) {
    it(file, async () => {
      const b = readFileSync(join(VECTOR_DIR, file));
      const bytes = new Uint8Array(b.buffer, b.byteOffset, b.byteLength).slice();
      const payload = fleetPayloadKind(bytes) === "node" ? bytes : parseMessage(bytes).payload;
      const docFile = join(VECTOR_DIR, file.replace(/\.(bin|tmmsg)$/, ".json"));
      // eslint-disable-next-line @typescript-eslint/no-explicit-any
      const doc: Record<string, any> = existsSync(docFile) ? JSON.parse(readFileSync(docFile, "utf8")) : {};
      if (file.startsWith("corrupt_") || doc.corrupt === true) {
        await expect(decodeMapNode(payload)).rejects.toThrow(doc.error ?? /map node/);
        return;
      }
      const n = await decodeMapNode(payload);
      const want = (doc.map_node ?? doc) as Record<string, unknown>;
      if (want.ix !== undefined) expect(n.ix).toBe(want.ix);
      if (want.iy !== undefined) expect(n.iy).toBe(want.iy);
      if (want.node_version !== undefined) expect(String(n.version)).toBe(String(want.node_version));
      if (want.removed !== undefined) expect(n.removed).toBe(want.removed);
      if (want.num_points !== undefined) expect((n.points?.positions.length ?? 0) / 3).toBe(want.num_points);
      if (want.num_vertices !== undefined) expect((n.mesh?.positions.length ?? 0) / 3).toBe(want.num_vertices);
      if (want.num_triangles !== undefined) expect((n.mesh?.indices.length ?? 0) / 3).toBe(want.num_triangles);
      if (want.jpeg_bytes !== undefined) expect(n.jpeg?.length ?? 0).toBe(want.jpeg_bytes);
    });
  }
});
