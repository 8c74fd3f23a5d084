import { describe, expect, it } from "vitest";
import { computeVertexNormals, decodeFramePayload, decodeMeshFrame, jpegSize } from "../src/protocol/frame";
import { lzfDecompress } from "../src/protocol/lzf";
import { parseStreamInfo } from "../src/protocol/messages";
import { crc32c, parseMessage } from "../src/protocol/wire";
import type { StreamInfo } from "../src/protocol/types";
import { array, maxAbsDiff, restamp, vector, vectorsOf } from "./vectors";

function infoFor(doc: Record<string, unknown>): StreamInfo | undefined {
  if (typeof doc.stream_info !== "string") return undefined;
  const { bytes } = vector(doc.stream_info.replace(/\.tmmsg$/, ""));
  const { header, payload } = parseMessage(bytes);
  return parseStreamInfo(payload, header.senderId);
}

describe("mesh frames: the TS decoder equals the C++ decoder", () => {
  const good = vectorsOf("mesh_frame").filter((e) => e.name !== "mesh_meshopt_zstd");
  it("covers every backend and appearance", () => {
    const kinds = good.map((e) => {
      const f = vector(e.name).doc.frame;
      return `${f.backend}/${f.appearance}/${f.uvs_sent ? "uvs" : f.receiver_uvs ? "receiver" : "-"}`;
    });
    expect(new Set(kinds)).toEqual(
      new Set(["meshopt/vertex/-", "meshopt/views/uvs", "meshopt/views/receiver", "draco/vertex/-", "raw+lzf/vertex/-", "raw+zlib/vertex/-"]),
    );
  });
  for (const e of good) {
    it(e.name, async () => {
      const { bytes, doc } = vector(e.name);
      const f = doc.frame;
      const info = infoFor(doc);
      const out = await decodeMeshFrame(bytes, info, { allowDraco: doc.allow_draco === true });
      expect(out.positions.length).toBe(3 * f.num_vertices);
      expect(out.indices.length).toBe(3 * f.num_triangles);
      expect(out.bytes).toBe(bytes.length);
      expect(out.senderId).toBe(doc.header.sender_id);
      expect(out.streamId).toBe(doc.header.stream_id);
      expect(String(out.sequence)).toBe(doc.header.sequence);
      expect(out.captureTimeNs.toString()).toBe(doc.header.capture_time_ns);
      // Positions: the same float math as the C++ dequantization (meshopt, raw) gives the same bits;
      // draco's own dequantization within 1e-6 m.
      const positions = array(doc, "positions")!;
      if (f.backend === "draco") expect(maxAbsDiff(out.positions, positions)).toBeLessThanOrEqual(1e-6);
      else expect(out.positions).toEqual(positions);
      expect(out.indices).toEqual(array(doc, "indices"));
      expect(maxAbsDiff(out.normals, array(doc, "normals")!)).toBeLessThanOrEqual(1e-4);
      expect(out.colors).toEqual(array(doc, "colors"));
      expect(out.sourceCamera).toEqual(array(doc, "source_camera"));
      const uvs = array(doc, "uvs");
      if (uvs === null) {
        expect(out.uvs).toBeNull();
      } else {
        expect(maxAbsDiff(out.uvs!, uvs)).toBeLessThanOrEqual(f.receiver_uvs ? 1e-4 : 1e-6);
      }
      if (f.appearance === "views") {
        const t = f.texture;
        expect(out.texture!.width).toBe(t.width);
        expect(out.texture!.height).toBe(t.height);
        expect(out.texture!.regions.length).toBe(t.regions.length);
        out.texture!.regions.forEach((r, i) => {
          const want = t.regions[i];
          expect({ camera: r.camera, x: r.x, y: r.y, width: r.width, height: r.height }).toEqual({
            camera: want.camera,
            x: want.x,
            y: want.y,
            width: want.width,
            height: want.height,
          });
          expect(r.jpeg).toEqual(array(doc, `region${i}`));
          expect(crc32c(r.jpeg)).toBe(want.jpeg_crc32c);
          expect(jpegSize(r.jpeg)).toEqual({ width: r.width, height: r.height });
        });
      } else {
        expect(out.texture).toBeNull();
      }
      expect(out.image).toBeNull();
    });
  }
  it("receiver UVs really are recomputed (the frame has none of its own)", async () => {
    const { bytes, doc } = vector("mesh_meshopt_views_receiver_uvs");
    const f = await decodeFramePayload(parseMessage(bytes).payload);
    expect(f.uvs).toBeNull();
    expect(f.uvsSent).toBe(false);
    await expect(decodeMeshFrame(bytes, undefined)).rejects.toThrowError(/receiver UVs: .* has no rig/);
    // The sender's own UVs (the same mesh and cameras) agree with the recomputed ones.
    const sent = vector("mesh_meshopt_views_uvs");
    const a = await decodeMeshFrame(bytes, infoFor(doc));
    const b = await decodeMeshFrame(sent.bytes, undefined);
    expect(a.positions).toEqual(b.positions);
    // Within one step of the sent UVs' 12-bit grid (their rounding plus the positions' own).
    expect(maxAbsDiff(a.uvs!, b.uvs!)).toBeLessThanOrEqual(1 / 4095);
  });
});

