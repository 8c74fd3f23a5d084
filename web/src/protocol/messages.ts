// The JSON messages of the wire format (docs/wire-format.md, codec/messages.cpp). Payloads are UTF-8 JSON
// objects; known fields are checked for type and range and an error names the message, field and value
// (`hello message: room: '../etc' is not 1-64 characters of A-Z a-z 0-9 _ . -`); unknown fields are ignored.
// Integers are read exactly (nanosecond clocks exceed 2^53): JSON integer literals parse to bigint here.
import type { StreamInfo } from "./types";
import { buildMessage, MessageType, messageTypeName, type MessageFields } from "./wire";

/** A refused JSON message; `field` is the field's name ("payload" when the JSON itself is bad). */
export class MessageError extends Error {
  readonly field: string;
  constructor(field: string, message: string) {
    super(message);
    this.name = "MessageError";
    this.field = field;
  }
}

// ---------------------------------------------------------------------------------------------------------
// JSON text <-> values. Integer literals become bigint, other numbers number (nlohmann's integer / float).

type Json = null | boolean | number | bigint | string | Json[] | { [key: string]: Json };

class JsonSyntaxError extends Error {}

function parseJsonText(text: string): Json {
  let i = 0;
  const ws = () => {
    while (i < text.length && (text[i] === " " || text[i] === "\t" || text[i] === "\n" || text[i] === "\r")) ++i;
  };
  const bad = (what: string): never => {
    throw new JsonSyntaxError(`${what} at character ${i}`);
  };
  const value = (depth: number): Json => {
    if (depth > 256) bad("nesting too deep");
    ws();
    const c = text[i];
    if (c === "{") {
      ++i;
      const o: { [key: string]: Json } = {};
      ws();
      if (text[i] === "}") {
        ++i;
        return o;
      }
      for (;;) {
        ws();
        if (text[i] !== '"') bad("expected a key");
        const k = str();
        ws();
        if (text[i] !== ":") bad("expected ':'");
        ++i;
        const v = value(depth + 1);
        Object.defineProperty(o, k, { value: v, enumerable: true, writable: true, configurable: true });
        ws();
        if (text[i] === ",") {
          ++i;
          continue;
        }
        if (text[i] === "}") {
          ++i;
          return o;
        }
        bad("expected ',' or '}'");
      }
    }
    if (c === "[") {
      ++i;
      const a: Json[] = [];
      ws();
      if (text[i] === "]") {
        ++i;
        return a;
      }
      for (;;) {
        a.push(value(depth + 1));
        ws();
        if (text[i] === ",") {
          ++i;
          continue;
        }
        if (text[i] === "]") {
          ++i;
          return a;
        }
        bad("expected ',' or ']'");
      }
    }
    if (c === '"') return str();
    if (text.startsWith("true", i)) {
      i += 4;
      return true;
    }
    if (text.startsWith("false", i)) {
      i += 5;
      return false;
    }
    if (text.startsWith("null", i)) {
      i += 4;
      return null;
    }
    const m = /^-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?/.exec(text.slice(i, i + 400));
    if (!m) return bad("unexpected character");
    i += m[0].length;
    if (m[2] === undefined && m[3] === undefined) return BigInt(m[0]);
    return Number(m[0]);
  };
  const str = (): string => {
    ++i; // opening quote
    let s = "";
    for (;;) {
      if (i >= text.length) bad("unterminated string");
      const c = text[i++];
      if (c === '"') return s;
      if (c === "\\") {
        const e = text[i++];
        const map: Record<string, string> = { '"': '"', "\\": "\\", "/": "/", b: "\b", f: "\f", n: "\n", r: "\r", t: "\t" };
        if (e === "u") {
          const h = text.slice(i, i + 4);
          if (!/^[0-9a-fA-F]{4}$/.test(h)) bad("bad \\u escape");
          s += String.fromCharCode(parseInt(h, 16));
          i += 4;
        } else if (e !== undefined && e in map) {
          s += map[e];
        } else {
          bad("bad escape");
        }
      } else if (c < " ") {
        bad("control character in a string");
      } else {
        s += c;
      }
    }
  };
  const v = value(0);
  ws();
  if (i !== text.length) bad("trailing characters");
  return v;
}

/** A number the encoder writes as a float (`1.0`, not `1`), as the C++ writes its double fields. */
export class JsonFloat {
  constructor(readonly value: number) {}
}

