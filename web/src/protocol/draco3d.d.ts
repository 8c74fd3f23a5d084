// The part of draco3d's decoder module (1.5.x, emscripten) that frame.ts uses.
declare module "draco3d/draco_decoder_nodejs.js" {
  import type { DracoDecoderModule } from "draco3d";
  const createDecoderModule: (options?: { wasmBinary?: ArrayBuffer | Uint8Array }) => Promise<DracoDecoderModule>;
  export default createDecoderModule;
}
declare module "draco3d" {
  export interface DracoDecoderModule {
    Decoder: new () => DracoDecoder;
    Mesh: new () => DracoMesh;
    DracoFloat32Array: new () => DracoArray<Float32Array>;
    DracoUInt8Array: new () => DracoArray<Uint8Array>;
    POSITION: number;
    COLOR: number;
    TEX_COORD: number;
    GENERIC: number;
    TRIANGULAR_MESH: number;
    DT_FLOAT32: number;
    DT_UINT8: number;
    DT_UINT32: number;
    HEAPF32: Float32Array;
    HEAPU8: Uint8Array;
    HEAPU32: Uint32Array;
    _malloc(bytes: number): number;
    _free(ptr: number): void;
    destroy(object: unknown): void;
  }
  export interface DracoStatus {
    ok(): boolean;
    error_msg(): string;
  }
  export interface DracoAttribute {
    num_components(): number;
  }
  export interface DracoArray<T> {
    size(): number;
    GetValue(i: number): number;
    readonly __t?: T;
  }
  export interface DracoMesh {
    num_points(): number;
    num_faces(): number;
  }
  export interface DracoDecoder {
    GetEncodedGeometryType(data: Int8Array | Uint8Array): number;
    DecodeArrayToMesh(data: Int8Array | Uint8Array, size: number, mesh: DracoMesh): DracoStatus;
    GetAttributeId(mesh: DracoMesh, type: number): number;
    GetAttribute(mesh: DracoMesh, id: number): DracoAttribute;
    GetAttributeDataArrayForAllPoints(
      mesh: DracoMesh,
      attribute: DracoAttribute,
      dataType: number,
      bytes: number,
      ptr: number,
    ): boolean;
    GetTrianglesUInt32Array(mesh: DracoMesh, bytes: number, ptr: number): boolean;
  }
  export function createDecoderModule(options?: { wasmBinary?: ArrayBuffer | Uint8Array }): Promise<DracoDecoderModule>;
  const draco3d: { createDecoderModule: typeof createDecoderModule };
  export default draco3d;
}