describe("refusals", () => {
  for (const e of vectorsOf("mesh_frame", true)) {
    it(`${e.name}: the C++'s error`, async () => {
      const { bytes, doc } = vector(e.name);
      await expect(decodeMeshFrame(bytes, undefined)).rejects.toThrowError(doc.error);
    });
  }
  it("zstd bodies: a clear refusal (no zstd decoder here)", async () => {
    const { bytes } = vector("mesh_meshopt_zstd");
    await expect(decodeMeshFrame(bytes, undefined)).rejects.toThrowError("zstd body is not supported by this viewer");
  });
  it("draco only when allowed or announced", async () => {
    const { bytes } = vector("mesh_draco");
    await expect(decodeMeshFrame(bytes, undefined)).rejects.toThrowError(
      "geometry backend: draco is not decoded here (not hardened against untrusted input)",
    );
    const announced = { senderId: 7, streamId: 1, kind: "mesh", geometry: "draco", tier: 0, T_room_rig: new Float64Array(16) } as StreamInfo;
    const out = await decodeMeshFrame(bytes, announced);
    expect(out.indices.length).toBeGreaterThan(0);
  });
  it("a changed origin changes the positions (the comparison can fail)", async () => {
    const { bytes, doc } = vector("mesh_meshopt_vertex");
    const b = bytes.slice();
    // Geometry header origin x: message header 40 + frame header 16 + 16.
    const v = new DataView(b.buffer);
    v.setFloat32(40 + 16 + 16, v.getFloat32(40 + 16 + 16, true) + 0.001, true);
    const out = await decodeMeshFrame(restamp(b, crc32c), undefined);
    expect(maxAbsDiff(out.positions, array(doc, "positions")!)).toBeGreaterThan(5e-4);
  });
  it("every truncation of every backend is an error, never a crash or a wrong mesh", async () => {
    for (const name of ["mesh_meshopt_vertex", "mesh_raw_lzf", "mesh_raw_zlib", "mesh_meshopt_views_uvs"]) {
      const { bytes } = vector(name);
      const payload = parseMessage(bytes).payload;
      for (const cut of [1, 2, 5, 17, 100, 1000]) {
        if (cut >= payload.length) continue;
        await expect(decodeFramePayload(payload.subarray(0, payload.length - cut)), `${name} - ${cut}`).rejects.toThrowError(/^frame |^geometry /);
      }
    }
  });
  it("a corrupt index in a meshopt stream is caught", async () => {
    const { bytes } = vector("mesh_meshopt_vertex");
    const b = bytes.slice();
    // Flip bytes late in the payload (inside the index stream): decoding must throw, or give indices
    // that all stay below num_vertices.
    for (let k = 1; k <= 40; ++k) {
      const c = b.slice();
      c[c.length - k] ^= 0x5a;
      const p = parseMessage(restamp(c, crc32c)).payload;
      try {
        const f = await decodeFramePayload(p);
        expect(Math.max(...f.indices)).toBeLessThan(f.positions.length / 3);
      } catch (e) {
        expect((e as Error).message).toMatch(/^geometry /);
      }
    }
  });
});

describe("pieces", () => {
  it("normals are unit, area-weighted, zero when unused", () => {
    const p = new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 5, 5]);
    const n = computeVertexNormals(p, new Uint32Array([0, 1, 2]));
    expect(Array.from(n)).toEqual([0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 0]);
  });
  it("lzf: literals and back references, and bounds", () => {
    // "abcabcabc": literal run of 3, then a reference of length 6 at distance 3.
    const packed = new Uint8Array([2, 97, 98, 99, (4 << 5) | 0, 2]);
    expect(new TextDecoder().decode(lzfDecompress(packed, 9))).toBe("abcabcabc");
    expect(() => lzfDecompress(packed, 8)).toThrowError(/overflows the output/);
    expect(() => lzfDecompress(new Uint8Array([(1 << 5) | 0, 9]), 3)).toThrowError(/before the start/);
    expect(() => lzfDecompress(new Uint8Array([5, 1, 2]), 6)).toThrowError(/truncated/);
  });
});