function dump(v: unknown): string {
  if (v === null || v === undefined) return "null";
  if (typeof v === "bigint") return v.toString();
  if (v instanceof JsonFloat) {
    if (!Number.isFinite(v.value)) return "null";
    const s = String(v.value);
    return /^-?[0-9]+$/.test(s) ? s + ".0" : s;
  }
  if (typeof v === "number") return Number.isFinite(v) ? String(v) : "null";
  if (typeof v === "string" || typeof v === "boolean") return JSON.stringify(v);
  if (Array.isArray(v)) return "[" + v.map(dump).join(",") + "]";
  if (v instanceof Float64Array || v instanceof Float32Array) return dump(Array.from(v));
  if (typeof v === "object") {
    // Keys in byte order, as nlohmann::json (a std::map) writes them.
    const keys = Object.keys(v as object)
      .filter((k) => (v as Record<string, unknown>)[k] !== undefined)
      .sort((a, b) => (a < b ? -1 : a > b ? 1 : 0));
    return "{" + keys.map((k) => JSON.stringify(k) + ":" + dump((v as Record<string, unknown>)[k])).join(",") + "}";
  }
  throw new TypeError(`cannot write ${typeof v} as JSON`);
}

const encoder = new TextEncoder();
const decoder = new TextDecoder("utf-8", { fatal: true });

/** JSON text (UTF-8) of an object: keys sorted, bigint as integers, JsonFloat as floats. */
export function encodeJson(obj: Record<string, unknown>): Uint8Array {
  return encoder.encode(dump(obj));
}

function utf8Length(s: string): number {
  return encoder.encode(s).length;
}

// ---------------------------------------------------------------------------------------------------------
// Field readers (codec/messages.cpp's Reader): the first problem throws, naming message and field.

const U32_MAX = 0xffffffffn;
const I64_MIN = -(1n << 63n);
const I64_MAX = (1n << 63n) - 1n;

class Reader {
  readonly doc: { [key: string]: Json };
  constructor(
    readonly message: string,
    payload: Uint8Array,
  ) {
    let parsed: Json;
    try {
      parsed = parseJsonText(decoder.decode(payload));
    } catch {
      this.fail("payload", "payload is not JSON");
    }
    if (parsed === null || typeof parsed !== "object" || Array.isArray(parsed)) {
      this.fail("payload", "payload is not a JSON object");
    }
    this.doc = parsed as { [key: string]: Json };
  }
  fail(field: string, what: string): never {
    throw new MessageError(field, `${this.message} message: ${what}`);
  }
  find(field: string, required: boolean): Json | undefined {
    const v = Object.prototype.hasOwnProperty.call(this.doc, field) ? this.doc[field] : undefined;
    if (v === undefined || v === null) {
      if (required) this.fail(field, `${field}: missing`);
      return undefined;
    }
    return v;
  }
  string(field: string, maxLength: number, fallback = "", required = false): string {
    const v = this.find(field, required);
    if (v === undefined) return fallback;
    if (typeof v !== "string") this.fail(field, `${field}: is not a string`);
    const n = utf8Length(v);
    if (n > maxLength) this.fail(field, `${field}: ${n} characters, at most ${maxLength}`);
    return v;
  }
  private integer(field: string, lo: bigint, hi: bigint, required: boolean): bigint | undefined {
    const v = this.find(field, required);
    if (v === undefined) return undefined;
    if (typeof v !== "bigint") this.fail(field, `${field}: ${dump(v)} is not an integer`);
    if (v < lo || v > hi) this.fail(field, `${field}: ${v} is out of range`);
    return v;
  }
  u32(field: string, required = false): number {
    return Number(this.integer(field, 0n, U32_MAX, required) ?? 0n);
  }
  i64(field: string, required = false): bigint {
    return this.integer(field, I64_MIN, I64_MAX, required) ?? 0n;
  }
  number(field: string, lo: number, hi: number): number {
    const v = this.find(field, false);
    if (v === undefined) return 0;
    if (typeof v !== "number" && typeof v !== "bigint") this.fail(field, `${field}: ${dump(v)} is not a number`);
    const d = Number(v);
    if (!Number.isFinite(d) || d < lo || d > hi) this.fail(field, `${field}: ${dump(v)} is outside [${lo}, ${hi}]`);
    return d;
  }
}

// ---------------------------------------------------------------------------------------------------------
// The messages.

export const MAX_NAME_LENGTH = 64;
export const MAX_TOKEN_LENGTH = 256;
export const MAX_TEXT_LENGTH = 1024;

