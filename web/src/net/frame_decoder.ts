// The page's side of the decode worker, shared by the live room client and the clip player. One frame is
// in the worker at a time; while it is busy, each stream keeps at most one queued frame and a newer one
// replaces it (latest wins: every frame is a keyframe, so the skipped one is simply counted as dropped).
import type { DecodedMapUpdate } from "../protocol/map_update";
import type { DecodedMeshFrame, StreamInfo } from "../protocol/types";

export type WorkerRequest =
  | { kind: "info"; key: string; info: StreamInfo }
  | { kind: "frame"; key: string; id: number; message: ArrayBuffer }
  | { kind: "map"; id: number; payload: ArrayBuffer };

export type WorkerReply =
  | { kind: "frame"; id: number; frame: DecodedMeshFrame; decodeMs: number; textureMs: number }
  | { kind: "map"; id: number; update: DecodedMapUpdate; decodeMs: number }
  | { kind: "error"; id: number; message: string };

export function streamKey(senderId: number, streamId: number): string {
  return `${senderId}/${streamId}`;
}

export interface DecodeStats {
  /** Frames a newer one replaced before the worker took them. */
  dropped: number;
  /** Time the worker took per frame, smoothed (ms): geometry and UVs, and composing the texture. */
  decodeMs: number;
  textureMs: number;
}

export class FrameDecoder implements DecodeStats {
  dropped = 0;
  decodeMs = 0;
  textureMs = 0;
  private readonly worker: Worker;
  private readonly queued = new Map<string, ArrayBuffer>();
  private busy = false;
  private nextId = 1;
  private closed = false;

  constructor(
    private readonly onFrame: (frame: DecodedMeshFrame) => void,
    private readonly onError: (message: string) => void,
  ) {
    this.worker = new Worker(new URL("./decode_worker.ts", import.meta.url), { type: "module" });
    this.worker.onmessage = (e: MessageEvent<WorkerReply>) => {
      if (e.data.kind === "map") return; // a MapDecoder's worker; not this one
      this.busy = false;
      if (!this.closed) {
        if (e.data.kind === "frame") {
          const k = this.decodeMs === 0 ? 1 : 0.1;
          this.decodeMs += (e.data.decodeMs - this.decodeMs) * k;
          this.textureMs += (e.data.textureMs - this.textureMs) * k;
          this.onFrame(e.data.frame);
        }
        else this.onError(e.data.message);
      }
      this.pump();
    };
    this.worker.onerror = (e) => {
      this.busy = false;
      this.onError(`decode worker: ${e.message || "failed to start"}`);
    };
  }

  setInfo(info: StreamInfo): void {
    const req: WorkerRequest = { kind: "info", key: streamKey(info.senderId, info.streamId), info };
    this.worker.postMessage(req);
  }

  /** Queues one mesh-frame wire message; its buffer is transferred to the worker (the caller gives it up). */
  push(senderId: number, streamId: number, message: ArrayBuffer): void {
    const key = streamKey(senderId, streamId);
    if (this.queued.has(key)) this.dropped++;
    // Map order is insertion order: re-inserting sends a busy stream to the back, so streams take turns.
    this.queued.delete(key);
    this.queued.set(key, message);
    this.pump();
  }

  close(): void {
    this.closed = true;
    this.queued.clear();
    this.worker.terminate();
  }

  private pump(): void {
    if (this.busy || this.closed) return;
    const first = this.queued.entries().next();
    if (first.done) return;
    const [key, message] = first.value;
    this.queued.delete(key);
    this.busy = true;
    const req: WorkerRequest = { kind: "frame", key, id: this.nextId++, message };
    this.worker.postMessage(req, [message]);
  }
}

/**
 * Map updates (reliable, in order: none may be skipped) decoded in a worker of their own, so that a large
 * snapshot does not hold up mesh frames. Replies come back in the order the updates went in.
 */
export class MapDecoder {
  decodeMs = 0;
  /** Updates sent to the worker and not yet back. */
  pending = 0;
  private readonly worker: Worker;
  private readonly meta = new Map<number, unknown>();
  private nextId = 1;
  private closed = false;

  constructor(
    private readonly onUpdate: (update: DecodedMapUpdate, meta: unknown) => void,
    private readonly onError: (message: string) => void,
  ) {
    this.worker = new Worker(new URL("./decode_worker.ts", import.meta.url), { type: "module" });
    this.worker.onmessage = (e: MessageEvent<WorkerReply>) => {
      const r = e.data;
      const meta = this.meta.get(r.id);
      this.meta.delete(r.id);
      this.pending--;
      if (this.closed) return;
      if (r.kind === "map") {
        this.decodeMs += (r.decodeMs - this.decodeMs) * (this.decodeMs === 0 ? 1 : 0.1);
        this.onUpdate(r.update, meta);
      } else if (r.kind === "error") {
        this.onError(r.message);
      }
    };
    this.worker.onerror = (e) => this.onError(`map decode worker: ${e.message || "failed to start"}`);
  }

  /** Queues a map-update payload (copied); `meta` comes back with its result. */
  push(payload: Uint8Array, meta: unknown): void {
    const id = this.nextId++;
    this.meta.set(id, meta);
    this.pending++;
    const copy = payload.slice().buffer;
    const req: WorkerRequest = { kind: "map", id, payload: copy };
    this.worker.postMessage(req, [copy]);
  }

  close(): void {
    this.closed = true;
    this.worker.terminate();
  }
}
