// The wire format (docs/wire-format.md): a 40-byte little-endian header and `payload_size` bytes, checked
// in the documented order (header length, magic, version, type, flags, payload size against the limit, the
// message's length, the checksum). Errors name the field and its value, as the C++ parser's do.

export const MessageType = {
  hello: 1,
  welcome: 2,
  streamInfo: 3,
  meshFrame: 4,
  audio: 5,
  stats: 6,
  control: 7,
  mapUpdate: 8,
  bye: 9,
  error: 10,
} as const;
export type MessageType = (typeof MessageType)[keyof typeof MessageType];

export const WIRE_MAGIC = 0x48534d54; // "TMSH" in little-endian bytes
export const WIRE_VERSION = 1;
export const HEADER_SIZE = 40;
export const MAX_MESSAGE_TYPE = 10;

/** Header flags. */
export const FLAG_KEYFRAME = 1 << 0;
export const FLAG_SNAPSHOT = 1 << 1;
export const KNOWN_FLAGS = FLAG_KEYFRAME | FLAG_SNAPSHOT;

export interface WireHeader {
  type: MessageType;
  flags: number;
  streamId: number;
  senderId: number;
  sequence: bigint;
  captureTimeNs: bigint;
  payloadSize: number;
  crc32c: number;
}

export interface WireLimits {
  /** Mesh frames, audio, map updates (bytes). */
  maxPayload: number;
  /** The JSON messages (bytes). */
  maxJsonPayload: number;
}
export const DEFAULT_WIRE_LIMITS: WireLimits = { maxPayload: 16 << 20, maxJsonPayload: 64 << 10 };

export type ErrorKind = "corrupt" | "unsupported" | "out_of_range";

/** A refused message: `field` names the header field (or "header"), `kind` the error class. */
export class WireError extends Error {
  readonly field: string;
  readonly kind: ErrorKind;
  /** Byte offset of the message in a recording (splitMessages), else undefined. */
  readonly offset: number | undefined;
  constructor(field: string, message: string, kind: ErrorKind = "corrupt", offset?: number) {
    super(message);
    this.name = "WireError";
    this.field = field;
    this.kind = kind;
    this.offset = offset;
  }
}

const TYPE_NAMES: Record<number, string> = {
  1: "hello",
  2: "welcome",
  3: "stream info",
  4: "mesh frame",
  5: "audio",
  6: "stats",
  7: "control",
  8: "map update",
  9: "bye",
  10: "error",
};
/** "hello", "welcome", ...; "unknown" outside the table. */
export function messageTypeName(type: number): string {
  return TYPE_NAMES[type] ?? "unknown";
}

/** True for the types whose payload is a JSON object. */
export function isJsonType(type: number): boolean {
  return type !== MessageType.meshFrame && type !== MessageType.audio && type !== MessageType.mapUpdate;
}

// CRC32C, reflected Castagnoli polynomial 0x82F63B78 (RFC 3720 B.4), one table, byte at a time.
const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let i = 0; i < 256; ++i) {
    let c = i;
    for (let k = 0; k < 8; ++k) c = c & 1 ? (c >>> 1) ^ 0x82f63b78 : c >>> 1;
    t[i] = c >>> 0;
  }
  return t;
})();

/** CRC32C of `bytes`; `seed` chains calls (the previous result; start from 0). */
export function crc32c(bytes: Uint8Array, seed = 0): number {
  let c = ~seed >>> 0;
  for (let i = 0; i < bytes.length; ++i) c = (c >>> 8) ^ CRC_TABLE[(c ^ bytes[i]) & 0xff];
  return ~c >>> 0;
}

export function hex(value: number, digits: number): string {
  return "0x" + (value >>> 0).toString(16).padStart(digits, "0");
}

function fail(field: string, message: string, kind: ErrorKind = "corrupt"): never {
  throw new WireError(field, "wire message: " + message, kind);
}

/** Checks the 40 header bytes (magic, version, type, flags, payload size) and returns the header. */
export function parseHeader(bytes: Uint8Array, limits: WireLimits = DEFAULT_WIRE_LIMITS): WireHeader {
  if (bytes.length < HEADER_SIZE) {
    fail("header", `header: ${bytes.length} bytes, a header has ${HEADER_SIZE}`);
  }
  const v = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const magic = v.getUint32(0, true);
  if (magic !== WIRE_MAGIC) fail("magic", `magic: ${hex(magic, 8)} is not ${hex(WIRE_MAGIC, 8)}`);
  if (bytes[4] !== WIRE_VERSION) {
    fail("version", `version: ${bytes[4]} (this build reads version ${WIRE_VERSION})`, "unsupported");
  }
  const type = bytes[5];
  if (type === 0 || type > MAX_MESSAGE_TYPE) fail("type", `type: ${type} is not a message type`);
  const flags = v.getUint16(6, true);
  if ((flags & ~KNOWN_FLAGS) !== 0) fail("flags", `flags: ${hex(flags, 4)} has unknown bits`);
  const header: WireHeader = {
    type: type as MessageType,
    flags,
    streamId: v.getUint32(8, true),
    senderId: v.getUint32(12, true),
    sequence: v.getBigUint64(16, true),
    captureTimeNs: v.getBigInt64(24, true),
    payloadSize: v.getUint32(32, true),
    crc32c: v.getUint32(36, true),
  };
  const limit = isJsonType(type) ? limits.maxJsonPayload : limits.maxPayload;
  if (header.payloadSize > limit) {
    fail(
      "payload_size",
      `payload_size: ${header.payloadSize} bytes exceeds the limit of ${limit} for a ${messageTypeName(type)} message`,
      "out_of_range",
    );
  }
  return header;
}

