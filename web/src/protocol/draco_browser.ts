// Browser bundles (Vite) only: tells frame.ts where draco3d's wasm is. Import this once in the module
// that decodes frames (the decode worker); Node and the tests do not need it.
import dracoWasmUrl from "draco3d/draco_decoder.wasm?url";
import { setDracoWasmUrl } from "./frame";

setDracoWasmUrl(dracoWasmUrl);
