// Clips: a `.tmrec` is wire messages back to back, as the relay's --record writes them. ClipRecorder keeps
// what a source receives (starting with the latest stream info of every stream, so a clip decodes alone);
// ClipPlayer plays one back through the same worker decode path, paced by the capture times, looping.
import { parseAudioPacket } from "../protocol/audio";
import { parseStreamInfo } from "../protocol/messages";
import { MessageType, parseMessage, splitMessages } from "../protocol/wire";
import type { RoomClientEvents, SourceStats, StreamSource } from "../protocol/types";
import { Emitter, emptyStats, RateMeter } from "./events";
import { FrameDecoder, streamKey, type DecodeStats } from "./frame_decoder";
import { clientNowNs } from "./room_client";

const kRecorded = new Set<number>([MessageType.streamInfo, MessageType.meshFrame, MessageType.audio, MessageType.mapUpdate]);

export class ClipRecorder {
  private readonly latestInfo = new Map<string, Uint8Array>();
  private chunks: Uint8Array[] | null = null;
  private size = 0;

  get recording(): boolean {
    return this.chunks !== null;
  }

  /** Recorded bytes so far. */
  get bytes(): number {
    return this.size;
  }

  /** Feed every raw message of the source (its `raw` event). Copies what it keeps. */
  observe(message: Uint8Array): void {
    if (message.byteLength < 40) return;
    const type = message[5]!;
    if (type === MessageType.streamInfo) {
      const v = new DataView(message.buffer, message.byteOffset, message.byteLength);
      this.latestInfo.set(streamKey(v.getUint32(12, true), v.getUint32(8, true)), message.slice());
    }
    if (this.chunks && kRecorded.has(type)) this.keep(message.slice());
  }

  start(): void {
    this.chunks = [];
    this.size = 0;
    for (const info of this.latestInfo.values()) this.keep(info);
  }

  /** Ends the clip: its bytes, or null when nothing was recording. */
  stop(): Blob | null {
    if (!this.chunks) return null;
    const blob = new Blob(this.chunks as BlobPart[], { type: "application/octet-stream" });
    this.chunks = null;
    return blob;
  }

  private keep(m: Uint8Array): void {
    this.chunks!.push(m);
    this.size += m.byteLength;
  }
}

interface ClipMessage {
  bytes: Uint8Array;
  type: number;
  timeNs: bigint;
}

export class ClipPlayer implements StreamSource {
  private readonly events = new Emitter();
  private readonly decoder: FrameDecoder;
  private readonly messages: ClipMessage[] = [];
  private readonly counters = emptyStats();
  private readonly rate = new RateMeter();
  private readonly startNs: bigint;
  private readonly spanNs: bigint;
  private readonly wallStartNs = clientNowNs();
  private next = 0;
  private loop = 0n;
  private timer: ReturnType<typeof setInterval> | undefined;
  private infosSent = false;

  /** `bytes`: a whole .tmrec; throws with the reason when it holds no playable message. */
  constructor(bytes: Uint8Array, readonly name = "clip") {
    for (const m of splitMessages(bytes)) {
      const { header } = parseMessage(m);
      if (!kRecorded.has(header.type)) continue;
      this.messages.push({ bytes: m, type: header.type, timeNs: BigInt(header.captureTimeNs) });
    }
    const timed = this.messages.filter((m) => m.type !== MessageType.streamInfo);
    if (timed.length === 0) throw new Error(`${name}: no mesh frames or audio in the clip`);
    if (!this.messages.some((m) => m.type === MessageType.streamInfo)) {
      throw new Error(`${name}: the clip has no stream info, so its frames cannot be decoded`);
    }
    let lo = timed[0]!.timeNs;
    let hi = lo;
    for (const m of timed) {
      if (m.timeNs < lo) lo = m.timeNs;
      if (m.timeNs > hi) hi = m.timeNs;
    }
    this.startNs = lo;
    // One frame period of pause after the last message before the loop starts again.
    this.spanNs = hi - lo + 33_000_000n;
    this.decoder = new FrameDecoder(
      (frame) => {
        this.counters.meshFrames++;
        frame.captureTimeNs += this.lastSentLoop * this.spanNs;
        this.events.emit("mesh", frame, Number(this.nowRelayNs() - frame.captureTimeNs) / 1e6);
      },
      (message) => this.events.emit("error", { code: "decode", message }),
    );
    // Start on the next tick, once the page has subscribed.
    setTimeout(() => {
      this.events.emit("welcome", { clientId: 0, clockOffsetNs: 0n });
      this.timer = setInterval(() => this.tick(), 5);
      this.tick();
    }, 0);
  }

  /** Mesh frames and audio packets in the clip. */
  get length(): number {
    return this.messages.filter((m) => m.type !== MessageType.streamInfo).length;
  }

  /** The decode worker's drops and time per frame. */
  get decodeStats(): DecodeStats {
    return this.decoder;
  }

  on<K extends keyof RoomClientEvents>(event: K, handler: RoomClientEvents[K]): void {
    this.events.on(event, handler);
  }

  get stats(): SourceStats {
    this.counters.kbps = this.rate.kbps(performance.now());
    this.counters.droppedFrames = this.decoder.dropped;
    return this.counters;
  }

  /** The playback clock: the clip's capture times, continued across loops. */
  nowRelayNs(): bigint {
    return this.startNs + (clientNowNs() - this.wallStartNs);
  }

  setTier(): void {}

  close(): void {
    if (this.timer !== undefined) clearInterval(this.timer);
    this.decoder.close();
    this.events.emit("close", { reason: "clip closed" });
  }

  // The loop the last mesh frame was sent in: its decoded frame is placed on that loop's timeline.
  private lastSentLoop = 0n;

  private tick(): void {
    if (!this.infosSent) {
      for (const m of this.messages) if (m.type === MessageType.streamInfo) this.deliver(m);
      this.infosSent = true;
    }
    const clipNow = this.nowRelayNs() - this.loop * this.spanNs;
    while (this.next < this.messages.length) {
      const m = this.messages[this.next]!;
      if (m.type !== MessageType.streamInfo) {
        if (m.timeNs > clipNow) return;
        this.deliver(m);
      }
      this.next++;
    }
    // End of the clip: start again.
    this.next = 0;
    this.loop++;
  }

  private deliver(m: ClipMessage): void {
    this.counters.messages++;
    this.counters.bytes += m.bytes.byteLength;
    this.rate.add(m.bytes.byteLength, performance.now());
    this.events.emit("raw", m.bytes);
    const { header, payload } = parseMessage(m.bytes);
    if (m.type === MessageType.streamInfo) {
      const info = parseStreamInfo(payload, header.senderId);
      if (info.kind === "mesh") this.decoder.setInfo(info);
      this.events.emit("streamInfo", info);
    } else if (m.type === MessageType.meshFrame) {
      this.lastSentLoop = this.loop;
      // The clip's buffer stays whole: the worker gets a copy of this message.
      this.decoder.push(header.senderId, header.streamId, m.bytes.slice().buffer);
    } else if (m.type === MessageType.audio) {
      this.counters.audioPackets++;
      const packet = parseAudioPacket(header, payload);
      packet.captureTimeNs += this.loop * this.spanNs;
      this.events.emit("audio", packet);
    }
  }
}