/** Parses exactly one message that fills `bytes`: header, then the payload's size and checksum. */
export function parseMessage(
  bytes: Uint8Array,
  limits: WireLimits = DEFAULT_WIRE_LIMITS,
): { header: WireHeader; payload: Uint8Array } {
  const header = parseHeader(bytes, limits);
  if (bytes.length !== HEADER_SIZE + header.payloadSize) {
    fail(
      "payload_size",
      `payload_size: ${header.payloadSize} but the message has ${bytes.length - HEADER_SIZE} payload bytes`,
    );
  }
  const payload = bytes.subarray(HEADER_SIZE);
  const crc = crc32c(payload, crc32c(bytes.subarray(0, 36)));
  if (crc !== header.crc32c) fail("crc32c", `crc32c: ${hex(header.crc32c, 8)} but the bytes give ${hex(crc, 8)}`);
  return { header, payload };
}

export interface MessageFields {
  streamId?: number;
  senderId?: number;
  sequence?: bigint | number;
  captureTimeNs?: bigint | number;
  flags?: number;
}

function checkU32(name: string, v: number): number {
  if (!Number.isInteger(v) || v < 0 || v > 0xffffffff) throw new RangeError(`${name}: ${v} is not a u32`);
  return v;
}

/** A whole message: header (payload_size and crc32c computed here) followed by `payload`. */
export function buildMessage(type: MessageType, payload: Uint8Array, fields: MessageFields = {}): Uint8Array {
  if (!Number.isInteger(type) || type < 1 || type > MAX_MESSAGE_TYPE) {
    throw new RangeError(`type: ${type} is not a message type`);
  }
  const flags = fields.flags ?? 0;
  if (!Number.isInteger(flags) || (flags & ~KNOWN_FLAGS) !== 0 || flags < 0) {
    throw new RangeError(`flags: ${flags} has unknown bits`);
  }
  const out = new Uint8Array(HEADER_SIZE + payload.length);
  const v = new DataView(out.buffer);
  v.setUint32(0, WIRE_MAGIC, true);
  out[4] = WIRE_VERSION;
  out[5] = type;
  v.setUint16(6, flags, true);
  v.setUint32(8, checkU32("stream_id", fields.streamId ?? 0), true);
  v.setUint32(12, checkU32("sender_id", fields.senderId ?? 0), true);
  v.setBigUint64(16, BigInt.asUintN(64, BigInt(fields.sequence ?? 0)), true);
  v.setBigInt64(24, BigInt.asIntN(64, BigInt(fields.captureTimeNs ?? 0)), true);
  v.setUint32(32, payload.length, true);
  out.set(payload, HEADER_SIZE);
  v.setUint32(36, crc32c(payload, crc32c(out.subarray(0, 36))), true);
  return out;
}

/**
 * Splits a recording (`.tmrec`: messages back to back) into its messages, each checked whole
 * (parseMessage). A truncated or corrupt recording throws a WireError naming the byte offset.
 */
export function splitMessages(bytes: Uint8Array, limits: WireLimits = DEFAULT_WIRE_LIMITS): Uint8Array[] {
  const out: Uint8Array[] = [];
  let at = 0;
  while (at < bytes.length) {
    const rest = bytes.subarray(at);
    if (rest.length < HEADER_SIZE) {
      throw new WireError(
        "header",
        `recording: message at byte ${at}: truncated header (${rest.length} of ${HEADER_SIZE} bytes)`,
        "corrupt",
        at,
      );
    }
    let size: number;
    try {
      size = HEADER_SIZE + parseHeader(rest, limits).payloadSize;
      if (rest.length < size) {
        throw new WireError(
          "payload_size",
          `wire message: payload_size: ${size - HEADER_SIZE} but only ${rest.length - HEADER_SIZE} payload bytes are left (truncated)`,
        );
      }
      parseMessage(rest.subarray(0, size), limits);
    } catch (e) {
      if (e instanceof WireError) {
        throw new WireError(e.field, `recording: message at byte ${at}: ${e.message}`, e.kind, at);
      }
      throw e;
    }
    out.push(rest.subarray(0, size));
    at += size;
  }
  return out;
}
