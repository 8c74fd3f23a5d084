import { describe, expect, it } from "vitest";
import { decodeMapUpdate, parseMapUpdate, parseScanState, type DecodedBlock } from "../src/protocol/map_update";
import { crc32c, FLAG_KEYFRAME, FLAG_SNAPSHOT, parseMessage } from "../src/protocol/wire";
import { MapLayer } from "../src/view/map_layer";
import { array, maxAbsDiff, restamp, vector, vectorsOf } from "./vectors";

describe("map updates: the TS decoder equals the C++ decoder", () => {
  const good = vectorsOf("map_update");
  it("covers a delta and a snapshot start", () => {
    expect(good.map((e) => e.name).sort()).toEqual(["map_update_delta", "map_update_snapshot"]);
  });
  for (const e of good) {
    it(e.name, async () => {
      const { bytes, doc } = vector(e.name);
      const { header, payload } = parseMessage(bytes);
      expect(header.flags).toBe(doc.header.flags);
      const u = await decodeMapUpdate(payload);
      const m = doc.map_update;
      expect(u.voxelM).toBe(m.voxel_m);
      expect(u.blockVoxels).toBe(m.block_voxels);
      expect(String(u.storeVersion)).toBe(m.store_version);
      expect(u.blocks.length).toBe(m.blocks.length);
      u.blocks.forEach((b, i) => {
        const want = m.blocks[i];
        expect(b.key).toEqual(want.key);
        expect(b.op).toBe(want.op);
        expect(String(b.version)).toBe(want.version);
        if (b.op === "removed") {
          expect(b.positions).toBeNull();
          return;
        }
        expect(b.positions!.length).toBe(3 * want.num_vertices);
        expect(b.indices!.length).toBe(3 * want.num_triangles);
        // The same dequantization arithmetic as the C++: bit-identical positions.
        expect(b.positions).toEqual(array(doc, `block${i}_positions`));
        expect(b.indices).toEqual(array(doc, `block${i}_indices`));
        expect(b.colors).toEqual(array(doc, `block${i}_colors`));
        expect(maxAbsDiff(b.normals!, array(doc, `block${i}_normals`)!)).toBeLessThanOrEqual(1e-4);
      });
    });
  }
  it("refuses the corrupt vector with the C++ error", async () => {
    const [c] = vectorsOf("map_update", true);
    const { bytes, doc } = vector(c!.name);
    const { payload } = parseMessage(bytes);
    await expect(decodeMapUpdate(payload)).rejects.toThrow(doc.error);
  });
  it("names the field of a malformed update", () => {
    const { bytes } = vector("map_update_delta");
    const payload = parseMessage(bytes).payload.slice();
    const bad = (edit: (p: Uint8Array) => void): string => {
      const p = payload.slice();
      edit(p);
      try {
        parseMapUpdate(p);
        return "";
      } catch (err) {
        return (err as Error).message;
      }
    };
    expect(bad((p) => (p[4] = 3))).toBe("map update: version: 3 is not 1");
    expect(bad((p) => new DataView(p.buffer).setUint32(12, 1_000_000, true))).toBe(
      `map update: block_count: 1000000 blocks need at least 28000000 bytes, ${payload.length - 24} left`,
    );
    expect(bad((p) => (p[24 + 12] = 9))).toBe("map update: block 0 (0, 0, 0): op: 9 is not 1 (added), 2 (changed) or 3 (removed)");
    expect(parseMapUpdate(payload).entries.length).toBe(3);
    // Restamped so the wire checksum holds and the change reaches the decoder.
    const m = bytes.slice();
    m[40 + 5] = 1;
    expect(() => parseMapUpdate(parseMessage(restamp(m, crc32c)).payload)).toThrow("map update: reserved byte 5 is 1, not 0");
  });
});

