// Reads the C++-written test vectors (tests/vectors, `telemesh write-vectors`) through their manifest.
import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import { join } from "node:path";

export const VECTOR_DIR = fileURLToPath(new URL("../../tests/vectors/", import.meta.url));

export interface ManifestEntry {
  name: string;
  kind: "json" | "mesh_frame" | "audio" | "recording" | "map_update" | "scan_state";
  file: string;
  corrupt: boolean;
  files: string[];
}

// eslint-disable-next-line @typescript-eslint/no-explicit-any
export type VectorDoc = Record<string, any>;

export function readBytes(file: string): Uint8Array {
  const b = readFileSync(join(VECTOR_DIR, file));
  return new Uint8Array(b.buffer, b.byteOffset, b.byteLength).slice();
}

export const manifest: { vectors: ManifestEntry[]; header_size: number } = JSON.parse(
  readFileSync(join(VECTOR_DIR, "manifest.json"), "utf8"),
);

export function vectorsOf(kind: ManifestEntry["kind"], corrupt = false): ManifestEntry[] {
  return manifest.vectors.filter((v) => v.kind === kind && v.corrupt === corrupt);
}

export function doc(name: string): VectorDoc {
  return JSON.parse(readFileSync(join(VECTOR_DIR, name + ".json"), "utf8"));
}

export function vector(name: string): { bytes: Uint8Array; doc: VectorDoc } {
  const d = doc(name);
  return { bytes: readBytes(d.file), doc: d };
}

/** An array file of a vector, as the typed array its suffix names. */
export function array(d: VectorDoc, key: string): Float32Array | Uint32Array | Uint8Array | null {
  const file: string | undefined = d.arrays?.[key];
  if (file === undefined) return null;
  const b = readBytes(file);
  if (file.endsWith(".f32")) return new Float32Array(b.buffer, b.byteOffset, b.byteLength / 4);
  if (file.endsWith(".u32")) return new Uint32Array(b.buffer, b.byteOffset, b.byteLength / 4);
  return b;
}

/** The largest |a[i] - b[i]| (Infinity when the lengths differ). */
export function maxAbsDiff(a: ArrayLike<number>, b: ArrayLike<number>): number {
  if (a.length !== b.length) return Infinity;
  let m = 0;
  for (let i = 0; i < a.length; ++i) m = Math.max(m, Math.abs(a[i] - b[i]));
  return m;
}

/** Re-stamps a message's checksum after a test changed its bytes (so the change reaches the decoder). */
export function restamp(message: Uint8Array, crc: (b: Uint8Array, seed?: number) => number): Uint8Array {
  const v = new DataView(message.buffer, message.byteOffset, message.byteLength);
  v.setUint32(36, crc(message.subarray(40), crc(message.subarray(0, 36))), true);
  return message;
}
