import { describe, expect, it } from "vitest";
import {
  byeMessage,
  clockSample,
  controlMessage,
  decodeJson,
  encodeJson,
  helloMessage,
  isUdpOffer,
  parseControl,
  parseHello,
  parseStats,
  parseStreamInfo,
  parseWelcome,
  statsClockSample,
  statsMessage,
} from "../src/protocol/messages";
import { parseMessage } from "../src/protocol/wire";
import { manifest, vector } from "./vectors";

const enc = (s: string) => new TextEncoder().encode(s);

// The C++ writes int64 fields as strings in the .json (exact); compare ours the same way.
function normalize(v: unknown): unknown {
  if (typeof v === "bigint") return v.toString();
  if (v instanceof Float64Array) return Array.from(v);
  if (Array.isArray(v)) return v.map(normalize);
  if (v !== null && typeof v === "object") {
    const o: Record<string, unknown> = {};
    for (const [k, x] of Object.entries(v)) o[k] = normalize(x);
    return o;
  }
  return v;
}
const snake = (k: string) => k.replace(/[A-Z]/g, (c) => "_" + c.toLowerCase());

describe("JSON messages from the C++ writer", () => {
  const json = manifest.vectors.filter((v) => v.kind === "json" && !v.corrupt);
  it("has every JSON type", () => {
    const types = new Set(json.map((e) => vector(e.name).doc.header.type));
    expect([...types].sort((a, b) => a - b)).toEqual([1, 2, 3, 6, 7, 9, 10]);
  });
  for (const e of json) {
    it(`${e.name}: decodes to the fields the C++ parsed`, () => {
      const { bytes, doc } = vector(e.name);
      const { header, payload } = parseMessage(bytes);
      const fields = normalize(decodeJson(header.type, payload)) as Record<string, unknown>;
      const want = doc.fields as Record<string, unknown>;
      if (header.type === 3) {
        const info = parseStreamInfo(payload, header.senderId);
        expect(info.senderId).toBe(header.senderId);
        expect(info.streamId).toBe(want.stream_id);
        expect(info.kind).toBe(want.kind);
        expect(info.tier).toBe(want.tier);
        expect(Array.from(info.T_room_rig)).toEqual(want.T_room_rig);
        expect(info.rig !== undefined).toBe(want.has_rig);
        if (info.kind === "mesh") {
          expect(info.geometry).toBe(want.geometry);
          expect(info.appearance).toBe(want.appearance);
          expect(Math.fround(info.voxelM!)).toBe(Math.fround(want.voxel_m as number));
          if (want.has_rig) expect((info.rig as { sensors: unknown[] }).sensors.length).toBe(want.rig_sensors);
        } else {
          expect(info.sampleRate).toBe(want.sample_rate);
          expect(info.channels).toBe(want.channels);
          expect(info.frameMs).toBe(want.frame_ms);
        }
        return;
      }
      const ours: Record<string, unknown> = {};
      for (const [k, v] of Object.entries(fields)) ours[snake(k)] = v;
      expect(ours).toEqual(want);
    });
  }
});

describe("what a viewer sends equals what the C++ writes", () => {
  it("hello (sender_id 0)", () => {
    const { bytes, doc } = vector("hello");
    const f = doc.fields;
    const ours = helloMessage({ room: f.room, token: f.token, name: f.name, clientTimeNs: BigInt(f.client_time_ns), maxKbps: f.max_kbps });
    expect(new TextDecoder().decode(parseMessage(ours).payload)).toBe(doc.payload_text);
    expect(ours).toEqual(bytes);
  });
  it("stats (sender_id 0, floats written as floats)", () => {
    const { bytes, doc } = vector("stats");
    const f = doc.fields;
    const ours = statsMessage({
      clientTimeNs: BigInt(f.client_time_ns),
      relayReceiveNs: BigInt(f.relay_receive_ns),
      relaySendNs: BigInt(f.relay_send_ns),
      echoClientTimeNs: BigInt(f.echo_client_time_ns),
      kbps: f.kbps,
      frameMs: f.frame_ms,
      tier: f.tier,
      dropped: f.dropped,
      queued: f.queued,
      viewers: f.viewers,
      wantedTier: f.wanted_tier,
    });
    expect(ours).toEqual(bytes);
  });
  it("the UDP offer's float zeros too", () => {
    const { bytes, doc } = vector("stats_udp_offer");
    const ours = statsMessage({ clientTimeNs: 0n, queued: doc.fields.queued, tier: doc.fields.tier });
    expect(ours).toEqual(bytes);
  });
  it("control and bye (with the client id)", () => {
    const c = vector("control");
    expect(controlMessage({ action: "tier", tier: c.doc.fields.tier }, c.doc.header.sender_id)).toEqual(c.bytes);
    // "auto" (back to the relay's choice of tier) parses as an action of its own.
    expect(parseControl(enc('{"action":"auto"}')).action).toBe("auto");
    const b = vector("bye");
    expect(byeMessage(b.doc.fields.reason, b.doc.header.sender_id)).toEqual(b.bytes);
  });
});