export interface Hello {
  role: "publisher" | "viewer";
  room: string;
  token: string;
  name: string;
  clientTimeNs: bigint;
  maxKbps: number;
}
export interface Welcome {
  clientId: number;
  clientTimeNs: bigint;
  relayReceiveNs: bigint;
  relaySendNs: bigint;
}
export interface Stats {
  clientTimeNs: bigint;
  relayReceiveNs: bigint;
  relaySendNs: bigint;
  echoClientTimeNs: bigint;
  kbps: number;
  frameMs: number;
  tier: number;
  dropped: number;
  queued: number;
  viewers: number;
  wantedTier: number;
}
export interface Control {
  action: "tier" | "auto" | "keyframe" | "bitrate" | "pause" | "resume";
  tier: number;
  maxKbps: number;
}
export interface Bye {
  reason: string;
}
export interface ErrorMessage {
  code: string;
  message: string;
}

/** A room name: 1-64 of [A-Za-z0-9_.-]. */
export function isValidRoomName(room: string): boolean {
  return /^[A-Za-z0-9_.-]{1,64}$/.test(room);
}

export function parseHello(payload: Uint8Array): Hello {
  const r = new Reader("hello", payload);
  const role = r.string("role", 16, "", true);
  if (role !== "publisher" && role !== "viewer") r.fail("role", `role: '${role}' is not publisher or viewer`);
  const room = r.string("room", MAX_NAME_LENGTH, "", true);
  if (!isValidRoomName(room)) r.fail("room", `room: '${room}' is not 1-64 characters of A-Z a-z 0-9 _ . -`);
  return {
    role: role as Hello["role"],
    room,
    token: r.string("token", MAX_TOKEN_LENGTH),
    name: r.string("name", MAX_NAME_LENGTH),
    clientTimeNs: r.i64("client_time_ns"),
    maxKbps: r.u32("max_kbps"),
  };
}

export function parseWelcome(payload: Uint8Array): Welcome {
  const r = new Reader("welcome", payload);
  return {
    clientId: r.u32("client_id", true),
    clientTimeNs: r.i64("client_time_ns"),
    relayReceiveNs: r.i64("relay_receive_ns"),
    relaySendNs: r.i64("relay_send_ns"),
  };
}

export function parseStats(payload: Uint8Array): Stats {
  const r = new Reader("stats", payload);
  return {
    clientTimeNs: r.i64("client_time_ns"),
    relayReceiveNs: r.i64("relay_receive_ns"),
    relaySendNs: r.i64("relay_send_ns"),
    echoClientTimeNs: r.i64("echo_client_time_ns"),
    kbps: r.number("kbps", 0, 1e9),
    frameMs: r.number("frame_ms", 0, 1e7),
    tier: r.u32("tier"),
    dropped: r.u32("dropped"),
    queued: r.u32("queued"),
    viewers: r.u32("viewers"),
    wantedTier: r.u32("wanted_tier"),
  };
}

export function parseControl(payload: Uint8Array): Control {
  const r = new Reader("control", payload);
  const action = r.string("action", MAX_NAME_LENGTH, "", true);
  if (!["tier", "auto", "keyframe", "bitrate", "pause", "resume"].includes(action)) {
    r.fail("action", `action: '${action}' is not tier, auto, keyframe, bitrate, pause or resume`);
  }
  return { action: action as Control["action"], tier: r.u32("tier"), maxKbps: r.u32("max_kbps") };
}

export function parseBye(payload: Uint8Array): Bye {
  const r = new Reader("bye", payload);
  return { reason: r.string("reason", MAX_TEXT_LENGTH) };
}

export function parseErrorMessage(payload: Uint8Array): ErrorMessage {
  const r = new Reader("error", payload);
  return { code: r.string("code", MAX_NAME_LENGTH, "", true), message: r.string("message", MAX_TEXT_LENGTH) };
}

/** Row-major 4x4 identity. */
export function identity4(): Float64Array {
  const m = new Float64Array(16);
  m[0] = m[5] = m[10] = m[15] = 1;
  return m;
}

/**
 * Checks a row-major 4x4 rigid transform as Transform3d::FromMatrixChecked does (rotation orthonormal
 * with det +1 within `tolerance`, last row 0 0 0 1); returns the defect, or null when it is rigid.
 */
