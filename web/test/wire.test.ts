import { describe, expect, it } from "vitest";
import {
  buildMessage,
  crc32c,
  FLAG_KEYFRAME,
  HEADER_SIZE,
  MessageType,
  parseHeader,
  parseMessage,
  splitMessages,
  WireError,
} from "../src/protocol/wire";
import { doc, manifest, readBytes, vector } from "./vectors";

describe("crc32c", () => {
  it("gives the RFC 3720 (B.4) check values", () => {
    expect(crc32c(new Uint8Array(32))).toBe(0x8a9136aa);
    expect(crc32c(new Uint8Array(32).fill(0xff))).toBe(0x62a8ab43);
    expect(crc32c(Uint8Array.from({ length: 32 }, (_, i) => i))).toBe(0x46dd794e);
    expect(crc32c(Uint8Array.from({ length: 32 }, (_, i) => 31 - i))).toBe(0x113fdb5c);
    expect(crc32c(new TextEncoder().encode("123456789"))).toBe(0xe3069283);
  });
  it("chains: crc(a + b) = crc(b, crc(a))", () => {
    const a = new TextEncoder().encode("tele");
    const b = new TextEncoder().encode("mesh");
    expect(crc32c(b, crc32c(a))).toBe(crc32c(new TextEncoder().encode("telemesh")));
  });
});

describe("wire messages from the C++ writer", () => {
  const good = manifest.vectors.filter((v) => !v.corrupt && v.kind !== "recording");
  it("has vectors", () => expect(good.length).toBeGreaterThanOrEqual(15));
  for (const e of good) {
    it(`${e.name}: header as the C++ parsed it`, () => {
      const { bytes, doc: d } = vector(e.name);
      const { header, payload } = parseMessage(bytes);
      const h = d.header;
      expect(header.type).toBe(h.type);
      expect(header.flags).toBe(h.flags);
      expect(header.streamId).toBe(h.stream_id);
      expect(header.senderId).toBe(h.sender_id);
      expect(header.sequence.toString()).toBe(h.sequence);
      expect(header.captureTimeNs.toString()).toBe(h.capture_time_ns);
      expect(header.payloadSize).toBe(h.payload_size);
      expect(header.crc32c).toBe(h.crc32c);
      expect(payload.length).toBe(bytes.length - HEADER_SIZE);
    });
    it(`${e.name}: rebuilt by buildMessage byte for byte`, () => {
      const { bytes } = vector(e.name);
      const { header, payload } = parseMessage(bytes);
      const again = buildMessage(header.type, payload, {
        streamId: header.streamId,
        senderId: header.senderId,
        sequence: header.sequence,
        captureTimeNs: header.captureTimeNs,
        flags: header.flags,
      });
      expect(again).toEqual(bytes);
    });
  }
  it("refuses the C++'s wire-level corrupt vectors with the C++'s message", () => {
    for (const name of ["corrupt_bad_crc", "corrupt_truncated", "corrupt_bad_magic"]) {
      const { bytes, doc: d } = vector(name);
      expect(() => parseMessage(bytes), name).toThrowError(d.error);
      expect(d.error).toContain(d.expect);
    }
  });
  it("names the field in WireError", () => {
    const { bytes } = vector("corrupt_bad_crc");
    try {
      parseMessage(bytes);
      expect.unreachable();
    } catch (e) {
      expect(e).toBeInstanceOf(WireError);
      expect((e as WireError).field).toBe("crc32c");
    }
  });
  it("catches one changed byte anywhere in a message", () => {
    const { bytes } = vector("stream_info_rig");
    for (const at of [0, 4, 5, 12, 20, 37, 40, bytes.length - 1]) {
      const b = bytes.slice();
      b[at] ^= 0x10;
      expect(() => parseMessage(b), `byte ${at}`).toThrowError(/wire message: /);
    }
  });
});

describe("header checks in the documented order", () => {
  const payload = new TextEncoder().encode('{"reason":"x"}');
  const good = buildMessage(MessageType.bye, payload, { senderId: 3 });
  it("header length", () => expect(() => parseMessage(good.subarray(0, 39))).toThrowError("wire message: header: 39 bytes, a header has 40"));
  it("version", () => {
    const b = good.slice();
    b[4] = 2;
    expect(() => parseMessage(b)).toThrowError("wire message: version: 2 (this build reads version 1)");
  });
  it("type", () => {
    const b = good.slice();
    b[5] = 11;
    expect(() => parseMessage(b)).toThrowError("wire message: type: 11 is not a message type");
  });
  it("flags", () => {
    const b = good.slice();
    b[6] = 4;
    expect(() => parseMessage(b)).toThrowError("wire message: flags: 0x0004 has unknown bits");
  });
  it("payload size limit from the header alone", () => {
    const b = good.slice(0, HEADER_SIZE);
    new DataView(b.buffer).setUint32(32, 70000, true);
    expect(() => parseHeader(b)).toThrowError("wire message: payload_size: 70000 bytes exceeds the limit of 65536 for a bye message");
    const mesh = buildMessage(MessageType.meshFrame, new Uint8Array(4), { flags: FLAG_KEYFRAME });
    new DataView(mesh.buffer).setUint32(32, 70000, true);
    expect(parseHeader(mesh).payloadSize).toBe(70000); // binary types allow 16 MiB
  });
  it("round-trips 64-bit sequence and negative capture times", () => {
    const m = buildMessage(MessageType.audio, new Uint8Array([1, 2, 3]), { sequence: (1n << 63n) + 5n, captureTimeNs: -42n, streamId: 0xffffffff });
    const { header, payload } = parseMessage(m);
    expect(header.sequence).toBe((1n << 63n) + 5n);
    expect(header.captureTimeNs).toBe(-42n);
    expect(header.streamId).toBe(0xffffffff);
    expect(Array.from(payload)).toEqual([1, 2, 3]);
  });
});

describe("recordings", () => {
  it("splits the C++ .tmrec into the messages the C++ StreamParser found", () => {
    const d = doc("recording");
    const bytes = readBytes(d.file);
    const parts = splitMessages(bytes);
    expect(parts.length).toBe(d.messages.length);
    expect(parts.length).toBe(6);
    let offset = 0;
    parts.forEach((p, i) => {
      const want = d.messages[i];
      expect(offset).toBe(want.offset);
      expect(p.length).toBe(want.size);
      const { header } = parseMessage(p);
      expect(header.type).toBe(want.header.type);
      expect(header.sequence.toString()).toBe(want.header.sequence);
      expect(header.crc32c).toBe(want.header.crc32c);
      offset += p.length;
    });
    expect(parts.map((p) => parseMessage(p).header.type)).toEqual([3, 4, 5, 4, 5, 4]);
  });
  it("names the byte offset of a truncated or corrupt message", () => {
    const d = doc("recording");
    const bytes = readBytes(d.file);
    const last = d.messages[5].offset;
    expect(() => splitMessages(bytes.subarray(0, bytes.length - 3))).toThrowError(`recording: message at byte ${last}: `);
    expect(() => splitMessages(bytes.subarray(0, last + 10))).toThrowError(`recording: message at byte ${last}: truncated header`);
    const b = bytes.slice();
    b[d.messages[2].offset + 50] ^= 1;
    try {
      splitMessages(b);
      expect.unreachable();
    } catch (e) {
      expect((e as WireError).offset).toBe(d.messages[2].offset);
      expect((e as Error).message).toContain("crc32c");
    }
  });
});
