import * as THREE from "three";
import { describe, expect, it } from "vitest";
import { decodeMapNode } from "../src/protocol/map_node";
import {
  FleetCamera, FleetView, overviewLayout, overviewPick, overviewToCanvas, overviewToEnu, RobotTrack, T_room_enu,
} from "../src/view/fleet_view";
import { flatNode, removedNode } from "./fleet_payloads";

const node = async (ix: number, iy: number, version: number) => decodeMapNode(flatNode(ix, iy, version));

describe("FleetView keeps the newest version of every node", () => {
  it("adds, replaces with newer versions, skips stale ones, removes when flagged", async () => {
    const view = new FleetView(async () => null);
    expect(view.applyNode(await node(0, 0, 1), 0)).toBe("added");
    expect(view.applyNode(await node(1, 0, 1), 0)).toBe("added");
    expect([view.nodeCount, view.points, view.triangles]).toEqual([2, 6, 16]);
    const first = view.object(0, 0);
    expect(view.applyNode(await node(0, 0, 3), 10)).toBe("replaced");
    expect(view.object(0, 0)).not.toBe(first);
    expect(view.version(0, 0)).toBe(3);
    expect(view.applyNode(await node(0, 0, 2), 20)).toBe("stale");
    expect(view.applyNode(await node(0, 0, 3), 20)).toBe("stale");
    expect(view.version(0, 0)).toBe(3);
    expect(view.applyNode(await decodeMapNode(removedNode(0, 0, 2)), 30)).toBe("stale");
    expect(view.applyNode(await decodeMapNode(removedNode(0, 0, 4)), 30)).toBe("removed");
    expect(view.applyNode(await decodeMapNode(removedNode(5, 5, 1)), 30)).toBe("missing");
    expect([view.nodeCount, view.points, view.triangles]).toEqual([1, 3, 8]);
    expect(view.enu.children.filter((c) => c.name.startsWith("node-")).map((c) => c.name)).toEqual(["node-1_0"]);
    const c = view.counters;
    expect([c.added, c.replaced, c.removed, c.stale, c.missing, c.nodeUpdates]).toEqual([2, 1, 1, 3, 1, 4]);
  });

  it("a snapshot start drops every node first; the node sits in its cell, ENU turned to the room's y-up", async () => {
    const view = new FleetView(async () => null);
    view.applyNode(await node(0, 0, 5), 0);
    view.applyNode(await node(3, 0, 1), 0);
    expect(view.applyNode(await node(2, -1, 1), 0, true)).toBe("added");
    expect(view.nodeCount).toBe(1);
    expect(view.counters.snapshots).toBe(1);
    // Node (2, -1) of 12.7 m at origin_z 100: its mesh spans x 25.4..38.1, y -12.7..0 (ENU), z = 100.
    view.group.updateMatrixWorld(true);
    const box = new THREE.Box3().setFromObject(view.group);
    expect(box.min.x).toBeCloseTo(25.4, 4);
    expect(box.max.x).toBeCloseTo(38.1, 4);
    expect(box.min.y).toBeCloseTo(100, 4); // ENU up is the room's y
    expect(box.min.z).toBeCloseTo(0, 4); // ENU north is the room's -z
    expect(box.max.z).toBeCloseTo(12.7, 4);
    expect(view.nodeCentre(2, -1)!.toArray().map((v) => Math.round(v * 100) / 100)).toEqual([31.75, 100, 6.35]);
    expect(new THREE.Vector3(0, 0, 1).applyMatrix4(T_room_enu).toArray()).toEqual([0, 1, 0]);
  });

  it("textures the ground when the node's picture is decoded, unless the node was replaced meanwhile", async () => {
    const pending: ((t: THREE.Texture) => void)[] = [];
    const view = new FleetView(() => new Promise((resolve) => pending.push(resolve)));
    view.applyNode(await node(0, 0, 1), 0);
    view.applyNode(await node(1, 1, 1), 0);
    view.applyNode(await node(1, 1, 2), 0); // replaces before its first picture came
    expect(pending.length).toBe(3);
    const textures = pending.map(() => new THREE.Texture());
    let disposed = 0;
    textures[1]!.addEventListener("dispose", () => disposed++);
    pending.forEach((resolve, i) => resolve(textures[i]!));
    await new Promise((r) => setTimeout(r, 0));
    const ground = (ix: number, iy: number) => view.object(ix, iy)!.getObjectByName("ground") as THREE.Mesh;
    expect((ground(0, 0).material as THREE.MeshBasicMaterial).map).toBe(textures[0]);
    expect((ground(1, 1).material as THREE.MeshBasicMaterial).map).toBe(textures[2]);
    expect(disposed).toBe(1);
    expect(view.nodeList().every((n) => n.textured)).toBe(true);
  });
});