describe("clock samples", () => {
  it("ignores the relay's UDP offer and takes ordinary stats", () => {
    const offer = parseStats(parseMessage(vector("stats_udp_offer").bytes).payload);
    expect(isUdpOffer(offer)).toBe(true);
    expect(statsClockSample(offer, 123n)).toBeNull();
    const s = parseStats(parseMessage(vector("stats").bytes).payload);
    expect(isUdpOffer(s)).toBe(false);
    const t3 = s.relaySendNs + 30n;
    const sample = statsClockSample(s, t3)!;
    expect(sample).toEqual(clockSample(s.echoClientTimeNs, s.relayReceiveNs, s.relaySendNs, t3));
  });
  it("computes NTP's offset and round trip", () => {
    // Client 1000 ns behind the relay, 100 ns each way, 20 ns in the relay.
    expect(clockSample(0n, 1100n, 1120n, 220n)).toEqual({ offsetNs: 1000n, roundTripNs: 200n });
  });
  it("reads the welcome's int64 clocks exactly (beyond 2^53)", () => {
    const w = parseWelcome(parseMessage(vector("welcome").bytes).payload);
    expect(w.clientTimeNs).toBe(1700000000123456789n);
    expect(w.relaySendNs - w.relayReceiveNs).toBe(50000n);
  });
});

describe("field checks as in codec/messages.cpp", () => {
  const cases: [string, () => unknown, string][] = [
    ["bad room", () => parseHello(enc('{"role":"viewer","room":"../etc"}')), "hello message: room: '../etc' is not 1-64 characters of A-Z a-z 0-9 _ . -"],
    ["missing role", () => parseHello(enc('{"room":"a"}')), "hello message: role: missing"],
    ["bad role", () => parseHello(enc('{"role":"admin","room":"a"}')), "hello message: role: 'admin' is not publisher or viewer"],
    ["not JSON", () => parseWelcome(enc("{client_id: 1}")), "welcome message: payload is not JSON"],
    ["not an object", () => parseWelcome(enc("[1]")), "welcome message: payload is not a JSON object"],
    ["float for an integer", () => parseWelcome(enc('{"client_id":1.5}')), "welcome message: client_id: 1.5 is not an integer"],
    ["negative u32", () => parseWelcome(enc('{"client_id":-1}')), "welcome message: client_id: -1 is out of range"],
    ["u32 overflow", () => parseWelcome(enc('{"client_id":4294967296}')), "welcome message: client_id: 4294967296 is out of range"],
    ["string for a number", () => parseStats(enc('{"kbps":"fast"}')), 'stats message: kbps: "fast" is not a number'],
    ["number out of range", () => parseStats(enc('{"kbps":-1}')), "stats message: kbps: -1 is outside [0, 1000000000]"],
    ["bad action", () => parseControl(enc('{"action":"jump"}')), "control message: action: 'jump' is not tier, auto, keyframe, bitrate, pause or resume"],
    ["long token", () => parseHello(enc(`{"role":"viewer","room":"a","token":"${"x".repeat(257)}"}`)), "hello message: token: 257 characters, at most 256"],
    ["stream info kind", () => parseStreamInfo(enc('{"stream_id":1,"kind":"video"}'), 1), "stream info message: kind: 'video' is not mesh, audio, map or scan"],
    ["pose size", () => parseStreamInfo(enc('{"stream_id":1,"T_room_rig":[1,0,0]}'), 1), "stream info message: T_room_rig: is not an array of 16 numbers"],
    [
      "pose not rigid",
      () => parseStreamInfo(enc('{"stream_id":1,"T_room_rig":[2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]}'), 1),
      "stream info message: T_room_rig: is not a rigid transform (rotation is not orthonormal",
    ],
  ];
  for (const [what, run, message] of cases) it(what, () => expect(run).toThrowError(message));
  it("ignores unknown fields and takes defaults", () => {
    const s = parseStreamInfo(enc('{"stream_id":4,"future":{"x":[1,2]}}'), 9);
    expect(s).toMatchObject({ senderId: 9, streamId: 4, kind: "mesh", tier: 0 });
    expect(Array.from(s.T_room_rig)).toEqual([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
  });
  it("encodeJson writes sorted keys, exact bigints and escapes", () => {
    expect(new TextDecoder().decode(encodeJson({ b: 1, a: 2n ** 62n, c: 'q"\n' }))).toBe('{"a":4611686018427387904,"b":1,"c":"q\\"\\n"}');
  });
});
