// WebXR: immersive-ar / immersive-vr buttons through three.js's WebXR support. The people stand on the
// floor 1.5 m in front of the viewer. Browsers offer WebXR only on secure contexts (HTTPS or localhost).
import type { Viewer } from "./viewer";

export function setupXr(viewer: Viewer, arButton: HTMLElement, vrButton: HTMLElement, note: HTMLElement): void {
  const xr = (navigator as Navigator & { xr?: XRSystem }).xr;
  if (!window.isSecureContext) {
    note.textContent = "WebXR needs a secure page: serve the viewer over HTTPS (telemesh serve --tls-cert/--tls-key).";
    return;
  }
  if (!xr) {
    note.textContent = "This browser has no WebXR.";
    return;
  }
  let session: XRSession | null = null;
  const start = async (mode: XRSessionMode) => {
    if (session) return void session.end();
    try {
      session = await xr.requestSession(mode, { optionalFeatures: ["local-floor", "bounded-floor"] });
    } catch (err) {
      note.textContent = `could not start ${mode}: ${err instanceof Error ? err.message : String(err)}`;
      return;
    }
    viewer.renderer.xr.enabled = true;
    viewer.renderer.xr.setReferenceSpaceType("local-floor");
    viewer.content.position.set(0, 0, -1.5);
    await viewer.renderer.xr.setSession(session);
    session.addEventListener("end", () => {
      session = null;
      viewer.content.position.set(0, 0, 0);
      viewer.renderer.xr.enabled = false;
      viewer.resize();
    });
  };
  const offer = async (mode: XRSessionMode, button: HTMLElement) => {
    const ok = await xr.isSessionSupported(mode).catch(() => false);
    button.hidden = !ok;
    if (ok) button.addEventListener("click", () => void start(mode));
    return ok;
  };
  void Promise.all([offer("immersive-ar", arButton), offer("immersive-vr", vrButton)]).then(([ar, vr]) => {
    note.textContent = ar || vr ? "" : "This device offers no immersive WebXR session (no headset or AR support).";
  });
}
