// The people layer: one mesh per sender, placed in the room by its StreamInfo's T_room_rig, textured with
// the composed views texture (receiver-side UVs, top-left origin) or vertex colours. Geometry buffers are
// reused while a frame fits in them.
import * as THREE from "three";
import type { DecodedMeshFrame, StreamInfo } from "../protocol/types";

/** Row-major 4x4 (as StreamInfo carries it) into a three.js matrix (whose set() takes row-major too). */
export function matrixFromRowMajor(m: Float64Array): THREE.Matrix4 {
  const out = new THREE.Matrix4();
  if (m.length !== 16) return out;
  out.set(m[0]!, m[1]!, m[2]!, m[3]!, m[4]!, m[5]!, m[6]!, m[7]!, m[8]!, m[9]!, m[10]!, m[11]!, m[12]!, m[13]!, m[14]!, m[15]!);
  return out;
}

class SenderMesh {
  readonly node = new THREE.Group();
  readonly mesh: THREE.Mesh<THREE.BufferGeometry, THREE.MeshBasicMaterial | THREE.MeshStandardMaterial>;
  triangles = 0;
  private geometry = new THREE.BufferGeometry();
  private vertexCapacity = 0;
  private indexCapacity = 0;
  private texture: THREE.Texture | null = null;
  private readonly textured = new THREE.MeshBasicMaterial({ side: THREE.DoubleSide });
  private readonly coloured = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
  private readonly plain = new THREE.MeshStandardMaterial({ color: 0xb8b0a8, roughness: 0.8, side: THREE.DoubleSide });
  /** The last frame's arrays, kept for exporting it exactly. */
  last: DecodedMeshFrame | null = null;

  constructor(readonly senderId: number) {
    this.node.name = `sender-${senderId}`;
    this.node.matrixAutoUpdate = false;
    this.mesh = new THREE.Mesh(this.geometry, this.plain);
    this.mesh.name = `person-${senderId}`;
    this.mesh.frustumCulled = false;
    this.node.add(this.mesh);
  }

  place(info: StreamInfo): void {
    this.node.matrix.copy(matrixFromRowMajor(info.T_room_rig));
    this.node.matrixWorldNeedsUpdate = true;
  }

  show(frame: DecodedMeshFrame): void {
    const nv = frame.positions.length / 3;
    const ni = frame.indices.length;
    const wantUv = frame.uvs !== null && frame.image !== null;
    const wantColor = !wantUv && frame.colors !== null;
    const g = this.geometry;
    const layoutChanged = (g.getAttribute("uv") !== undefined) !== wantUv || (g.getAttribute("color") !== undefined) !== wantColor;
    if (nv > this.vertexCapacity || ni > this.indexCapacity || layoutChanged) {
      // Grow with headroom so the next frames (a person's size varies a little) fit.
      this.vertexCapacity = Math.max(nv, Math.ceil(this.vertexCapacity * 1.25), Math.ceil(nv * 1.25));
      this.indexCapacity = Math.max(ni, Math.ceil(this.indexCapacity * 1.25), Math.ceil(ni * 1.25));
      g.dispose();
      this.geometry = new THREE.BufferGeometry();
      this.geometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(this.vertexCapacity * 3), 3));
      this.geometry.setAttribute("normal", new THREE.BufferAttribute(new Float32Array(this.vertexCapacity * 3), 3));
      if (wantUv) this.geometry.setAttribute("uv", new THREE.BufferAttribute(new Float32Array(this.vertexCapacity * 2), 2));
      if (wantColor) this.geometry.setAttribute("color", new THREE.BufferAttribute(new Uint8Array(this.vertexCapacity * 3), 3, true));
      this.geometry.setIndex(new THREE.BufferAttribute(new Uint32Array(this.indexCapacity), 1));
      this.mesh.geometry = this.geometry;
    }
    const geo = this.geometry;
    const put = (name: string, data: ArrayLike<number> & { length: number }) => {
      const a = geo.getAttribute(name) as THREE.BufferAttribute;
      (a.array as Float32Array | Uint8Array).set(data as Float32Array);
      a.clearUpdateRanges();
      a.addUpdateRange(0, data.length);
      a.needsUpdate = true;
    };
    put("position", frame.positions);
    put("normal", frame.normals);
    if (wantUv) put("uv", frame.uvs!);
    if (wantColor) put("color", frame.colors!);
    const index = geo.getIndex()!;
    (index.array as Uint32Array).set(frame.indices);
    index.clearUpdateRanges();
    index.addUpdateRange(0, ni);
    index.needsUpdate = true;
    geo.setDrawRange(0, ni);
    geo.boundingSphere = null;
    geo.boundingBox = null;
    this.triangles = ni / 3;

    if (wantUv) {
      const image = frame.image!;
      const old = this.texture;
      const oldImage = old?.image as ImageBitmap | undefined;
      if (old && oldImage && oldImage.width === image.width && oldImage.height === image.height) {
        // Same size: the GPU texture is kept and only its pixels are replaced.
        oldImage.close();
        old.image = image;
        old.needsUpdate = true;
      } else {
        old?.dispose();
        (old?.image as ImageBitmap | undefined)?.close();
        const t = new THREE.Texture(image);
        t.flipY = false; // UVs have their origin at the texture's top-left
        t.colorSpace = THREE.SRGBColorSpace;
        t.generateMipmaps = false;
        t.minFilter = THREE.LinearFilter;
        t.needsUpdate = true;
        this.texture = t;
        this.textured.map = t;
        this.textured.needsUpdate = true;
      }
      this.mesh.material = this.textured;
    } else {
      frame.image?.close();
      this.mesh.material = wantColor ? this.coloured : this.plain;
    }
    this.last = frame;
  }

  /** A self-contained copy of the current mesh (exact sizes, its own texture) for export. */
  snapshot(): THREE.Mesh | null {
    const f = this.last;
    if (!f) return null;
    const g = new THREE.BufferGeometry();
    const nv = f.positions.length / 3;
    const src = this.geometry;
    const copy = (name: string, size: number, Ctor: Float32ArrayConstructor | Uint8ArrayConstructor, normalized = false) => {
      const a = src.getAttribute(name) as THREE.BufferAttribute | undefined;
      if (!a) return;
      g.setAttribute(name, new THREE.BufferAttribute(new Ctor((a.array as Float32Array).slice(0, nv * size)), size, normalized));
    };
    copy("position", 3, Float32Array);
    copy("normal", 3, Float32Array);
    copy("uv", 2, Float32Array);
    copy("color", 3, Uint8Array, true);
    g.setIndex(new THREE.BufferAttribute((src.getIndex()!.array as Uint32Array).slice(0, this.triangles * 3), 1));
    let material: THREE.Material;
    if (this.mesh.material === this.textured && this.texture) {
      // The exporter reads the picture later; a canvas copy outlives the next frame's bitmap swap.
      const bitmap = this.texture.image as ImageBitmap;
      const canvas = document.createElement("canvas");
      canvas.width = bitmap.width;
      canvas.height = bitmap.height;
      canvas.getContext("2d")!.drawImage(bitmap, 0, 0);
      const t = new THREE.CanvasTexture(canvas);
      t.flipY = false;
      t.colorSpace = THREE.SRGBColorSpace;
      material = new THREE.MeshBasicMaterial({ map: t, side: THREE.DoubleSide });
    } else {
      material = (this.mesh.material as THREE.Material).clone();
    }
    const out = new THREE.Mesh(g, material);
    out.name = this.mesh.name;
    return out;
  }

  dispose(): void {
    this.geometry.dispose();
    this.texture?.dispose();
    this.textured.dispose();
    this.coloured.dispose();
    this.plain.dispose();
  }
}

