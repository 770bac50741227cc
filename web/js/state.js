/* The page's one shared state object, and the one place it talks to the user (the message box). */

import { $ } from "./util.js";

export var state = {
  config: { tile_url: "", tile_attribution: "" },
  spec: null,            // the last loaded case, as the server gave it; the form edits a copy of it
  jobs: new Map(),       // id -> job record from the API
  jobItems: new Map(),   // id -> <li> in the job list, updated in place (no flicker, no lost clicks)
  polledAt: new Map(),   // id -> performance.now() when that record arrived (elapsed time ticks on)
  currentId: null,       // job whose result is on the map
  pendingOpen: null,     // job to open as soon as it has finished
  pollTimer: null,
  polling: false,
  pollAgain: false,
  result: null,          // layers and ring data of the shown result
  shown: null,           // {fc, job} of the shown result, to redraw it (e.g. in high contrast)
  contrast: false,       // high-contrast palette
  map: null,
  // performance.now() stamps for the numbers the issue asks for (read by the browser tests).
  timings: { resultSeen: null, firstRing: null, drawMs: null, slider: [] },
};

/** Show one message to the user; kind is "info", "ok" or "error". Errors are never silent. */
export function say(text, kind) {
  var box = $("message");
  box.textContent = text;
  box.className = "message " + (kind || "info");
  box.hidden = !text;
  if (kind === "error") console.warn(text);
}
