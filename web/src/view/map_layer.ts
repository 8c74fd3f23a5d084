// The map layer, reserved for the map modes (scanning and fleet maps): a set of nodes keyed by id whose
// meshes arrive as deltas. For now it only adds, replaces and removes meshes; decoding MapUpdate messages
// into these calls comes with the map modes.
import * as THREE from "three";

export class MapLayer {
  /** Sits beside the people group in the scene, in the same (room, y-up) frame. */
  readonly group = new THREE.Group();
  private readonly nodes = new Map<string, THREE.Object3D>();

  constructor() {
    this.group.name = "map";
  }

  /** Adds node `id`, or replaces its object (the old one's geometry and materials are freed). */
  set(id: string, object: THREE.Object3D): void {
    this.remove(id);
    object.name ||= `map-${id}`;
    this.nodes.set(id, object);
    this.group.add(object);
  }

  remove(id: string): boolean {
    const old = this.nodes.get(id);
    if (!old) return false;
    this.group.remove(old);
    old.traverse((o) => {
      const m = o as THREE.Mesh;
      if (m.isMesh) {
        m.geometry.dispose();
        for (const mat of Array.isArray(m.material) ? m.material : [m.material]) mat.dispose();
      }
    });
    this.nodes.delete(id);
    return true;
  }

  get(id: string): THREE.Object3D | undefined {
    return this.nodes.get(id);
  }

  get size(): number {
    return this.nodes.size;
  }

  clear(): void {
    for (const id of [...this.nodes.keys()]) this.remove(id);
  }
}
