// The jitter buffer: each sender's frames are shown at their capture time plus one playout delay shared by
// every sender and the audio, so motion is as smooth as it was captured and sound stays on the same
// timeline. The delay adapts: the 90th percentile of the arrival latency (mesh frames and audio packets)
// over the last two seconds plus two frame periods, growing at once and shrinking slowly.
import type { DecodedMeshFrame } from "../protocol/types";

const kWindowMs = 2000;
const kMaxQueued = 30;

export class JitterBuffer {
  /** Current playout delay (ms): capture time + this = when a frame is shown. */
  delayMs = 100;
  /** Measured frame period (ms) from the capture times. */
  framePeriodMs = 33.3;
  private readonly queues = new Map<number, DecodedMeshFrame[]>();
  private readonly lastCapture = new Map<number, bigint>();
  private readonly arrivals: { atMs: number; latencyMs: number }[] = [];
  /** Frames never shown because a newer one of the same sender was due by the same render. */
  skipped = 0;

  push(frame: DecodedMeshFrame, latencyMs: number, nowMs: number): void {
    const q = this.queues.get(frame.senderId) ?? [];
    this.queues.set(frame.senderId, q);
    const prev = this.lastCapture.get(frame.senderId);
    if (prev !== undefined && frame.captureTimeNs > prev) {
      const dt = Number(frame.captureTimeNs - prev) / 1e6;
      if (dt < 500) this.framePeriodMs += (dt - this.framePeriodMs) * 0.05;
    }
    if (prev === undefined || frame.captureTimeNs > prev) this.lastCapture.set(frame.senderId, frame.captureTimeNs);
    q.push(frame);
    q.sort((a, b) => (a.captureTimeNs < b.captureTimeNs ? -1 : a.captureTimeNs > b.captureTimeNs ? 1 : 0));
    while (q.length > kMaxQueued) this.release(q.shift()!);
    this.observe(latencyMs, nowMs);
  }

  /** Takes an arrival latency (a mesh frame's, or an audio packet's: the delay must cover both). */
  observe(latencyMs: number, nowMs: number): void {
    this.arrivals.push({ atMs: nowMs, latencyMs });
    while (this.arrivals.length > 0 && this.arrivals[0]!.atMs < nowMs - kWindowMs) this.arrivals.shift();
    const sorted = this.arrivals.map((a) => a.latencyMs).sort((a, b) => a - b);
    const p90 = sorted[Math.min(sorted.length - 1, Math.floor(sorted.length * 0.9))] ?? 0;
    const target = Math.max(0, p90) + 2 * this.framePeriodMs;
    // Grow at once (a frame shown late stutters), shrink slowly.
    this.delayMs = target > this.delayMs ? target : this.delayMs + (target - this.delayMs) * 0.02;
  }

  /** The frames due now (relay clock `nowNs`), the newest due one per sender; older due ones are dropped. */
  take(nowNs: bigint): DecodedMeshFrame[] {
    const playoutNs = nowNs - BigInt(Math.round(this.delayMs * 1e6));
    const due: DecodedMeshFrame[] = [];
    for (const q of this.queues.values()) {
      let pick: DecodedMeshFrame | undefined;
      while (q.length > 0 && q[0]!.captureTimeNs <= playoutNs) {
        if (pick) {
          this.release(pick);
          this.skipped++;
        }
        pick = q.shift();
      }
      if (pick) due.push(pick);
    }
    return due;
  }

  clear(): void {
    for (const q of this.queues.values()) q.forEach((f) => this.release(f));
    this.queues.clear();
    this.lastCapture.clear();
    this.arrivals.length = 0;
  }

  private release(f: DecodedMeshFrame): void {
    f.image?.close();
  }
}