describe("robots move smoothly between their states", () => {
  it("a track interpolates between 5 Hz states and keeps up with them", () => {
    const track = new RobotTrack(1, 0.4);
    // A robot driving east at 2 m/s, turning at 0.5 rad/s, its states every 0.2 s, arriving with jitter.
    let shown: { x: number; yawRad: number }[] = [];
    let stateT = 0;
    let steps = 0;
    for (let wall = 0; wall < 20; wall += 1 / 60, ++steps) {
      while (stateT <= wall + (steps % 7 === 0 ? -0.05 : 0.03)) {
        track.push({ robot: 1, tS: stateT, x: 2 * stateT, y: 0, z: 0, yawRad: 0.5 * stateT });
        stateT = Math.round((stateT + 0.2) * 10) / 10;
      }
      track.advance(1 / 60);
      const p = track.pose();
      if (p) shown.push({ x: p.x, yawRad: p.yawRad });
    }
    shown = shown.slice(60); // after the first second
    let maxStep = 0, minStep = Infinity;
    for (let i = 1; i < shown.length; ++i) {
      const d = shown[i]!.x - shown[i - 1]!.x;
      maxStep = Math.max(maxStep, d);
      minStep = Math.min(minStep, d);
    }
    // 2 m/s at 60 frames a second is 0.033 m a frame: no jumps to the next state, no standing still.
    expect(minStep).toBeGreaterThan(0.01);
    expect(maxStep).toBeLessThan(0.07);
    // About the playout delay behind the newest state.
    const last = track.latest!;
    expect(last.x - shown[shown.length - 1]!.x).toBeGreaterThan(0.2);
    expect(last.x - shown[shown.length - 1]!.x).toBeLessThan(2 * 0.8);
    // The heading follows: yaw = x / 4 (wrapped to -pi..pi).
    const end = shown[shown.length - 1]!;
    expect(Math.cos(end.yawRad)).toBeCloseTo(Math.cos(end.x / 4), 3);
    expect(track.samples.length).toBeLessThan(12);
  });

  it("turns along the shorter arc across +-pi, and restarts when the time goes back", () => {
    const track = new RobotTrack(2, 0);
    track.push({ robot: 2, tS: 0, x: 0, y: 0, z: 0, yawRad: 3.0 });
    track.push({ robot: 2, tS: 1, x: 1, y: 0, z: 0, yawRad: -3.0 });
    track.advance(0);
    track.shownS = 0.5;
    const p = track.pose()!;
    expect(p.x).toBeCloseTo(0.5, 6);
    expect(Math.abs(p.yawRad)).toBeCloseTo(Math.PI, 2);
    track.push({ robot: 2, tS: 0.8, x: 9, y: 9, z: 0, yawRad: 0 }); // out of order: ignored
    expect(track.latest!.x).toBe(1);
    track.push({ robot: 2, tS: -5, x: 7, y: 7, z: 0, yawRad: 0 }); // a restarted run
    expect(track.samples.length).toBe(1);
    expect(track.trail).toEqual([7, 7, 0]);
  });

  it("FleetView moves each robot's marker and trail; poses are ENU", () => {
    const view = new FleetView(async () => null);
    view.applyRobots([{ robot: 4, tS: 10, x: 5, y: 6, z: 1, yawRad: 0 }, { robot: 9, tS: 10, x: -5, y: 0, z: 0, yawRad: 1 }]);
    expect(view.robotIds()).toEqual([4, 9]);
    expect(view.advance(0.016)).toBe(true);
    view.applyRobots([{ robot: 4, tS: 10.2, x: 6, y: 6, z: 1, yawRad: 0 }, { robot: 9, tS: 10.2, x: -5, y: 1, z: 0, yawRad: 1 }]);
    view.applyRobots([{ robot: 4, tS: 10.4, x: 7, y: 6, z: 1, yawRad: 0 }, { robot: 9, tS: 10.4, x: -5, y: 2, z: 0, yawRad: 1 }]);
    for (let i = 0; i < 12; ++i) view.advance(1 / 60);
    const [a, b] = view.robotPoses();
    expect(a!.x).toBeGreaterThan(5);
    expect(a!.x).toBeLessThan(7);
    expect(b!.y).toBeGreaterThan(0);
    const marker = view.enu.getObjectByName("robot-4")!;
    expect(marker.visible).toBe(true);
    expect(marker.position.x).toBeCloseTo(a!.x, 6);
    const trail = view.enu.getObjectByName("trail-4") as THREE.Line;
    expect(trail.geometry.drawRange.count).toBe(3);
    expect(view.robotInRoom(4)!.z).toBeCloseTo(-6, 6);
    expect(view.robotCount).toBe(2);
    view.clear();
    expect([view.robotCount, view.nodeCount, view.enu.children.length]).toEqual([0, 0, 0]);
  });
});

