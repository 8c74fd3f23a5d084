// Audio playout (docs/audio.md "Sync with the mesh"): each Opus packet is decoded with WebCodecs and its
// sample j, from a packet stamped t, is played when the relay clock shows
//   t + (j - pre_skip) / sample_rate + the jitter buffer's playout delay,
// the same delay the meshes are shown with, so sound and mesh share one timeline.
import type { AudioPacket } from "../protocol/types";

export type AudioState = "unsupported" | "waiting" | "muted" | "playing";

interface Track {
  decoder: AudioDecoder;
  sampleRate: number;
  channels: number;
  preSkip: number;
  /** AudioContext time the next buffer should start at when it follows on (seamless playback). */
  nextWhen: number;
}

export class AudioPlayer {
  /**
   * Packets decoded, scheduled, dropped for being decoded after their playout time, and played in part (their
   * start was already due: the rest plays, on time).
   */
  decoded = 0;
  scheduled = 0;
  late = 0;
  trimmed = 0;
  lastError = "";
  /** Relay clock minus the capture time of the last decoded packet's first sample, when it was decoded (ms). */
  latencyMs = NaN;
  private ctx: AudioContext | null = null;
  private gain: GainNode | null = null;
  private muted = false;
  private readonly tracks = new Map<string, Track>();
  readonly supported = typeof AudioDecoder !== "undefined" && typeof AudioContext !== "undefined";

  /**
   * `onLatency` hears each decoded buffer's latency (relay now minus its first sample's capture time, ms): the
   * playout delay must cover it, decoding and a busy page included.
   */
  constructor(
    private readonly relayNowNs: () => bigint,
    private readonly delayMs: () => number,
    private readonly onLatency: (ms: number) => void = () => {},
  ) {}

  get state(): AudioState {
    if (!this.supported) return "unsupported";
    if (!this.ctx || this.ctx.state !== "running") return "waiting";
    return this.muted ? "muted" : "playing";
  }

  /** The "sound on" button: starts (or resumes) the audio context; a second press mutes. */
  async toggle(): Promise<void> {
    if (!this.supported) return;
    this.ensureContext();
    if (this.ctx!.state !== "running") {
      await this.ctx!.resume();
      this.muted = false;
    } else {
      this.muted = !this.muted;
    }
    this.gain!.gain.value = this.muted ? 0 : 1;
  }

  push(packet: AudioPacket): void {
    if (!this.supported) return;
    this.ensureContext();
    const key = `${packet.senderId}/${packet.streamId}`;
    let track = this.tracks.get(key);
    if (!track || track.sampleRate !== packet.sampleRate || track.channels !== packet.channels) {
      track?.decoder.close();
      track = this.newTrack(packet);
      this.tracks.set(key, track);
    }
    // The chunk's timestamp (µs, relay clock) comes back on the decoded AudioData.
    track.decoder.decode(
      new EncodedAudioChunk({ type: "key", timestamp: Number(packet.captureTimeNs / 1000n), data: packet.opus }),
    );
  }

  close(): void {
    for (const t of this.tracks.values()) if (t.decoder.state !== "closed") t.decoder.close();
    this.tracks.clear();
  }

  private ensureContext(): void {
    if (this.ctx) return;
    this.ctx = new AudioContext({ latencyHint: "interactive" });
    this.gain = this.ctx.createGain();
    this.gain.connect(this.ctx.destination);
  }

  private newTrack(packet: AudioPacket): Track {
    const track: Track = {
      sampleRate: packet.sampleRate,
      channels: packet.channels,
      // libopus's encoder delay (312 samples at 48 kHz) when the packet does not say.
      preSkip: packet.preSkip ?? Math.round((312 * packet.sampleRate) / 48000),
      nextWhen: 0,
      decoder: new AudioDecoder({
        output: (data) => this.play(track, data),
        error: (e) => {
          this.lastError = e.message;
        },
      }),
    };
    track.decoder.configure({ codec: "opus", sampleRate: packet.sampleRate, numberOfChannels: packet.channels });
    return track;
  }

  private play(track: Track, data: AudioData): void {
    this.decoded++;
    const ctx = this.ctx!;
    try {
      if (ctx.state !== "running") return;
      const frames = data.numberOfFrames;
      const buffer = ctx.createBuffer(data.numberOfChannels, frames, data.sampleRate);
      for (let c = 0; c < data.numberOfChannels; ++c) {
        const plane = new Float32Array(frames);
        data.copyTo(plane, { planeIndex: c, format: "f32-planar" });
        buffer.copyToChannel(plane, c);
      }
      // Relay time of the buffer's first sample, then where that falls on the audio context's clock.
      const firstNs = BigInt(data.timestamp) * 1000n - BigInt(Math.round((track.preSkip * 1e9) / data.sampleRate));
      this.latencyMs = Number(this.relayNowNs() - firstNs) / 1e6;
      this.onLatency(this.latencyMs);
      const aheadS = (this.delayMs() - this.latencyMs) / 1000;
      let when = ctx.currentTime + aheadS;
      // Buffers that follow on within 20 ms are joined seamlessly (the context clock ticks in 128-sample steps).
      if (Math.abs(when - track.nextWhen) < 0.02) when = track.nextWhen;
      const durationS = frames / data.sampleRate;
      // Already due: what is left of it still plays at its time, from the sample due now; a buffer wholly in the
      // past is dropped.
      const offsetS = Math.max(0, ctx.currentTime + 0.003 - when);
      if (offsetS >= durationS) {
        this.late++;
        track.nextWhen = 0;
        return;
      }
      const source = ctx.createBufferSource();
      source.buffer = buffer;
      source.connect(this.gain!);
      source.start(when + offsetS, offsetS);
      if (offsetS > 0) this.trimmed++;
      track.nextWhen = when + durationS;
      this.scheduled++;
    } finally {
      data.close();
    }
  }
}
