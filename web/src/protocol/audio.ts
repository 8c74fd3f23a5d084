// The audio packet (docs/audio.md; codec/audio.cpp ParseAudioPayload): an 8-byte header and one Opus
// packet (RFC 6716). Every field is checked before use and named in the error, and the Opus packet's own
// structure (RFC 6716 section 3: TOC byte, frame count, frame lengths) and duration are checked against the
// header, as opus_packet_parse and opus_packet_get_nb_samples do for the C++.
import type { AudioPacket } from "./types";
import type { WireHeader } from "./wire";

export const AUDIO_HEADER_SIZE = 8;
export const MAX_OPUS_PACKET_BYTES = 4000;
const RATES = [8000, 12000, 16000, 24000, 48000];

export class AudioError extends Error {
  constructor(
    readonly field: string,
    message: string,
  ) {
    super(message);
    this.name = "AudioError";
  }
}

function fail(field: string, what: string): never {
  throw new AudioError(field, `audio payload: ${what}`);
}

/** Samples per frame of a TOC byte at `rate` (RFC 6716 section 3.1, Table 2). */
function samplesPerFrame(toc: number, rate: number): number {
  if (toc & 0x80) return (rate << ((toc >> 3) & 3)) / 400; // CELT: 2.5, 5, 10, 20 ms
  if ((toc & 0x60) === 0x60) return toc & 0x08 ? rate / 50 : rate / 100; // hybrid: 10, 20 ms
  const size = (toc >> 3) & 3; // SILK: 10, 20, 40, 60 ms
  return size === 3 ? (rate * 60) / 1000 : (rate << size) / 100;
}

// One frame length (1 or 2 bytes, section 3.2.1); returns [length, bytes used] or null when truncated.
function frameLength(p: Uint8Array, at: number): [number, number] | null {
  if (at >= p.length) return null;
  if (p[at] < 252) return [p[at], 1];
  if (at + 1 >= p.length) return null;
  return [4 * p[at + 1] + p[at], 2];
}

/** The number of frames of an Opus packet after checking its framing; throws naming the problem. */
function opusFrameCount(p: Uint8Array, rate: number): number {
  const bad = (why: string): never => fail("opus", `Opus packet of ${p.length} bytes is malformed (${why})`);
  const code = p[0] & 3;
  let n = p.length - 1;
  let frames: number;
  if (code === 0) {
    frames = 1;
    if (n > 1275) bad("frame over 1275 bytes");
  } else if (code === 1) {
    frames = 2;
    if (n & 1 || n / 2 > 1275) bad("unequal frames");
  } else if (code === 2) {
    frames = 2;
    const l = frameLength(p, 1);
    if (l === null) bad("truncated frame length");
    const [len, used] = l!;
    n -= used;
    if (len > n || n - len > 1275) bad("frame length exceeds the packet");
  } else {
    if (p.length < 2) bad("no frame count byte");
    const ch = p[1];
    frames = ch & 0x3f;
    if (frames === 0 || frames * samplesPerFrame(p[0], rate) > (rate * 120) / 1000) bad("frame count");
    let at = 2;
    n = p.length - 2;
    if (ch & 0x40) {
      // Padding: 255 means 254 bytes and another length byte.
      let pad = 0;
      for (;;) {
        if (at >= p.length) bad("truncated padding");
        const b = p[at++];
        --n;
        pad += b === 255 ? 254 : b;
        if (b !== 255) break;
      }
      n -= pad;
      if (n < 0) bad("padding exceeds the packet");
    }
    if (ch & 0x80) {
      // VBR: frames - 1 lengths, the last frame takes the rest.
      let sum = 0;
      for (let i = 0; i < frames - 1; ++i) {
        const l = frameLength(p, at);
        if (l === null) bad("truncated frame length");
        at += l![1];
        n -= l![1];
        sum += l![0];
        if (l![0] > 1275) bad("frame over 1275 bytes");
      }
      if (sum > n || n - sum > 1275) bad("frame lengths exceed the packet");
    } else if (n % frames !== 0 || n / frames > 1275) {
      bad("CBR frames of unequal size");
    }
  }
  return frames;
}

/** Checks and splits a kAudio message's payload; `header` gives the stream, sequence and capture time. */
export function parseAudioPacket(header: WireHeader, payload: Uint8Array): AudioPacket {
  if (payload.length <= AUDIO_HEADER_SIZE) {
    fail("payload", `${payload.length} bytes, needs an ${AUDIO_HEADER_SIZE}-byte header and 1+ Opus bytes`);
  }
  const p = payload;
  if (p[0] !== 1) fail("version", `version ${p[0]} is not 1`);
  if (p[1] >= 5) fail("sample rate code", `sample rate code ${p[1]} is not 0 .. 4`);
  const sampleRate = RATES[p[1]];
  if (p[2] !== 1 && p[2] !== 2) fail("channels", `channels ${p[2]} is not 1 or 2`);
  const channels = p[2];
  if (p[3] !== 0) fail("flags", `flags 0x${p[3].toString(16).toUpperCase().padStart(2, "0")} are not 0`);
  const samplesPerChannel = p[4] | (p[5] << 8);
  const perMs = sampleRate / 1000;
  const ms = samplesPerChannel / perMs;
  if (samplesPerChannel % perMs !== 0 || ![10, 20, 40, 60].includes(ms)) {
    fail("samples per channel", `samples per channel ${samplesPerChannel} is not 10, 20, 40 or 60 ms at ${sampleRate} Hz`);
  }
  const preSkip = p[6] | (p[7] << 8);
  if (preSkip >= 20 * perMs) {
    fail("pre_skip", `pre_skip ${preSkip} is not below 20 ms (${20 * perMs} samples) at ${sampleRate} Hz`);
  }
  const opus = payload.subarray(AUDIO_HEADER_SIZE);
  if (opus.length > MAX_OPUS_PACKET_BYTES) fail("opus", `Opus packet of ${opus.length} bytes exceeds ${MAX_OPUS_PACKET_BYTES}`);
  const frames = opusFrameCount(opus, sampleRate);
  const n = frames * samplesPerFrame(opus[0], sampleRate);
  if (n !== samplesPerChannel) fail("samples per channel", `samples per channel ${samplesPerChannel} but the Opus packet holds ${n}`);
  if (opus[0] & 0x04 && channels === 1) fail("channels", `channels ${channels} but the Opus packet is stereo`);
  return {
    senderId: header.senderId,
    streamId: header.streamId,
    sequence: Number(header.sequence),
    captureTimeNs: header.captureTimeNs,
    sampleRate,
    channels,
    samplesPerChannel,
    preSkip,
    opus,
  };
}

/** Capture time (ns) of decoded sample `j` per channel of a packet (docs/audio.md, DecodedSampleTimeNs). */
export function decodedSampleTimeNs(captureTimeNs: bigint, sampleRate: number, preSkip: number, j: number): bigint {
  return captureTimeNs + (BigInt(j - preSkip) * 1_000_000_000n) / BigInt(sampleRate);
}
