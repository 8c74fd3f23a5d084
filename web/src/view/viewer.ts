// The scene and its display modes. `3d`: an orbitable room with a floor grid and lights. `hologram-pyramid`:
// four views (front, right, back, left) on black around a black centre, each turned to face its side of a
// Pepper's-ghost prism. `hologram-z`: one mirrored view filling the display, for a Z-shaped reflector.
// `xr`: the same scene in a WebXR session.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { MapLayer } from "./map_layer";
import { PeopleLayer } from "./people";
import { ScanView } from "./scan_view";

export type Mode = "3d" | "hologram-pyramid" | "hologram-z" | "xr";
export const MODES: Mode[] = ["3d", "hologram-pyramid", "hologram-z", "xr"];

/** A rectangle in CSS pixels, origin top-left. */
export interface Rect {
  x: number;
  y: number;
  width: number;
  height: number;
}

export interface PyramidLayout {
  /** Each view's side, as a fraction of the display's shorter side. */
  size: number;
  /** Distance of each view's centre from the display's centre, same unit. */
  distance: number;
}

// The four sides of the prism: where the view sits on the screen (a unit direction, y down), the camera's
// azimuth about the person (0: in front), and the turn of the picture so that its top points outward.
const kSides = [
  { name: "front", dx: 0, dy: 1, azimuth: 0, turn: Math.PI },
  { name: "right", dx: 1, dy: 0, azimuth: Math.PI / 2, turn: -Math.PI / 2 },
  { name: "back", dx: 0, dy: -1, azimuth: Math.PI, turn: 0 },
  { name: "left", dx: -1, dy: 0, azimuth: -Math.PI / 2, turn: Math.PI / 2 },
] as const;

const kDefaultTarget = new THREE.Vector3(0, 0.9, 0);

/**
 * The WebGL implementation's name, and whether it rasterizes on the CPU (SwiftShader, llvmpipe): a probe
 * context, released at once. A software renderer pays for every pixel and every multisample on the CPU
 * the stream's decoding also needs, so the viewer then draws without multisampling at one pixel per CSS px.
 */
export function probeRenderer(): { name: string; software: boolean } {
  const canvas = document.createElement("canvas");
  const gl = (canvas.getContext("webgl2") ?? canvas.getContext("webgl")) as WebGLRenderingContext | null;
  if (!gl) return { name: "none", software: false };
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return { name, software: /swiftshader|llvmpipe|softpipe|software/i.test(name) };
}

