// Opens a Rerun web viewer page in headless Chromium, moves the time cursor to a step, waits
// until the picture stops changing, and saves a PNG. Driven by scripts/screenshot_recording.sh,
// which starts the viewer and installs playwright-core into a scratch folder (PLAYWRIGHT_DIR).
//
// node scripts/screenshot_recording.mjs --page URL --out FILE.png --step N[,N2,...]
//      [--timeline step] [--width 1600] [--height 900] [--timeout-s 240] [--click X,Y]
//
// With several steps (one page load, the recording kept open), each picture goes to FILE_N.png.
//
// The time cursor is set through the viewer's wasm WebHandle: set_active_timeline,
// set_playing(false) and set_time_for_timeline, read back with get_time_for_timeline. The 0.36
// blueprint has no field for the cursor, and a `#when=` fragment is not read from a proxy URL.
// The stock index.html keeps the handle in a local variable (its `window._handle` is assigned
// the value of the start promise, which is undefined), so the viewer script is served with a
// wrapper that also keeps it as `window.__gamap_handle`.

import { createRequire } from "node:module";
import path from "node:path";

function args() {
  const out = {
    timeline: "step",
    width: 1600,
    height: 900,
    "timeout-s": 240,
  };
  const argv = process.argv.slice(2);
  for (let i = 0; i < argv.length; i += 2) {
    const key = argv[i].replace(/^--/, "");
    if (argv[i + 1] === undefined) throw new Error(`--${key} needs a value`);
    out[key] = argv[i + 1];
  }
  for (const k of ["page", "out", "step"]) {
    if (out[k] === undefined) throw new Error(`--${k} is required`);
  }
  return out;
}

const opts = args();
const steps = String(opts.step).split(",").map(Number);
if (steps.some((s) => !Number.isInteger(s) || s < 0)) throw new Error(`--step ${opts.step}: steps are whole numbers`);
const outFor = (step) =>
  steps.length === 1 ? opts.out : opts.out.replace(/(\.png)?$/, `_${step}.png`);
const width = Number(opts.width);
const height = Number(opts.height);
const deadline = Date.now() + Number(opts["timeout-s"]) * 1000;
const dir = process.env.PLAYWRIGHT_DIR;
if (!dir) throw new Error("set PLAYWRIGHT_DIR to the folder playwright-core is installed in");
const require = createRequire(path.join(path.resolve(dir), "index.js"));
const { chromium } = require("playwright-core");

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const log = (msg) => console.error(`[screenshot] ${msg}`);
function check_time(what) {
  if (Date.now() > deadline) throw new Error(`timed out ${what}`);
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: [
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
});
try {
  const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  page.on("pageerror", (e) => log(`page error: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warning" || process.env.SCREENSHOT_VERBOSE) {
      log(`console ${m.type()}: ${m.text().slice(0, 300)}`);
    }
  });
  // Only the local viewer: the page also asks Google for a web font, which would stall here.
  // The viewer script gets one statement appended that wraps the WebHandle constructor, so the
  // handle the page makes is also kept as window.__gamap_handle. (Rewriting the page itself
  // would make Chromium treat it as served from an unknown address, and block its requests to
  // the local gRPC server.)
  const EXPOSE = `;(function () {
    const Handle = wasm_bindgen.WebHandle;
    wasm_bindgen.WebHandle = new Proxy(Handle, {
      construct(target, args) {
        const handle = new target(...args);
        window.__gamap_handle = handle;
        return handle;
      },
    });
  })();`;
  await page.route("**/*", async (route) => {
    const url = new URL(route.request().url());
    if (url.hostname !== "127.0.0.1") return route.abort();
    if (!url.pathname.endsWith("/re_viewer.js")) return route.continue();
    const response = await route.fetch();
    const js = await response.text();
    if (!js.includes("wasm_bindgen")) {
      log("the viewer's re_viewer.js has changed: it no longer defines wasm_bindgen");
      return route.abort();
    }
    return route.fulfill({ response, body: js + EXPOSE });
  });
  log(`opening ${opts.page}`);
  await page.goto(opts.page, { waitUntil: "domcontentloaded", timeout: 60000 });
  log("page loaded");

  // 1. The app has started and a recording with the timeline is open.
  let rec = null;
  for (let polls = 0; ; polls++) {
    check_time("waiting for the viewer to open the recording");
    const state = await page.evaluate((timeline) => {
      const h = window.__gamap_handle;
      if (!h) return { started: false };
      if (h.has_panicked()) return { panic: h.panic_message() };
      let rec;
      try {
        rec = h.get_active_recording_id();
      } catch (e) {
        return { started: false, error: String(e) };
      }
      if (!rec) return { started: true };
      return { started: true, rec, time: h.get_time_for_timeline(rec, timeline) };
    }, opts.timeline);
    if (state.panic) throw new Error(`the viewer crashed: ${state.panic}`);
    if (state.rec && state.time !== undefined) {
      rec = state.rec;
      break;
    }
    if (polls % 20 === 0) log(`waiting: ${JSON.stringify(state)}`);
    await sleep(500);
  }
  log(`recording ${rec} open`);
  if (opts.click !== undefined) {
    // A click on the viewer's canvas, e.g. a tab of the layout ("X,Y" in page pixels).
    const [x, y] = String(opts.click).split(",").map(Number);
    if (!Number.isFinite(x) || !Number.isFinite(y)) throw new Error(`--click ${opts.click}: give X,Y`);
    await page.mouse.click(x, y);
    log(`clicked at ${x},${y}`);
    await sleep(1000);
  }

  for (const step of steps) {
    // 2. Cursor at the step, paused; repeated until it sticks (data may still be streaming in).
    for (let stuck = 0; stuck < 3; ) {
      check_time(`moving the time cursor to ${opts.timeline} ${step}`);
      const t = await page.evaluate(
        ([rec, timeline, step]) => {
          const h = window.__gamap_handle;
          h.set_active_timeline(rec, timeline);
          h.set_playing(rec, false);
          h.set_time_for_timeline(rec, timeline, step);
          return h.get_time_for_timeline(rec, timeline);
        },
        [rec, opts.timeline, step],
      );
      stuck = t === step ? stuck + 1 : 0;
      if (t !== step) log(`time cursor reads ${t}, setting ${step} again`);
      await sleep(1000);
    }
    log(`time cursor at ${opts.timeline} ${step}`);

    // 3. Drawn: three screenshots in a row, 2 s apart, are identical (loading spinners, streaming
    // data and first-frame layout all change the picture).
    let last = null;
    let same = 0;
    let shot = null;
    while (same < 3) {
      check_time("waiting for the picture to settle");
      await sleep(2000);
      shot = await page.screenshot({ type: "png" });
      same = last !== null && shot.equals(last) ? same + 1 : 0;
      last = shot;
    }
    const t = await page.evaluate(
      ([rec, timeline]) => window.__gamap_handle.get_time_for_timeline(rec, timeline),
      [rec, opts.timeline],
    );
    if (t !== step) throw new Error(`the time cursor moved to ${t} while drawing`);
    await page.screenshot({ path: outFor(step), type: "png" });
    log(`wrote ${outFor(step)} (${width}x${height}) at ${opts.timeline} ${step}`);
  }
} finally {
  await browser.close();
}