export function rigidDefect(m: ArrayLike<number>, tolerance = 1e-4): string | null {
  for (let i = 0; i < 16; ++i) if (!Number.isFinite(m[i])) return "transform matrix has a non-finite entry";
  let orth = 0;
  for (let a = 0; a < 3; ++a) {
    for (let b = 0; b < 3; ++b) {
      let d = 0;
      for (let k = 0; k < 3; ++k) d += m[k * 4 + a] * m[k * 4 + b];
      orth = Math.max(orth, Math.abs(d - (a === b ? 1 : 0)));
    }
  }
  if (orth > tolerance) return `rotation is not orthonormal (|R^T R - I| = ${orth.toPrecision(3)} > ${tolerance})`;
  const det =
    m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) + m[2] * (m[4] * m[9] - m[5] * m[8]);
  if (det < 0) return "rotation has determinant -1 (a reflection, not a rotation)";
  const last = [m[12], m[13], m[14], m[15] - 1];
  if (Math.max(...last.map(Math.abs)) > tolerance) {
    return `last row is (${m[12]} ${m[13]} ${m[14]} ${m[15]}), not (0 0 0 1)`;
  }
  return null;
}

/** Converts parsed JSON to plain JS values (bigint integers to numbers), for the rig. */
function plain(v: Json): unknown {
  if (typeof v === "bigint") return Number(v);
  if (Array.isArray(v)) return v.map(plain);
  if (v !== null && typeof v === "object") {
    const o: Record<string, unknown> = {};
    for (const k of Object.keys(v)) o[k] = plain(v[k]);
    return o;
  }
  return v;
}

/** A StreamInfo message's payload, from sender `senderId`. T_room_rig is the identity when absent. */
export function parseStreamInfo(payload: Uint8Array, senderId: number): StreamInfo {
  const r = new Reader("stream info", payload);
  const streamId = r.u32("stream_id", true);
  const kind = r.string("kind", 16, "mesh");
  if (kind !== "mesh" && kind !== "audio" && kind !== "map" && kind !== "scan") {
    r.fail("kind", `kind: '${kind}' is not mesh, audio, map or scan`);
  }
  const geometry = r.string("geometry", MAX_NAME_LENGTH);
  const appearance = r.string("appearance", MAX_NAME_LENGTH);
  const tier = r.u32("tier");
  const voxelM = r.number("voxel_m", 0, 1);
  const sampleRate = r.u32("sample_rate");
  const channels = r.u32("channels");
  const frameMs = r.u32("frame_ms");
  let T = identity4();
  const pose = r.doc["T_room_rig"];
  if (pose !== undefined) {
    if (!Array.isArray(pose) || pose.length !== 16) r.fail("T_room_rig", "T_room_rig: is not an array of 16 numbers");
    const m = new Float64Array(16);
    for (let i = 0; i < 16; ++i) {
      const v = (pose as Json[])[i];
      const d = typeof v === "number" || typeof v === "bigint" ? Number(v) : NaN;
      if (!Number.isFinite(d)) r.fail("T_room_rig", `T_room_rig[${i}]: ${dump(v)} is not a finite number`);
      m[i] = d;
    }
    const defect = rigidDefect(m);
    if (defect) r.fail("T_room_rig", `T_room_rig: is not a rigid transform (${defect})`);
    T = m;
  }
  const rig = r.doc["rig"];
  if (rig !== undefined && rig !== null && (typeof rig !== "object" || Array.isArray(rig))) {
    r.fail("rig", "rig: is not a JSON object");
  }
  const info: StreamInfo = { senderId, streamId, kind: kind as StreamInfo["kind"], tier, T_room_rig: T };
  if (kind === "mesh") {
    info.geometry = geometry;
    // Like the C++, any name is accepted here; one this viewer does not know is left out.
    if (appearance === "none" || appearance === "vertex" || appearance === "views") info.appearance = appearance;
    info.voxelM = voxelM;
    if (rig !== undefined && rig !== null) info.rig = plain(rig);
  } else if (kind === "map") {
    info.voxelM = voxelM;
  } else if (kind === "audio") {
    info.sampleRate = sampleRate;
    info.channels = channels;
    info.frameMs = frameMs;
  }
  return info;
}

/** Decodes the JSON payload of a message of `type` to its typed fields (throws MessageError). */
export function decodeJson(type: number, payload: Uint8Array): Record<string, unknown> {
  switch (type) {
    case MessageType.hello:
      return { ...parseHello(payload) };
    case MessageType.welcome:
      return { ...parseWelcome(payload) };
    case MessageType.streamInfo:
      return { ...parseStreamInfo(payload, 0) };
    case MessageType.stats:
      return { ...parseStats(payload) };
    case MessageType.control:
      return { ...parseControl(payload) };
    case MessageType.bye:
      return { ...parseBye(payload) };
    case MessageType.error:
      return { ...parseErrorMessage(payload) };
    default:
      throw new MessageError("type", `${messageTypeName(type)} message: type ${type} has no JSON payload`);
  }
}

// ---------------------------------------------------------------------------------------------------------
// Clock samples (docs/relay.md "Clocks"): NTP's offset and round trip of one exchange.

