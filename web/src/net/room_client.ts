// A viewer of a relay room over WebSocket (docs/relay.md): hello first, the welcome's clock sample, a
// Stats clock sample every second as the native client sends, stream infos, mesh frames decoded in a
// worker, audio packets, errors in words.
import { parseAudioPacket } from "../protocol/audio";
import {
  byeMessage,
  controlMessage,
  helloMessage,
  parseErrorMessage,
  parseStats,
  parseStreamInfo,
  parseWelcome,
  statsClockSample,
  statsMessage,
} from "../protocol/messages";
import { HEADER_SIZE, MessageType, parseHeader, parseMessage, type WireHeader } from "../protocol/wire";
import type { RoomClientEvents, SourceStats, StreamInfo, StreamSource } from "../protocol/types";
import { Emitter, emptyStats, GapCounter, RateMeter } from "./events";
import { FrameDecoder, MapDecoder, streamKey, type DecodeStats } from "./frame_decoder";
import { mapPayloadKind, parseScanState } from "../protocol/map_update";
import { fleetPayloadKind } from "../protocol/map_node";
import { FLAG_KEYFRAME, FLAG_SNAPSHOT } from "../protocol/wire";

export interface RoomClientOptions {
  /** `ws://host:port/room/NAME` or `wss://...`. */
  url: string;
  token: string;
  name?: string;
  /** Bitrate cap the relay keeps this viewer under (0: none). */
  maxKbps?: number;
}

/** This page's clock in ns: performance.timeOrigin + performance.now(). */
export function clientNowNs(): bigint {
  const ms = performance.timeOrigin + performance.now();
  const whole = Math.floor(ms);
  return BigInt(whole) * 1_000_000n + BigInt(Math.round((ms - whole) * 1e6));
}

