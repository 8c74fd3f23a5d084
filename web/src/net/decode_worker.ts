// The decode worker: turns mesh-frame wire messages into DecodedMeshFrames off the page's thread and
// composes each views frame's texture (its JPEG crops drawn at their rectangles, black elsewhere) into
// one ImageBitmap. Results go back with their buffers transferred, not copied.
/// <reference lib="webworker" />
import "../protocol/draco_browser";
import { decodeMeshFrame } from "../protocol/frame";
import { decodeMapUpdate, type DecodedMapUpdate } from "../protocol/map_update";
import type { DecodedMeshFrame, StreamInfo } from "../protocol/types";
import type { WorkerReply, WorkerRequest } from "./frame_decoder";

const scope = self as unknown as DedicatedWorkerGlobalScope;
const infos = new Map<string, StreamInfo>();
let canvas: OffscreenCanvas | null = null;

async function composeTexture(frame: DecodedMeshFrame): Promise<ImageBitmap | null> {
  const t = frame.texture;
  if (!t || t.regions.length === 0) return null;
  if (!canvas || canvas.width !== t.width || canvas.height !== t.height) {
    canvas = new OffscreenCanvas(t.width, t.height);
  }
  const ctx = canvas.getContext("2d");
  if (!ctx) throw new Error("decode worker: no 2d context for the texture");
  ctx.fillStyle = "#000";
  ctx.fillRect(0, 0, t.width, t.height);
  const bitmaps = await Promise.all(
    t.regions.map((r) => createImageBitmap(new Blob([r.jpeg as BlobPart], { type: "image/jpeg" }))),
  );
  t.regions.forEach((r, i) => {
    ctx.drawImage(bitmaps[i]!, r.x, r.y, r.width, r.height);
    bitmaps[i]!.close();
  });
  return canvas.transferToImageBitmap();
}

function transferables(frame: DecodedMeshFrame): Transferable[] {
  // Arrays may be views of one buffer: each buffer is listed once.
  const buffers = new Set<ArrayBuffer>();
  for (const a of [frame.positions, frame.indices, frame.normals, frame.colors, frame.sourceCamera, frame.uvs]) {
    if (a && a.buffer instanceof ArrayBuffer) buffers.add(a.buffer);
  }
  const list: Transferable[] = [...buffers];
  if (frame.image) list.push(frame.image);
  return list;
}

function mapTransferables(u: DecodedMapUpdate): Transferable[] {
  const buffers = new Set<ArrayBuffer>();
  for (const b of u.blocks) {
    for (const a of [b.positions, b.indices, b.normals, b.colors]) if (a && a.buffer instanceof ArrayBuffer) buffers.add(a.buffer);
  }
  return [...buffers];
}

// Map updates are decoded one after another (their replies keep their order: decoding awaits).
let mapChain: Promise<void> = Promise.resolve();

scope.onmessage = async (e: MessageEvent<WorkerRequest>) => {
  const req = e.data;
  if (req.kind === "info") {
    infos.set(req.key, req.info);
    return;
  }
  if (req.kind === "map") {
    mapChain = mapChain.then(async () => {
      const t0 = performance.now();
      try {
        const update = await decodeMapUpdate(new Uint8Array(req.payload));
        const reply: WorkerReply = { kind: "map", id: req.id, update, decodeMs: performance.now() - t0 };
        scope.postMessage(reply, mapTransferables(update));
      } catch (err) {
        const reply: WorkerReply = { kind: "error", id: req.id, message: err instanceof Error ? err.message : String(err) };
        scope.postMessage(reply);
      }
    });
    return;
  }
  const t0 = performance.now();
  try {
    const info = infos.get(req.key);
    if (!info) throw new Error(`mesh frame of stream ${req.key} arrived before its stream info`);
    const frame = await decodeMeshFrame(new Uint8Array(req.message), info, { allowDraco: true });
    const t1 = performance.now();
    frame.image = await composeTexture(frame);
    const t2 = performance.now();
    // The JPEG crops are composed; the page needs only the texture's size.
    if (frame.texture) frame.texture = { width: frame.texture.width, height: frame.texture.height, regions: [] };
    const reply: WorkerReply = { kind: "frame", id: req.id, frame, decodeMs: t1 - t0, textureMs: t2 - t1 };
    scope.postMessage(reply, transferables(frame));
  } catch (err) {
    const reply: WorkerReply = { kind: "error", id: req.id, message: err instanceof Error ? err.message : String(err) };
    scope.postMessage(reply);
  }
};
