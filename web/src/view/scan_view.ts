// The scan's camera in the scene (scan mode): its frustum at the current pose (green while tracking,
// red when lost, amber when just relocalised) and the trajectory so far as a polyline, both in the map
// frame, placed in the room like the map (the scan stream's T_room_rig).
import * as THREE from "three";
import type { ScanState } from "../protocol/map_update";

const kColours = { ok: 0x4fd27a, lost: 0xe0503c, relocalised: 0xf0b429 } as const;

export class ScanView {
  readonly group = new THREE.Group();
  readonly frustum: THREE.LineSegments<THREE.BufferGeometry, THREE.LineBasicMaterial>;
  readonly trajectory: THREE.Line<THREE.BufferGeometry, THREE.LineBasicMaterial>;
  /** The frustum's depth in metres. */
  depthM = 0.35;
  state: ScanState | null = null;

  constructor() {
    this.group.name = "scan";
    this.group.matrixAutoUpdate = false;
    const fg = new THREE.BufferGeometry();
    fg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(16 * 3), 3));
    this.frustum = new THREE.LineSegments(fg, new THREE.LineBasicMaterial({ color: kColours.ok }));
    this.frustum.name = "scan-frustum";
    this.frustum.matrixAutoUpdate = false;
    this.frustum.frustumCulled = false;
    this.frustum.visible = false;
    const tg = new THREE.BufferGeometry();
    tg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(0), 3));
    this.trajectory = new THREE.Line(tg, new THREE.LineBasicMaterial({ color: 0x6ab0ff }));
    this.trajectory.name = "scan-trajectory";
    this.trajectory.frustumCulled = false;
    this.group.add(this.frustum, this.trajectory);
  }

  place(T_room_map: THREE.Matrix4): void {
    this.group.matrix.copy(T_room_map);
    this.group.matrixWorldNeedsUpdate = true;
  }

  show(s: ScanState): void {
    this.state = s;
    // The frustum: the camera centre to the four image corners at depthM, and the far rectangle.
    const d = this.depthM;
    const w = s.width || 640, h = s.height || 480;
    const fx = s.fx || w, fy = s.fy || w, cx = s.cx || w / 2, cy = s.cy || h / 2;
    const corners = [
      [0, 0],
      [w, 0],
      [w, h],
      [0, h],
    ].map(([u, v]) => [((u! - cx) / fx) * d, ((v! - cy) / fy) * d, d]);
    const p = this.frustum.geometry.getAttribute("position") as THREE.BufferAttribute;
    let k = 0;
    const put = (x: number, y: number, z: number) => p.setXYZ(k++, x, y, z);
    for (let i = 0; i < 4; ++i) {
      put(0, 0, 0);
      put(corners[i]![0]!, corners[i]![1]!, corners[i]![2]!);
      const n = corners[(i + 1) % 4]!;
      put(corners[i]![0]!, corners[i]![1]!, corners[i]![2]!);
      put(n[0]!, n[1]!, n[2]!);
    }
    p.needsUpdate = true;
    this.frustum.geometry.computeBoundingSphere();
    const T = s.T_world_cam;
    this.frustum.matrix.set(T[0]!, T[1]!, T[2]!, T[3]!, T[4]!, T[5]!, T[6]!, T[7]!, T[8]!, T[9]!, T[10]!, T[11]!, 0, 0, 0, 1);
    this.frustum.matrixWorldNeedsUpdate = true;
    this.frustum.material.color.setHex(kColours[s.tracking]);
    this.frustum.visible = true;
    const t = this.trajectory.geometry;
    t.setAttribute("position", new THREE.BufferAttribute(s.trajectory.slice(), 3));
    t.setDrawRange(0, s.trajectory.length / 3);
    t.computeBoundingSphere();
  }

  clear(): void {
    this.state = null;
    this.frustum.visible = false;
    this.trajectory.geometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(0), 3));
  }
}
