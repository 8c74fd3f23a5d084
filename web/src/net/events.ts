// A small typed event hub and the per-source counters both sources (live room, recorded clip) share.
import type { RoomClientEvents, SourceStats } from "../protocol/types";

export class Emitter {
  private readonly handlers: { [K in keyof RoomClientEvents]?: RoomClientEvents[K][] } = {};

  on<K extends keyof RoomClientEvents>(event: K, handler: RoomClientEvents[K]): void {
    const list = (this.handlers[event] ??= []) as RoomClientEvents[K][];
    list.push(handler);
  }

  emit<K extends keyof RoomClientEvents>(event: K, ...args: Parameters<RoomClientEvents[K]>): void {
    for (const h of this.handlers[event] ?? []) (h as (...a: Parameters<RoomClientEvents[K]>) => void)(...args);
  }
}

/** Received bytes over a sliding one-second window. */
export class RateMeter {
  private readonly samples: { t: number; bytes: number }[] = [];
  private sum = 0;

  add(bytes: number, nowMs: number): void {
    this.samples.push({ t: nowMs, bytes });
    this.sum += bytes;
    this.trim(nowMs);
  }

  kbps(nowMs: number): number {
    this.trim(nowMs);
    return (this.sum * 8) / 1000;
  }

  private trim(nowMs: number): void {
    while (this.samples.length > 0 && this.samples[0]!.t < nowMs - 1000) this.sum -= this.samples.shift()!.bytes;
  }
}

export function emptyStats(): SourceStats {
  return { messages: 0, bytes: 0, meshFrames: 0, droppedFrames: 0, audioPackets: 0, kbps: 0 };
}

/** Counts sequence gaps per stream: a jump of n + 1 means n frames lost on the way. */
export class GapCounter {
  private readonly last = new Map<string, bigint>();

  /** Returns the frames missing before this one. */
  add(key: string, sequence: bigint): number {
    const prev = this.last.get(key);
    this.last.set(key, sequence);
    if (prev === undefined || sequence <= prev) return 0;
    return Number(sequence - prev - 1n);
  }
}