/** The relay's UDP offer: a Stats with every clock field 0 and a port in `tier` (not a clock sample). */
export function isUdpOffer(s: Stats): boolean {
  return (
    s.clientTimeNs === 0n &&
    s.relayReceiveNs === 0n &&
    s.relaySendNs === 0n &&
    s.echoClientTimeNs === 0n &&
    s.tier !== 0 &&
    s.tier <= 0xffff
  );
}

/** offset = ((t1 - t0) + (t2 - t3)) / 2, roundTrip = (t3 - t0) - (t2 - t1), all ns. */
export function clockSample(t0: bigint, t1: bigint, t2: bigint, t3: bigint): { offsetNs: bigint; roundTripNs: bigint } {
  return { offsetNs: (t1 - t0 + (t2 - t3)) / 2n, roundTripNs: t3 - t0 - (t2 - t1) };
}

/**
 * The clock sample a relay Stats carries for this client (it echoes our last Stats), received at `t3`
 * on our clock; null for the UDP offer and for a Stats that echoes nothing.
 */
export function statsClockSample(s: Stats, t3: bigint): { offsetNs: bigint; roundTripNs: bigint } | null {
  if (isUdpOffer(s) || s.echoClientTimeNs === 0n) return null;
  return clockSample(s.echoClientTimeNs, s.relayReceiveNs, s.relaySendNs, t3);
}

// ---------------------------------------------------------------------------------------------------------
// Whole messages a viewer sends. Like the C++ client: the hello and stats go with sender_id 0 (the stats
// timer uses a default header), control and bye with the client id from the welcome.

function ns(v: bigint | number | undefined): bigint {
  return BigInt(v ?? 0);
}

export function helloMessage(h: {
  room: string;
  token?: string;
  name?: string;
  clientTimeNs: bigint | number;
  maxKbps?: number;
  role?: "viewer" | "publisher";
}): Uint8Array {
  if (!isValidRoomName(h.room)) throw new RangeError(`room: '${h.room}' is not 1-64 characters of A-Z a-z 0-9 _ . -`);
  return buildMessage(
    MessageType.hello,
    encodeJson({
      role: h.role ?? "viewer",
      room: h.room,
      token: h.token ?? "",
      name: h.name ?? "",
      client_time_ns: ns(h.clientTimeNs),
      max_kbps: h.maxKbps ?? 0,
    }),
    { senderId: 0 },
  );
}

/**
 * A viewer's Stats (what transport/client.cpp sends every second): `clientTimeNs` now, `relaySendNs` the
 * relay's last Stats' relay_send_ns and `echoClientTimeNs` when we received it (so the relay takes a
 * clock sample), `kbps` and `queued`; the relay answers with a Stats echoing `clientTimeNs`.
 */
export function statsMessage(
  s: {
    clientTimeNs: bigint | number;
    relaySendNs?: bigint | number;
    echoClientTimeNs?: bigint | number;
    relayReceiveNs?: bigint | number;
    kbps?: number;
    frameMs?: number;
    tier?: number;
    dropped?: number;
    queued?: number;
    viewers?: number;
    wantedTier?: number;
  },
  fields: MessageFields = {},
): Uint8Array {
  return buildMessage(
    MessageType.stats,
    encodeJson({
      client_time_ns: ns(s.clientTimeNs),
      relay_receive_ns: ns(s.relayReceiveNs),
      relay_send_ns: ns(s.relaySendNs),
      echo_client_time_ns: ns(s.echoClientTimeNs),
      kbps: new JsonFloat(s.kbps ?? 0),
      frame_ms: new JsonFloat(s.frameMs ?? 0),
      tier: s.tier ?? 0,
      dropped: s.dropped ?? 0,
      queued: s.queued ?? 0,
      viewers: s.viewers ?? 0,
      wanted_tier: s.wantedTier ?? 0,
    }),
    { senderId: 0, ...fields },
  );
}

export function controlMessage(
  c: { action: Control["action"]; tier?: number; maxKbps?: number },
  senderId = 0,
): Uint8Array {
  return buildMessage(
    MessageType.control,
    encodeJson({ action: c.action, tier: Math.max(0, c.tier ?? 0), max_kbps: c.maxKbps ?? 0 }),
    { senderId },
  );
}

export function byeMessage(reason: string, senderId = 0): Uint8Array {
  if (utf8Length(reason) > MAX_TEXT_LENGTH) throw new RangeError(`reason: more than ${MAX_TEXT_LENGTH} characters`);
  return buildMessage(MessageType.bye, encodeJson({ reason }), { senderId });
}
