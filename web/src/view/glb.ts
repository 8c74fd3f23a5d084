// Saving the current frame: every person's mesh with its texture, as one binary glTF (GLB), y up. Loaded on
// first use (the exporter is not needed to watch).
import type * as THREE from "three";
import { GLTFExporter } from "three/examples/jsm/exporters/GLTFExporter.js";

export async function exportGlb(root: THREE.Object3D): Promise<Blob> {
  const exporter = new GLTFExporter();
  const result = await exporter.parseAsync(root, { binary: true, onlyVisible: true });
  if (!(result instanceof ArrayBuffer)) throw new Error("GLB export: the exporter returned JSON, not binary");
  return new Blob([result], { type: "model/gltf-binary" });
}