describe("the overview and the camera", () => {
  it("maps canvas points to cells and back", async () => {
    const view = new FleetView(async () => null);
    view.applyNode(await node(0, 0, 1), 0);
    view.applyNode(await node(3, 1, 1), 0);
    const l = overviewLayout(view, 200, 120);
    const [px, py] = overviewToCanvas(l, 3.5 * 12.7, 1.5 * 12.7);
    expect(overviewPick(view, l, px, py)).toEqual({ ix: 3, iy: 1 });
    const [cx, cy] = overviewToCanvas(l, 0.2, 12.5);
    expect(overviewPick(view, l, cx, cy)).toEqual({ ix: 0, iy: 0 });
    expect(overviewPick(view, l, ...overviewToCanvas(l, 1.5 * 12.7, 0.5 * 12.7))).toBeNull();
    expect(py).toBeLessThan(cy); // north is up
    const [ex, ey] = overviewToEnu(l, px, py);
    expect(ex).toBeCloseTo(3.5 * 12.7, 6);
    expect(ey).toBeCloseTo(1.5 * 12.7, 6);
    // The cells fit inside the canvas.
    const [x0] = overviewToCanvas(l, 0, 0), [x1] = overviewToCanvas(l, 4 * 12.7, 0);
    expect(x0).toBeGreaterThanOrEqual(0);
    expect(x1).toBeLessThanOrEqual(200);
  });

  it("frames the map, flies to a node and follows a robot", async () => {
    const view = new FleetView(async () => null);
    view.applyNode(await node(0, 0, 1), 0);
    view.applyNode(await node(4, 2, 1), 0);
    const camera = new THREE.PerspectiveCamera(35, 16 / 9, 0.1, 100);
    const target = new THREE.Vector3();
    const cam = new FleetCamera(camera, target);
    const box = view.bounds()!;
    cam.frame(box);
    expect(target.distanceTo(box.getCenter(new THREE.Vector3()))).toBeLessThan(1e-6);
    camera.updateMatrixWorld();
    camera.lookAt(target);
    camera.updateMatrixWorld();
    camera.updateProjectionMatrix();
    // Every corner of the map is in view.
    for (let i = 0; i < 8; ++i) {
      const v = new THREE.Vector3(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y, i & 4 ? box.max.z : box.min.z).project(camera);
      expect(Math.abs(v.x)).toBeLessThan(1);
      expect(Math.abs(v.y)).toBeLessThan(1);
      expect(v.z).toBeLessThan(1);
    }
    const offset = camera.position.clone().sub(target);
    const goal = view.nodeCentre(4, 2)!;
    cam.flyTo(goal, 1000, 800);
    cam.update(1400, view);
    expect(target.distanceTo(goal)).toBeGreaterThan(0.1);
    cam.update(1800, view);
    expect(target.distanceTo(goal)).toBeLessThan(1e-6);
    expect(camera.position.clone().sub(target).distanceTo(offset)).toBeLessThan(1e-6);
    view.applyRobots([{ robot: 1, tS: 0, x: 20, y: 30, z: 101, yawRad: 0 }]);
    view.advance(0);
    cam.follow = 1;
    expect(cam.update(2000, view)).toBe(true);
    expect(target.distanceTo(new THREE.Vector3(20, 101, -30))).toBeLessThan(1e-6);
    expect(cam.update(2016, view)).toBe(false);
  });
});
