// The page's side of the decode worker, shared by the live room client and the clip player. One frame is
// in the worker at a time; while it is busy, each stream keeps at most one queued frame and a newer one
// replaces it (latest wins: every frame is a keyframe, so the skipped one is simply counted as dropped).
import type { DecodedMeshFrame, StreamInfo } from "../protocol/types";

export type WorkerRequest =
  | { kind: "info"; key: string; info: StreamInfo }
  | { kind: "frame"; key: string; id: number; message: ArrayBuffer };

export type WorkerReply =
  | { kind: "frame"; id: number; frame: DecodedMeshFrame; decodeMs: number; textureMs: number }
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