describe("scan state: the TS parser equals the C++ parser", () => {
  it("scan_state", () => {
    const { bytes, doc } = vector("scan_state");
    const s = parseScanState(parseMessage(bytes).payload);
    const w = doc.scan_state;
    expect(String(s.frameIndex)).toBe(w.frame_index);
    expect(s.tracking).toBe(w.tracking);
    expect(s.paused).toBe(w.paused);
    expect(s.fused).toBe(w.fused);
    expect([...s.T_world_cam]).toEqual(w.T_world_cam);
    expect([s.fx, s.fy, s.cx, s.cy, s.width, s.height]).toEqual([w.fx, w.fy, w.cx, w.cy, w.width, w.height]);
    expect([s.framesFused, s.framesLost]).toEqual([w.frames_fused, w.frames_lost]);
    expect(s.trajectory).toEqual(array(doc, "trajectory"));
    expect(s.trajectory.length / 3).toBe(w.trajectory_points);
    expect(s.jpeg!.length).toBe(w.jpeg_bytes);
    expect(crc32c(s.jpeg!)).toBe(w.jpeg_crc32c);
  });
});

function block(id: string, op: DecodedBlock["op"], version: number, triangles = 2): DecodedBlock {
  const key = id.split(",").map(Number) as [number, number, number];
  if (op === "removed") return { id, key, op, version, positions: null, indices: null, normals: null, colors: null };
  const positions = new Float32Array(3 * (triangles + 2));
  for (let i = 0; i < positions.length; ++i) positions[i] = key[i % 3]! * 0.16 + (i % 5) * 0.01;
  const indices = new Uint32Array(3 * triangles);
  for (let t = 0; t < triangles; ++t) indices.set([t, t + 1, t + 2], 3 * t);
  return { id, key, op, version, positions, indices, normals: new Float32Array(positions.length), colors: null };
}

describe("MapLayer applies block deltas", () => {
  it("adds, replaces and removes blocks by key; a snapshot start replaces the map", () => {
    const map = new MapLayer();
    let r = map.applyBlocks([block("0,0,0", "added", 1), block("1,0,0", "added", 1, 4)], false);
    expect(r).toEqual({ added: 2, replaced: 0, removed: 0, missing: 0 });
    expect(map.size).toBe(2);
    expect(map.triangles).toBe(6);
    const first = map.get("0,0,0");
    r = map.applyBlocks([block("0,0,0", "changed", 2, 3), block("1,0,0", "removed", 2), block("5,5,5", "removed", 2)], false);
    expect(r).toEqual({ added: 0, replaced: 1, removed: 1, missing: 1 });
    expect(map.size).toBe(1);
    expect(map.version("0,0,0")).toBe(2);
    expect(map.get("0,0,0")).not.toBe(first);
    expect(map.triangles).toBe(3);
    expect(map.group.children.length).toBe(1);
    // A snapshot start: what the layer held goes, the snapshot's blocks stay.
    r = map.applyBlocks([block("2,0,0", "added", 7), block("3,0,0", "added", 7)], true);
    expect(r.added).toBe(2);
    expect(map.size).toBe(2);
    expect(map.get("0,0,0")).toBeUndefined();
    expect(map.version("3,0,0")).toBe(7);
    expect(map.triangles).toBe(4);
    expect(map.bounds()).not.toBeNull();
    map.clear();
    expect(map.size).toBe(0);
    expect(map.triangles).toBe(0);
    expect(map.bounds()).toBeNull();
  });

  it("ends with the snapshot's blocks after the C++ vectors (delta, then a snapshot start)", async () => {
    const map = new MapLayer();
    for (const name of ["map_update_delta", "map_update_snapshot"]) {
      const { header, payload } = parseMessage(vector(name).bytes);
      const u = await decodeMapUpdate(payload);
      const start = (header.flags & FLAG_SNAPSHOT) !== 0 && (header.flags & FLAG_KEYFRAME) !== 0;
      map.applyBlocks(u.blocks, start);
    }
    const snap = vector("map_update_snapshot").doc.map_update;
    expect(map.size).toBe(snap.blocks.length);
    for (const b of snap.blocks) expect(String(map.version(b.key.join(",")))).toBe(b.version);
    expect(map.triangles).toBe(snap.blocks.reduce((n: number, b: { num_triangles: number }) => n + b.num_triangles, 0));
  });
});
