import { describe, expect, it } from "vitest";
import { decodedSampleTimeNs, parseAudioPacket } from "../src/protocol/audio";
import { parseMessage } from "../src/protocol/wire";
import { vector } from "./vectors";

describe("audio packets from the C++ encoder", () => {
  it("parses to what ParseAudioPayload found", () => {
    const { bytes, doc } = vector("audio_opus");
    const { header, payload } = parseMessage(bytes);
    const p = parseAudioPacket(header, payload);
    expect(p.sampleRate).toBe(doc.audio.sample_rate);
    expect(p.channels).toBe(doc.audio.channels);
    expect(p.samplesPerChannel).toBe(doc.audio.samples_per_channel);
    expect(p.preSkip).toBe(doc.audio.pre_skip);
    expect(p.opus.length).toBe(doc.audio.opus_bytes);
    expect(p.streamId).toBe(doc.header.stream_id);
    expect(p.sequence.toString()).toBe(doc.header.sequence);
    expect(p.captureTimeNs.toString()).toBe(doc.header.capture_time_ns);
  });
  it("refuses bad fields, naming them", () => {
    const { bytes } = vector("audio_opus");
    const { header, payload } = parseMessage(bytes);
    const bad = (at: number, value: number) => {
      const p = payload.slice();
      p[at] = value;
      return () => parseAudioPacket(header, p);
    };
    expect(bad(0, 2)).toThrowError("audio payload: version 2 is not 1");
    expect(bad(1, 5)).toThrowError("audio payload: sample rate code 5 is not 0 .. 4");
    expect(bad(2, 3)).toThrowError("audio payload: channels 3 is not 1 or 2");
    expect(bad(3, 0x10)).toThrowError("audio payload: flags 0x10 are not 0");
    expect(bad(4, 0xe0)).toThrowError(/audio payload: samples per channel \d+ is not 10, 20, 40 or 60 ms at 48000 Hz/);
    // 480 samples (10 ms) is a valid duration but not the packet's 960.
    const p = payload.slice();
    p[4] = 480 & 0xff;
    p[5] = 480 >> 8;
    expect(() => parseAudioPacket(header, p)).toThrowError("audio payload: samples per channel 480 but the Opus packet holds 960");
    expect(() => parseAudioPacket(header, payload.subarray(0, 8))).toThrowError("audio payload: 8 bytes, needs an 8-byte header and 1+ Opus bytes");
  });
  it("places decoded samples by the sync rule", () => {
    expect(decodedSampleTimeNs(1000000n, 48000, 312, 312)).toBe(1000000n);
    expect(decodedSampleTimeNs(0n, 48000, 0, 48)).toBe(1000000n);
  });
});
