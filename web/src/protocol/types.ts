// The types the viewer's layers share: what the protocol layer (wire messages, decoders, the room client)
// hands to the view layer (scene, display modes, audio, overlay). Keep this file small and stable.

import type { DecodedMapUpdate, ScanState } from "./map_update";

/** A decoded map update with where it came from and its header's snapshot flags. */
export interface MapUpdateEvent extends DecodedMapUpdate {
  senderId: number;
  streamId: number;
  /** Flags snapshot + keyframe: the start of a whole map. */
  snapshotStart: boolean;
  /** Flag snapshot: part of a whole map. */
  snapshot: boolean;
  bytes: number;
  info: StreamInfo;
}

/** A StreamInfo message (docs/wire-format.md), with the sender it came from. */
export interface StreamInfo {
  senderId: number;
  streamId: number;
  /** "map": block mesh deltas of a growing map; "scan": the scan's camera state (both kMapUpdate). */
  kind: "mesh" | "audio" | "map" | "scan";
  geometry?: string;
  appearance?: "none" | "vertex" | "views";
  tier: number;
  voxelM?: number;
  /** The rig JSON object as sent (for receiver-side UVs). */
  rig?: unknown;
  /** Row-major 4x4 rigid transform: room ← this sender's rig (identity when absent). */
  T_room_rig: Float64Array;
  sampleRate?: number;
  channels?: number;
  frameMs?: number;
}

/** One texture crop of a "views" frame: a JPEG that fills its rectangle of the frame's texture. */
export interface TextureRegion {
  camera: number;
  x: number;
  y: number;
  width: number;
  height: number;
  jpeg: Uint8Array;
}

/** A decoded mesh frame: everything three.js needs to draw it, in the sender's rig frame (metres). */
export interface DecodedMeshFrame {
  senderId: number;
  streamId: number;
  sequence: number;
  /** Capture time on the relay's clock (ns), as the header carries it after the relay's rewrite. */
  captureTimeNs: bigint;
  /** x, y, z per vertex. */
  positions: Float32Array;
  /** Three vertex indices per triangle, counter-clockwise seen from outside. */
  indices: Uint32Array;
  /** Unit normals per vertex, recomputed from the triangles (normals are never sent). */
  normals: Float32Array;
  /** r, g, b per vertex (0-255) when the frame has vertex colours. */
  colors: Uint8Array | null;
  /** Each vertex's source camera (index into the rig) when the frame has views appearance. */
  sourceCamera: Uint8Array | null;
  /** u, v per vertex, origin at the texture's top-left, v down (sent, or recomputed from the rig). */
  uvs: Float32Array | null;
  /** Views appearance: the texture's size and its JPEG crops (black outside them). */
  texture: { width: number; height: number; regions: TextureRegion[] } | null;
  /** Composed texture, filled by the decode worker in a browser (null in Node and before composition). */
  image: ImageBitmap | null;
  /** Size of the wire message (header + payload). */
  bytes: number;
}

/** A decoded audio packet (docs/audio.md): the Opus packet and its timing. */
export interface AudioPacket {
  senderId: number;
  streamId: number;
  sequence: number;
  captureTimeNs: bigint;
  sampleRate: number;
  channels: number;
  samplesPerChannel: number;
  /** The encoder's delay in samples per channel (decoded sample j was captured at (j - preSkip) / rate). */
  preSkip?: number;
  opus: Uint8Array;
}

/** What the room client reports; the view layer subscribes with RoomClient.on(...). */
export interface RoomClientEvents {
  /** The relay accepted the hello. */
  welcome: (e: { clientId: number; clockOffsetNs: bigint }) => void;
  streamInfo: (info: StreamInfo) => void;
  /** A mesh frame decoded (in the worker). `latencyMs`: now on the relay clock minus the capture time. */
  mesh: (frame: DecodedMeshFrame, latencyMs: number) => void;
  audio: (packet: AudioPacket) => void;
  /** A map update decoded (in the worker), in arrival order; `snapshotStart`: the map is replaced from here on. */
  mapUpdate: (update: MapUpdateEvent) => void;
  /** The scan's state (camera pose, trajectory, tracking, paused, a picture), as it comes. */
  scanState: (state: ScanState, info: StreamInfo, latencyMs: number) => void;
  /** Every wire message as received, before decoding (for recording clips). */
  raw: (message: Uint8Array) => void;
  /** The relay refused us (wrong token, bad room, ...) or a message could not be parsed or decoded. */
  error: (e: { code: string; message: string }) => void;
  close: (e: { reason: string }) => void;
}

/** Counters every source keeps, for the stats overlay. */
export interface SourceStats {
  messages: number;
  bytes: number;
  meshFrames: number;
  /** Mesh frames lost: gaps in a stream's sequence numbers, plus frames dropped by the decoder. */
  droppedFrames: number;
  audioPackets: number;
  /** Received bitrate over the last second, kbit/s. */
  kbps: number;
}

/** Where messages come from: a live room (RoomClient) or a recorded clip (ClipPlayer). Same events either way. */
export interface StreamSource {
  on<K extends keyof RoomClientEvents>(event: K, handler: RoomClientEvents[K]): void;
  /** The relay clock now, in ns (a clip: its playback clock), to compare with captureTimeNs. */
  nowRelayNs(): bigint;
  /** Ask the relay for a tier of every sender's mesh (0 best); -1 lets the relay choose. No-op for a clip. */
  setTier(tier: number): void;
  readonly stats: SourceStats;
  close(): void;
}

// ----- fleet maps (protocol/map_node.ts): "TMND" map nodes and "TMFR" robot states in kMapUpdate payloads

/** One node of a fleet map, decoded: a cell of the map's grid with its ground mesh, texture and points. */
export interface MapNode {
  ix: number;
  iy: number;
  /** The cell's side (metres): it covers [ix*s, (ix+1)*s) x [iy*s, (iy+1)*s) in the map's ENU frame. */
  sizeM: number;
  /** The node left the map: no parts. */
  removed: boolean;
  /** Increases by one per stored update of the node (a u64; exact up to 2^53). */
  version: number;
  /** Heights in the parts are relative to this (metres, ENU up). */
  originZ: number;
  /** Non-ground points, node-local (x - ix*s, y - iy*s, z - origin_z), and their r, g, b (0-255). */
  points: { positions: Float32Array; colors: Uint8Array } | null;
  /** The ground seen from above: u to +x, v to -y (row 0 is the node's north edge). */
  jpeg: Uint8Array | null;
  /** The ground's height field: node-local positions, u v per vertex, three indices per triangle. */
  mesh: { positions: Float32Array; uvs: Float32Array; indices: Uint32Array } | null;
  /** The payload's size. */
  bytes: number;
}

/** One robot's state: its time, position (ENU metres) and heading of base_link x from east, counter-clockwise. */
export interface RobotState {
  robot: number;
  tS: number;
  x: number;
  y: number;
  z: number;
  yawRad: number;
}

/** A TMFR payload: every robot's latest state. */
export interface FleetRobots {
  robots: RobotState[];
}