export class PeopleLayer {
  /** Everyone, in the room frame turned so that the senders' z-up world stands upright in three.js's y-up. */
  readonly group = new THREE.Group();
  private readonly senders = new Map<number, SenderMesh>();
  private readonly poses = new Map<number, StreamInfo>();

  constructor() {
    this.group.name = "people";
    this.group.rotation.x = -Math.PI / 2; // (x, y, z) z-up -> (x, z, -y): the floor z = 0 becomes y = 0
  }

  setInfo(info: StreamInfo): void {
    if (info.kind !== "mesh") return;
    this.poses.set(info.senderId, info);
    this.senders.get(info.senderId)?.place(info);
  }

  show(frame: DecodedMeshFrame): void {
    let s = this.senders.get(frame.senderId);
    if (!s) {
      s = new SenderMesh(frame.senderId);
      const info = this.poses.get(frame.senderId);
      if (info) s.place(info);
      this.senders.set(frame.senderId, s);
      this.group.add(s.node);
    }
    s.show(frame);
  }

  get triangles(): number {
    let n = 0;
    for (const s of this.senders.values()) n += s.triangles;
    return n;
  }

  get count(): number {
    return [...this.senders.values()].filter((s) => s.last !== null).length;
  }

  /** The people's bounds in the scene (world) frame, or null before the first frame. */
  bounds(): THREE.Box3 | null {
    if (this.count === 0) return null;
    this.group.updateMatrixWorld(true);
    const box = new THREE.Box3();
    for (const s of this.senders.values()) {
      const p = s.last?.positions;
      if (!p) continue;
      const v = new THREE.Vector3();
      const m = s.mesh.matrixWorld;
      // Every 7th vertex is plenty for framing the camera.
      for (let i = 0; i < p.length; i += 21) box.expandByPoint(v.set(p[i]!, p[i + 1]!, p[i + 2]!).applyMatrix4(m));
    }
    return box.isEmpty() ? null : box;
  }

  /** The current frame of everyone as a standalone group (for GLB export). */
  snapshot(): THREE.Group {
    const out = new THREE.Group();
    out.name = "people";
    out.rotation.copy(this.group.rotation);
    for (const s of this.senders.values()) {
      const m = s.snapshot();
      if (!m) continue;
      const node = new THREE.Group();
      node.name = s.node.name;
      node.matrixAutoUpdate = false;
      node.matrix.copy(s.node.matrix);
      node.matrix.decompose(node.position, node.quaternion, node.scale);
      node.add(m);
      out.add(node);
    }
    return out;
  }

  clear(): void {
    for (const s of this.senders.values()) {
      this.group.remove(s.node);
      s.dispose();
    }
    this.senders.clear();
    this.poses.clear();
  }
}
