// The map layer of the map modes (scanning, fleet maps): a set of nodes keyed by id whose meshes arrive as
// deltas. A scan's map update (protocol/map_update.ts) adds, replaces and removes block meshes keyed by
// their block key ("x,y,z"); a snapshot's start clears the map first. The group sits beside the people in
// the room (y-up) frame, placed by the map stream's T_room_rig.
import * as THREE from "three";
import type { DecodedBlock } from "../protocol/map_update";

export interface MapUpdateStats {
  added: number;
  replaced: number;
  removed: number;
  /** Removals of blocks the layer did not hold (a delta that crossed a snapshot). */
  missing: number;
}

export class MapLayer {
  /** Sits beside the people group in the scene, in the same (room, y-up) frame. */
  readonly group = new THREE.Group();
  private readonly nodes = new Map<string, THREE.Object3D>();
  private readonly versions = new Map<string, number>();
  /** One material for every block mesh (vertex colours; a plain one for blocks without). */
  private readonly coloured = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  private readonly plain = new THREE.MeshLambertMaterial({ color: 0xb8b0a8, side: THREE.DoubleSide });
  private triangleCount = 0;

  constructor() {
    this.group.name = "map";
    this.group.matrixAutoUpdate = false;
  }

  /** Places the map in the room: a three.js matrix of room ← map. */
  place(T_room_map: THREE.Matrix4): void {
    this.group.matrix.copy(T_room_map);
    this.group.matrixWorldNeedsUpdate = true;
  }

  /** Adds node `id`, or replaces its object (the old one's geometry, and materials not shared, are freed). */
  set(id: string, object: THREE.Object3D): void {
    this.remove(id);
    object.name ||= `map-${id}`;
    this.nodes.set(id, object);
    this.group.add(object);
    this.triangleCount += trianglesOf(object);
  }

  remove(id: string): boolean {
    const old = this.nodes.get(id);
    if (!old) return false;
    this.group.remove(old);
    this.triangleCount -= trianglesOf(old);
    old.traverse((o) => {
      const m = o as THREE.Mesh;
      if (m.isMesh) {
        m.geometry.dispose();
        for (const mat of Array.isArray(m.material) ? m.material : [m.material]) {
          if (mat !== this.coloured && mat !== this.plain) mat.dispose();
        }
      }
    });
    this.nodes.delete(id);
    this.versions.delete(id);
    return true;
  }

  get(id: string): THREE.Object3D | undefined {
    return this.nodes.get(id);
  }

  /** The version of block `id` as the last update gave it (undefined when the layer does not hold it). */
  version(id: string): number | undefined {
    return this.versions.get(id);
  }

  get size(): number {
    return this.nodes.size;
  }

  get triangles(): number {
    return this.triangleCount;
  }

  clear(): void {
    for (const id of [...this.nodes.keys()]) this.remove(id);
  }

  /** Applies one map update's blocks in order; `clear` (a snapshot's start) empties the layer first. */
  applyBlocks(blocks: DecodedBlock[], clear: boolean): MapUpdateStats {
    const stats: MapUpdateStats = { added: 0, replaced: 0, removed: 0, missing: 0 };
    if (clear) this.clear();
    for (const b of blocks) {
      if (b.op === "removed") {
        if (this.remove(b.id)) stats.removed++;
        else stats.missing++;
        continue;
      }
      const had = this.nodes.has(b.id);
      this.set(b.id, this.blockMesh(b));
      this.versions.set(b.id, b.version);
      if (had) stats.replaced++;
      else stats.added++;
    }
    return stats;
  }

  /** The map's bounds in the room frame, or null when it is empty. */
  bounds(): THREE.Box3 | null {
    if (this.nodes.size === 0) return null;
    this.group.updateMatrixWorld(true);
    const box = new THREE.Box3().setFromObject(this.group);
    return box.isEmpty() ? null : box;
  }

  private blockMesh(b: DecodedBlock): THREE.Mesh {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(b.positions ?? new Float32Array(0), 3));
    if (b.normals) g.setAttribute("normal", new THREE.BufferAttribute(b.normals, 3));
    if (b.colors) g.setAttribute("color", new THREE.BufferAttribute(b.colors, 3, true));
    g.setIndex(new THREE.BufferAttribute(b.indices ?? new Uint32Array(0), 1));
    g.computeBoundingSphere();
    const mesh = new THREE.Mesh(g, b.colors ? this.coloured : this.plain);
    mesh.name = `block-${b.id}`;
    mesh.matrixAutoUpdate = false;
    return mesh;
  }
}

function trianglesOf(o: THREE.Object3D): number {
  let n = 0;
  o.traverse((c) => {
    const m = c as THREE.Mesh;
    if (m.isMesh && m.geometry.index) n += m.geometry.index.count / 3;
  });
  return n;
}