export function roomFromUrl(url: string): string {
  const m = /\/room\/([^/?#]+)/.exec(url);
  if (!m) throw new Error(`relay URL '${url}' has no /room/NAME`);
  return decodeURIComponent(m[1]!);
}

export class RoomClient implements StreamSource {
  private readonly events = new Emitter();
  private readonly ws: WebSocket;
  private readonly decoder: FrameDecoder;
  private mapDecoder: MapDecoder | null = null;
  /** Map updates received and decoded, scan states received (for the stats overlay). */
  mapUpdates = 0;
  scanStates = 0;
  private readonly infos = new Map<string, StreamInfo>();
  private readonly gaps = new GapCounter();
  private readonly rate = new RateMeter();
  private readonly counters = emptyStats();
  private welcomed = false;
  private failed = false;
  private closedByUs = false;
  private offsetNs = 0n;
  private rttNs: bigint | null = null;
  private helloTimeNs = 0n;
  private relayStatsSendNs = 0n;
  private relayStatsReceivedNs = 0n;
  private statsTimer: ReturnType<typeof setInterval> | undefined;

  constructor(private readonly options: RoomClientOptions) {
    const room = roomFromUrl(options.url);
    this.decoder = new FrameDecoder(
      (frame) => {
        this.counters.meshFrames++;
        const latencyMs = Number(this.nowRelayNs() - frame.captureTimeNs) / 1e6;
        this.events.emit("mesh", frame, latencyMs);
      },
      (message) => this.events.emit("error", { code: "decode", message }),
    );
    this.ws = new WebSocket(options.url);
    this.ws.binaryType = "arraybuffer";
    this.ws.onopen = () => {
      this.helloTimeNs = clientNowNs();
      this.ws.send(
        helloMessage({
          room,
          token: options.token,
          name: options.name ?? "web viewer",
          clientTimeNs: this.helloTimeNs,
          maxKbps: options.maxKbps ?? 0,
        }),
      );
    };
    this.ws.onmessage = (e: MessageEvent) => {
      if (e.data instanceof ArrayBuffer) this.onMessage(e.data, clientNowNs());
    };
    this.ws.onerror = () => {
      if (!this.welcomed) this.fail("unreachable", `no WebSocket connection to ${this.safeUrl()}`);
    };
    this.ws.onclose = (e: CloseEvent) => {
      this.stopStats();
      if (!this.welcomed && !this.closedByUs) {
        this.fail("closed", `the relay at ${this.safeUrl()} closed the connection before welcoming us` +
          (e.reason ? ` (${e.reason})` : ""));
      }
      this.events.emit("close", { reason: e.reason || (this.closedByUs ? "closed" : `connection closed (${e.code})`) });
    };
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
    this.counters.droppedFrames = this.droppedInStreams + this.decoder.dropped;
    return this.counters;
  }

  /** The estimated relay clock minus this page's clock (ns), and the round trip of the sample it came from. */
  get clock(): { offsetNs: bigint; rttNs: bigint | null } {
    return { offsetNs: this.offsetNs, rttNs: this.rttNs };
  }

  nowRelayNs(): bigint {
    return clientNowNs() + this.offsetNs;
  }

  /** True while a tier asked with setTier holds (the relay keeps it until setTier(-1)). */
  tierAsked = false;

  /** Asks the relay for `tier` of every sender; -1 returns to the best tier the link holds (Control "auto"). */
  setTier(tier: number): void {
    if (this.ws.readyState !== WebSocket.OPEN) return;
    const action = tier < 0 ? "auto" : "tier";
    this.ws.send(controlMessage({ action, tier: Math.max(0, tier), maxKbps: this.options.maxKbps ?? 0 }, this.clientId));
    this.tierAsked = tier >= 0;
  }

  close(): void {
    this.closedByUs = true;
    this.stopStats();
    if (this.ws.readyState === WebSocket.OPEN) {
      try {
        this.ws.send(byeMessage("viewer closed", this.clientId));
      } catch {
        // closing anyway
      }
    }
    this.ws.close();
    this.decoder.close();
    this.mapDecoder?.close();
  }

  /** Asks the room's scan to pause or resume integration (Control "pause" / "resume"). */
  control(action: "pause" | "resume" | "keyframe"): void {
    if (this.ws.readyState !== WebSocket.OPEN) return;
    this.ws.send(controlMessage({ action }, this.clientId));
  }

  private droppedInStreams = 0;
  private clientId = 0;

  private safeUrl(): string {
    return this.options.url.replace(/([?&]token=)[^&]*/, "$1***");
  }

  private fail(code: string, message: string): void {
    if (this.failed) return;
    this.failed = true;
    this.events.emit("error", { code, message });
  }

  private stopStats(): void {
    if (this.statsTimer !== undefined) clearInterval(this.statsTimer);
    this.statsTimer = undefined;
  }

  // NTP's sample: offset ((t1 - t0) + (t2 - t3)) / 2, round trip (t3 - t0) - (t2 - t1); the smallest round trip wins.
  private sample(t0: bigint, t1: bigint, t2: bigint, t3: bigint): void {
    this.take((t1 - t0 + (t2 - t3)) / 2n, t3 - t0 - (t2 - t1));
  }

  private take(offsetNs: bigint, rttNs: bigint): void {
    if (rttNs < 0n || (this.rttNs !== null && rttNs >= this.rttNs)) return;
    this.offsetNs = offsetNs;
    this.rttNs = rttNs;
  }

  private sendStats(): void {
    if (this.ws.readyState !== WebSocket.OPEN) return;
    this.ws.send(
      statsMessage({
        clientTimeNs: clientNowNs(),
        relaySendNs: this.relayStatsSendNs,
        echoClientTimeNs: this.relayStatsReceivedNs,
        kbps: Math.round(this.rate.kbps(performance.now())),
      }),
    );
  }

  private onMessage(buffer: ArrayBuffer, receivedNs: bigint): void {
    const bytes = new Uint8Array(buffer);
    this.counters.messages++;
    this.counters.bytes += bytes.byteLength;
    this.rate.add(bytes.byteLength, performance.now());
    let header: WireHeader;
    let payload: Uint8Array;
    try {
      header = parseHeader(bytes);
      if (header.type === MessageType.meshFrame) {
        // The worker checks the whole message (and its checksum) off this thread.
        if (bytes.byteLength !== HEADER_SIZE + header.payloadSize) parseMessage(bytes);
        payload = bytes.subarray(HEADER_SIZE);
      } else {
        payload = parseMessage(bytes).payload;
      }
    } catch (err) {
      this.events.emit("error", { code: "protocol", message: err instanceof Error ? err.message : String(err) });
      return;
    }
    this.events.emit("raw", bytes);
    try {
      switch (header.type) {
        case MessageType.welcome: {
          const w = parseWelcome(payload);
          this.welcomed = true;
          this.clientId = w.clientId;
          this.sample(w.clientTimeNs || this.helloTimeNs, w.relayReceiveNs, w.relaySendNs, receivedNs);
          this.statsTimer = setInterval(() => this.sendStats(), 1000);
          this.sendStats();
          this.events.emit("welcome", { clientId: w.clientId, clockOffsetNs: this.offsetNs });
          break;
        }
        case MessageType.error: {
          const m = parseErrorMessage(payload);
          this.fail(m.code, m.message || "the relay refused the connection");
          break;
        }
        case MessageType.stats: {
          const s = parseStats(payload);
          const sample = statsClockSample(s, receivedNs);
          if (sample) this.take(sample.offsetNs, sample.roundTripNs);
          if (s.relaySendNs !== 0n) {
            this.relayStatsSendNs = s.relaySendNs;
            this.relayStatsReceivedNs = receivedNs;
          }
          break;
        }
        case MessageType.streamInfo: {
          const info = parseStreamInfo(payload, header.senderId);
          this.infos.set(streamKey(info.senderId, info.streamId), info);
          if (info.kind === "mesh") this.decoder.setInfo(info);
          this.events.emit("streamInfo", info);
          break;
        }
        case MessageType.meshFrame: {
          const key = streamKey(header.senderId, header.streamId);
          if (!this.infos.has(key)) break;  // its stream info comes first; a frame before it cannot decode
          this.droppedInStreams += this.gaps.add(key, BigInt(header.sequence));
          // The recorder copies what it keeps, so the buffer can go to the worker.
          this.decoder.push(header.senderId, header.streamId, buffer);
          break;
        }
        case MessageType.audio: {
          this.counters.audioPackets++;
          this.events.emit("audio", parseAudioPacket(header, payload));
          break;
        }
        case MessageType.mapUpdate: {
          const info = this.infos.get(streamKey(header.senderId, header.streamId));
          if (!info) break; // its stream info comes first
          const kind = mapPayloadKind(payload);
          if (info.kind === "scan" && kind === "scan") {
            this.scanStates++;
            const latencyMs = Number(this.nowRelayNs() - header.captureTimeNs) / 1e6;
            this.events.emit("scanState", parseScanState(payload), info, latencyMs);
          } else if (info.kind === "map" && kind === "map") {
            const snapshot = (header.flags & FLAG_SNAPSHOT) !== 0;
            const meta = { senderId: header.senderId, streamId: header.streamId, snapshot,
              snapshotStart: snapshot && (header.flags & FLAG_KEYFRAME) !== 0, bytes: bytes.byteLength, info };
            this.mapDecoder ??= new MapDecoder(
              (update, m) => {
                this.mapUpdates++;
                this.events.emit("mapUpdate", { ...update, ...(m as typeof meta) });
              },
              (message) => this.events.emit("error", { code: "decode", message }),
            );
            this.mapDecoder.push(payload, meta);
          } else if (fleetPayloadKind(payload) !== null) {
            // A fleet map's nodes and robots: the page takes them from the `raw` event (view/fleet_view.ts).
          } else {
            throw new Error(`map update of stream ${header.streamId} (${info.kind}) has a ${kind ?? "unknown"} payload`);
          }
          break;
        }
        case MessageType.bye:
          break;
        default:
          break;
      }
    } catch (err) {
      this.events.emit("error", { code: "protocol", message: err instanceof Error ? err.message : String(err) });
    }
  }
}