export class Viewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera = new THREE.PerspectiveCamera(35, 1, 0.05, 100);
  readonly controls: OrbitControls;
  readonly people = new PeopleLayer();
  readonly map = new MapLayer();
  /** The scan's camera: frustum and trajectory (scan mode). */
  readonly scan = new ScanView();
  /** Bird's-eye view: a top-down orthographic camera over the map (scan mode), panned and zoomed. */
  readonly topCamera = new THREE.OrthographicCamera(-5, 5, 5, -5, 0.05, 200);
  readonly topControls: OrbitControls;
  birdsEye = false;
  /** The floor's fog in the 3d mode (off in scan mode: a scanned room is larger than the fog's reach). */
  fogEnabled = true;
  /** People and map together; moved in front of the viewer in an XR session. */
  readonly content = new THREE.Group();
  mode: Mode = "3d";
  pyramid: PyramidLayout = { size: 0.32, distance: 0.34 };
  /** Mirror the hologram views (a reflector flips the picture; this flips it back). */
  mirror = true;
  /** While paused, the hologram framing holds still too. */
  paused = false;
  private readonly floor = new THREE.Group();
  private readonly holoCamera = new THREE.PerspectiveCamera(30, 1, 0.05, 100);
  private readonly background = new THREE.Color(0x1c2026);
  private readonly black = new THREE.Color(0x000000);
  // The floor fades into the background instead of ending at an edge.
  private readonly fog = new THREE.Fog(0x1c2026, 6, 13);
  /** Smoothed centre and height of the people, for the hologram cameras. */
  private readonly holoCentre = kDefaultTarget.clone();
  private holoHeight = 1.9;
  private lastBoundsMs = 0;
  // Rendering only when something changed keeps a software-rendered or battery-powered viewer light.
  private dirty = true;

  /** The WebGL implementation, and whether it draws on the CPU (see probeRenderer). */
  readonly gpu = probeRenderer();
  /** What a CPU renderer leaves out, for the stats overlay ("" with a GPU). */
  readonly renderNote: string = "";

  /**
   * `pixelRatio`: drawing-buffer pixels per CSS pixel (default: the display's, at most 2; 0.75 on a software
   * renderer). `floor`: the floor's disc under the grid (default: on, off on a software renderer).
   */
  constructor(readonly container: HTMLElement, options: { pixelRatio?: number; floor?: boolean } = {}) {
    const soft = this.gpu.software;
    this.renderer = new THREE.WebGLRenderer({ antialias: !soft });
    const ratio = options.pixelRatio ?? (soft ? 0.75 : Math.min(window.devicePixelRatio, 2));
    this.renderer.setPixelRatio(ratio);
    const withFloor = options.floor ?? !soft;
    if (soft) {
      const lighter = ["no antialiasing", ...(ratio < 1 ? [`${ratio}x resolution`] : []), ...(withFloor ? [] : ["no floor"])];
      this.renderNote = `on the CPU (no GPU): ${lighter.join(", ")}`;
    }
    container.appendChild(this.renderer.domElement);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.controls.addEventListener("change", () => this.invalidate());
    this.resetCamera();
    this.topControls = new OrbitControls(this.topCamera, this.renderer.domElement);
    this.topControls.enableRotate = false;
    this.topControls.screenSpacePanning = true;
    this.topControls.enabled = false;
    this.topControls.addEventListener("change", () => this.invalidate());

    this.scene.background = this.background;
    this.scene.fog = this.fog;
    this.scene.add(new THREE.HemisphereLight(0xf4f1ea, 0x3a3530, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(2, 4, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(24, 48, 0x5a6270, 0x363c46);
    this.floor.add(grid);
    const disc = new THREE.Mesh(
      new THREE.CircleGeometry(12, 64),
      // Unlit: a flat matte floor under these lights is one colour anyway, and costs no lighting per pixel.
      new THREE.MeshBasicMaterial({ color: 0x262b33 }),
    );
    disc.rotation.x = -Math.PI / 2;
    disc.position.y = -0.002;
    // On a CPU renderer the disc's pixels cost as much as the person's: the grid alone marks the floor.
    if (withFloor) this.floor.add(disc);
    this.scene.add(this.floor);
    this.content.add(this.people.group, this.map.group, this.scan.group);
    this.scene.add(this.content);
    this.resize();
    window.addEventListener("resize", () => this.resize());
  }

  /** The default view: a standing person at the room's origin, whole and centred. */
  resetCamera(): void {
    this.camera.position.set(0, 1.15, 3.6);
    this.controls.target.copy(kDefaultTarget);
    this.controls.update();
  }

  /** Frames everyone in view (the "fit" button). */
  fitCamera(): void {
    this.invalidate();
    if (this.birdsEye) return this.fitTop();
    const box = this.people.bounds() ?? this.map.bounds();
    if (!box) return this.resetCamera();
    // The bounds' sphere fits in the narrower of the two fields of view at this distance.
    const sphere = box.getBoundingSphere(new THREE.Sphere());
    const centre = sphere.center;
    const halfV = THREE.MathUtils.degToRad(this.camera.fov / 2);
    const halfH = Math.atan(Math.tan(halfV) * this.camera.aspect);
    const dist = (sphere.radius * 1.05) / Math.sin(Math.min(halfV, halfH));
    const dir = this.camera.position.clone().sub(this.controls.target).normalize();
    this.controls.target.copy(centre);
    this.camera.position.copy(centre).addScaledVector(dir, dist);
    this.controls.update();
  }

  /** Switches the bird's-eye view on or off (the orbit camera keeps its place meanwhile). */
  setBirdsEye(on: boolean): void {
    this.birdsEye = on;
    this.controls.enabled = !on && this.mode !== "hologram-pyramid" && this.mode !== "hologram-z";
    this.topControls.enabled = on;
    if (on) this.fitTop();
    this.invalidate();
  }

  /** Frames the map (or the scan's trajectory, or the room's centre) from straight above. */
  fitTop(): void {
    const box = this.map.bounds() ?? new THREE.Box3(new THREE.Vector3(-2, 0, -2), new THREE.Vector3(2, 2, 2));
    const c = box.getCenter(new THREE.Vector3());
    const s = box.getSize(new THREE.Vector3());
    const half = Math.max(s.x, s.z, 1) * 0.55;
    const aspect = this.camera.aspect || 1;
    const cam = this.topCamera;
    cam.left = -half * aspect;
    cam.right = half * aspect;
    cam.top = half;
    cam.bottom = -half;
    cam.zoom = 1;
    cam.position.set(c.x, box.max.y + 20, c.z);
    cam.up.set(0, 0, -1); // the room's -z at the top of the screen
    this.topControls.target.set(c.x, c.y, c.z);
    cam.lookAt(c.x, c.y, c.z);
    cam.updateProjectionMatrix();
    this.topControls.update();
    this.invalidate();
  }

  /** Asks for a render on the next frame (new meshes, changed settings). */
  invalidate(): void {
    this.dirty = true;
  }

  setMode(mode: Mode): void {
    this.mode = mode;
    this.invalidate();
    const holo = mode === "hologram-pyramid" || mode === "hologram-z";
    this.floor.visible = !holo;
    this.scene.background = holo ? this.black : this.background;
    this.scene.fog = holo ? null : this.fog;
    this.controls.enabled = !holo && !this.birdsEye;
  }

  resize(): void {
    const w = this.container.clientWidth || window.innerWidth;
    const h = this.container.clientHeight || window.innerHeight;
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    if (this.birdsEye) this.fitTop();
    this.invalidate();
  }

  get size(): { width: number; height: number } {
    const s = this.renderer.getSize(new THREE.Vector2());
    return { width: s.x, height: s.y };
  }

  /** The pyramid's four view rectangles (CSS px), in the order front, right, back, left. */
  pyramidViews(): (Rect & { name: string })[] {
    const { width, height } = this.size;
    const unit = Math.min(width, height);
    const side = this.pyramid.size * unit;
    const d = this.pyramid.distance * unit;
    return kSides.map((s) => ({
      name: s.name,
      x: width / 2 + s.dx * d - side / 2,
      y: height / 2 + s.dy * d - side / 2,
      width: side,
      height: side,
    }));
  }

  /** Where the people appear on screen in the 3d mode (CSS px), or null when nobody is in view. */
  peopleRect(): Rect | null {
    const box = this.people.bounds();
    if (!box) return null;
    const { width, height } = this.size;
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    const v = new THREE.Vector3();
    for (let i = 0; i < 8; ++i) {
      v.set(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y, i & 4 ? box.max.z : box.min.z);
      v.project(this.camera);
      const x = ((v.x + 1) / 2) * width;
      const y = ((1 - v.y) / 2) * height;
      x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
    }
    x0 = Math.max(0, x0); y0 = Math.max(0, y0); x1 = Math.min(width, x1); y1 = Math.min(height, y1);
    if (x1 <= x0 || y1 <= y0) return null;
    return { x: x0, y: y0, width: x1 - x0, height: y1 - y0 };
  }

  /** Called every animation frame: renders when the view or the content changed since the last render. */
  render(nowMs: number): void {
    if (this.renderer.xr.isPresenting) {
      this.renderer.render(this.scene, this.camera);
      return;
    }
    const holo = this.mode === "hologram-pyramid" || this.mode === "hologram-z";
    if (holo) this.updateHoloFraming(nowMs);
    else if (this.birdsEye) this.topControls.update();
    else this.controls.update(); // damping moves the camera on after a drag; "change" marks it dirty
    if (!this.dirty) return;
    this.dirty = false;
    if (holo) {
      if (this.mode === "hologram-pyramid") this.renderPyramid();
      else this.renderZ();
      return;
    }
    const { width, height } = this.size;
    this.renderer.setScissorTest(false);
    this.renderer.setViewport(0, 0, width, height);
    if (this.birdsEye || !this.fogEnabled) {
      // From far above (or across a scanned room) the fog would hide the map.
      const fog = this.scene.fog;
      this.scene.fog = null;
      this.renderer.render(this.scene, this.birdsEye ? this.topCamera : this.camera);
      this.scene.fog = fog;
    } else {
      this.renderer.render(this.scene, this.camera);
    }
  }

  private updateHoloFraming(nowMs: number): void {
    if (this.paused || nowMs - this.lastBoundsMs < 500) return;
    this.lastBoundsMs = nowMs;
    const box = this.people.bounds();
    if (!box) return;
    const c = box.getCenter(new THREE.Vector3());
    const s = box.getSize(new THREE.Vector3());
    // Slow changes: a waving arm should not make the picture breathe.
    const k = this.holoHeight === 1.9 && this.holoCentre.equals(kDefaultTarget) ? 1 : 0.2;
    this.holoCentre.lerp(c, k);
    this.holoHeight += (Math.max(s.y, s.x, s.z, 0.3) - this.holoHeight) * k;
    this.invalidate();
  }

  /** Aims the hologram camera from `azimuth`, fitting the people's height into a view of `aspect`. */
  private aimHolo(azimuth: number, aspect: number, turn: number, mirror: boolean): void {
    const cam = this.holoCamera;
    cam.aspect = aspect;
    const half = THREE.MathUtils.degToRad(cam.fov / 2);
    const fitH = (this.holoHeight * 0.55) / Math.tan(half);
    const fitW = (this.holoHeight * 0.35) / (Math.tan(half) * aspect);
    const dist = Math.max(fitH, fitW) + this.holoHeight * 0.3;
    cam.position.set(
      this.holoCentre.x + Math.sin(azimuth) * dist,
      this.holoCentre.y,
      this.holoCentre.z + Math.cos(azimuth) * dist,
    );
    cam.up.set(0, 1, 0);
    cam.lookAt(this.holoCentre);
    cam.updateMatrixWorld();
    cam.updateProjectionMatrix();
    // Turn and mirror the picture in clip space: P' = R(turn) · M · P.
    const post = new THREE.Matrix4().makeRotationZ(turn);
    if (mirror) post.multiply(new THREE.Matrix4().makeScale(-1, 1, 1));
    cam.projectionMatrix.premultiply(post);
    cam.projectionMatrixInverse.copy(cam.projectionMatrix).invert();
  }

  private clearBlack(): void {
    const { width, height } = this.size;
    this.renderer.setScissorTest(false);
    this.renderer.setViewport(0, 0, width, height);
    this.renderer.setClearColor(0x000000, 1);
    this.renderer.clear();
  }

  private renderPyramid(): void {
    this.clearBlack();
    const { height } = this.size;
    this.renderer.setScissorTest(true);
    kSides.forEach((side, i) => {
      const r = this.pyramidViews()[i]!;
      const y = height - r.y - r.height; // three.js viewports start at the bottom-left
      this.renderer.setViewport(r.x, y, r.width, r.height);
      this.renderer.setScissor(r.x, y, r.width, r.height);
      this.aimHolo(side.azimuth, 1, side.turn, this.mirror);
      this.renderer.render(this.scene, this.holoCamera);
    });
    this.renderer.setScissorTest(false);
  }

  private renderZ(): void {
    this.clearBlack();
    const { width, height } = this.size;
    this.aimHolo(0, width / height, 0, this.mirror);
    this.renderer.render(this.scene, this.holoCamera);
  }
}
