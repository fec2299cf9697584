// Screenshots of a riotlog log in Lichtblick's web app, in headless Chromium.
//
//   from a file:
//   NODE_PATH=DIR/node_modules node docs/scripts/lichtblick_shots.js \
//       APP_URL LOG_URL LAYOUT_URL OUT_DIR MAX_WAIT_S WIDTHxHEIGHT [--logs] [--seek] NAME=TIME [...]
//   live (riotlog replay):
//   NODE_PATH=DIR/node_modules node docs/scripts/lichtblick_shots.js \
//       APP_URL --live WS_URL LAYOUT_URL OUT_DIR MAX_WAIT_S WIDTHxHEIGHT [--logs] NAME=SECONDS [...]
//
// DIR holds playwright-core (npm install playwright-core@1.66.0); Chromium is /usr/bin/chromium
// (or $CHROMIUM), with WebGL through SwiftShader.
//
// From a file, each NAME=TIME (RFC 3339, e.g. 2017-05-23T00:40:00Z) opens a fresh page at
// APP_URL/?ds=remote-file&ds.url=LOG_URL&layoutUrl=LAYOUT_URL&time=TIME and waits until the
// app has read the whole log (no range request for LOG_URL in 8 s) and then until three
// screenshots 3 s apart are the same (the panels have drawn it), at most MAX_WAIT_S seconds
// in all.
// Live, one page opens APP_URL/?ds=foxglove-websocket&ds.url=WS_URL&layoutUrl=LAYOUT_URL and
// each NAME=SECONDS is shot that many seconds after the app bar first shows the source's
// time (the shots in the order given, SECONDS rising; MAX_WAIT_S caps the wait for it).
//
// With --seek, the file's shots share one page: the first opens at its TIME, each later one
// types its TIME into the time bar (as a user seeks) and waits until the page is steady
// again, which saves reading the log again (a minute or two a shot).
//
// For each shot it reads what a user would check, closes the left sidebar and writes
// OUT_DIR/NAME.png (the window) and OUT_DIR/NAME-3d.png (the 3D panel); with --logs, at the
// last shot of a page, it then opens the 3D panel's logs and writes OUT_DIR/NAME-logs.png.
// It prints one JSON line a shot: the time bar's own text field (data-testid
// "PlaybackTime-text"; live, the app bar's latest time, before the window's screenshot and,
// where it moved on meanwhile, after it: timeBarAfter), the log's range requests, the
// seconds to its last byte and waited in all, whether the page had settled (false:
// MAX_WAIT_S ran out first), each panel's "Show logs" button title (a red badge shows while
// a panel has logs), the Alerts tab and the browser console's errors and warnings. Every wait and screenshot has an explicit
// timeout of TIMEOUT_S (300 s; $SHOTS_TIMEOUT_S), above playwright's 30 s, which a loaded
// machine exceeds. Nothing of Lichtblick is in this repository; docs/viewers.md says how it
// was built.
const { chromium } = require("playwright-core");

const ARGS = ["--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
  "--disable-component-update", "--disable-sync", "--use-angle=swiftshader",
  "--enable-unsafe-swiftshader"];
const TIMEOUT_MS = 1000 * Number(process.env.SHOTS_TIMEOUT_S || 300);
const POLL_MS = 3000;
const QUIET_MS = 8000;

// What the time bar says: its own text field (data-testid "PlaybackTime-text"), not any stamp
// elsewhere on the page (the Raw Messages panel prints the same time format).
// Live there is no time bar: the app bar shows the source's latest time after a "/"
// (AppBar/DataSource.tsx, EndTimestamp), read instead.
function readTimeBar() {
  const input = document.querySelector('[data-testid="PlaybackTime-text"] input');
  if (input) return input.value;
  const slash = [...document.querySelectorAll('[data-tourid="app-bar"] span')]
    .find((e) => e.textContent === "/");
  const end = slash && slash.nextElementSibling && slash.nextElementSibling.innerText.trim();
  return end || null;
}

// The log's HTTP range requests: the app reads the whole log once (its block loader, which
// feeds the plots and the 3D panel's transform preload) and then stops asking for it. (The
// time bar's grey range is only the read-ahead buffer around the playback time, never the
// whole log, so it says nothing about the plots.)
function watchLog(page, logUrl) {
  const io = { requests: 0, inflight: 0, last: null };
  const mine = (r) => r.url().startsWith(logUrl);
  page.on("request", (r) => { if (mine(r)) { io.requests += 1; io.inflight += 1; } });
  const done = (r) => { if (mine(r)) { io.inflight -= 1; io.last = Date.now(); } };
  page.on("requestfinished", done);
  page.on("requestfailed", done);
  return io;
}

async function settle(page, io, t0, capMs) {
  // until the log has been quiet for QUIET_MS, then until the page is steady
  while (Date.now() - t0 < capMs
         && !(io.last !== null && io.inflight === 0 && Date.now() - io.last > QUIET_MS)) {
    await page.waitForTimeout(1000);
  }
  return steady(page, t0, capMs);
}

async function steady(page, t0, capMs) {
  // until three screenshots POLL_MS apart are the same (false: capMs ran out first)
  let last = null;
  let same = 0;
  while (Date.now() - t0 < capMs) {
    const png = await page.screenshot({ timeout: TIMEOUT_MS });
    same = last && png.equals(last) ? same + 1 : 0;
    if (same === 2) {
      return true;
    }
    last = png;
    await page.waitForTimeout(POLL_MS);
  }
  return false;
}

// The time bar's own format ("2017-08-31 4:26:54.000 PM GMT", the page in UTC), which its text
// field takes back: typed there and entered, it seeks, as a user would.
function timeBarText(rfc3339) {
  const d = new Date(rfc3339);
  const p2 = (n) => String(n).padStart(2, "0");
  const h = d.getUTCHours();
  return `${d.getUTCFullYear()}-${p2(d.getUTCMonth() + 1)}-${p2(d.getUTCDate())} ${h % 12 || 12}:`
    + `${p2(d.getUTCMinutes())}:${p2(d.getUTCSeconds())}.${String(d.getUTCMilliseconds()).padStart(3, "0")}`
    + ` ${h < 12 ? "AM" : "PM"} GMT`;
}

async function seek(page, rfc3339) {
  const input = page.locator('[data-testid="PlaybackTime-text"] input');
  await input.click({ timeout: TIMEOUT_MS });
  await input.fill(timeBarText(rfc3339), { timeout: TIMEOUT_MS });
  await input.press("Enter", { timeout: TIMEOUT_MS });
  await input.evaluate((e) => e.blur());
  await page.mouse.move(300, 12);  // off the time bar (its hover outline), onto the bare app bar
}

async function waitForTime(page, t0, capMs) {
  // live: until the time bar shows a time (the source has connected and sent a message)
  while (Date.now() - t0 < capMs && !(await page.evaluate(readTimeBar))) {
    await page.waitForTimeout(1000);
  }
}

function watchConsole(page) {
  const lines = [];
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warning") {
      lines.push(`${m.type()}: ${m.text().slice(0, 160)}`);
    }
  });
  page.on("pageerror", (e) => lines.push(`pageerror: ${String(e).slice(0, 160)}`));
  return lines;
}

async function capture(page, out, name, openLogs, extra, consoleLines) {
  const panelLogs = await page.evaluate(() =>
    [...document.querySelectorAll('[title^="Show logs"]')]
      .filter((e) => !e.disabled).map((e) => e.getAttribute("title")));
  let alerts = null;
  const tab = page.getByRole("tab", { name: /Alerts/ });
  if (await tab.count()) {
    await tab.first().click({ timeout: TIMEOUT_MS });
    await page.waitForTimeout(1000);
    alerts = await page.evaluate(() =>
      (document.querySelector('[role="tabpanel"]') || { innerText: "" }).innerText.trim());
  }
  if (!page.sidebarClosed) {  // live, the later shots of the same page find it closed
    await page.keyboard.press("[");  // close the left sidebar
    page.sidebarClosed = true;
    await page.waitForTimeout(5000);  // the panels resize and draw again
  }
  // live the source goes on while a screenshot is taken (25 s on 2 busy cores): the time
  // just before it and just after it
  const timeBar = await page.evaluate(readTimeBar);
  await page.screenshot({ path: `${out}/${name}.png`, timeout: TIMEOUT_MS });
  const timeBarAfter = await page.evaluate(readTimeBar);
  // the 3D panel: its canvas (the largest one) and the panel's toolbar above it
  const box = await page.evaluate(() => {
    const c = [...document.querySelectorAll("canvas")].map((e) => e.getBoundingClientRect())
      .sort((a, b) => b.width * b.height - a.width * a.height)[0];
    return c && { x: c.x, y: Math.max(c.y - 30, 0), width: c.width, height: c.height + 30 };
  });
  if (box) {
    await page.screenshot({ path: `${out}/${name}-3d.png`, clip: box, timeout: TIMEOUT_MS });
  }
  if (openLogs) {
    const button = page.locator('[title^="Show logs ("]');
    if (await button.count()) {
      await button.first().click({ timeout: TIMEOUT_MS });
      await page.waitForTimeout(1500);
      await page.screenshot({ path: `${out}/${name}-logs.png`, timeout: TIMEOUT_MS });
      extra.panelLogEntries = await readLogEntries(page);
    }
  }
  return { name, url: page.url(), timeBar, ...(timeBarAfter !== timeBar && { timeBarAfter }),
    ...extra, panelLogs, alerts,
    console: [...new Set(consoleLines)] };
}

// The texts of the opened logs list, each with how often it appears: the list draws only the
// entries in view, so every scrollable element is scrolled through and read as it goes.
async function readLogEntries(page) {
  return page.evaluate(async () => {
    const seen = new Map();
    const read = () => {
      for (const e of document.querySelectorAll("p, span, div")) {
        const t = (e.childElementCount === 0 ? e.textContent : "").trim();
        if (/^\[(INFO|WARN|ERROR)\]/.test(t)) {
          const stamp = e.parentElement ? e.parentElement.textContent : t;
          if (!seen.has(stamp)) seen.set(stamp, t);
        }
      }
    };
    read();
    const scrollers = [...document.querySelectorAll("*")].filter(
      (e) => e.scrollHeight > e.clientHeight + 10 && /auto|scroll/.test(getComputedStyle(e).overflowY));
    for (const el of scrollers) {
      for (let y = 0; y <= el.scrollHeight; y += Math.max(el.clientHeight / 2, 20)) {
        el.scrollTop = y;
        await new Promise((r) => setTimeout(r, 60));
        read();
      }
    }
    const counts = {};
    for (const t of seen.values()) counts[t] = (counts[t] || 0) + 1;
    return counts;
  });
}

async function fileShots(browser, app, log, layoutUrl, out, shots, capMs, size, openLogs, seekIn) {
  // each shot in a fresh page opened at its time, or (seekIn) one page at the first shot's
  // time, the later ones sought with the time bar
  let page = null;
  let io = null;
  let consoleLines = null;
  for (const [name, time] of shots) {
    const t0 = Date.now();
    let extra;
    if (page && seekIn) {
      await seek(page, time);
      const settled = await steady(page, t0, capMs);
      extra = { sought: time, waitedS: Math.round((Date.now() - t0) / 1000), settled };
    } else {
      if (page) await page.close();
      page = await browser.newPage({ viewport: size, timezoneId: "UTC" });
      page.setDefaultTimeout(TIMEOUT_MS);
      consoleLines = watchConsole(page);
      io = watchLog(page, log);
      await page.goto(`${app}/?ds=remote-file&ds.url=${log}&layoutUrl=${layoutUrl}&time=${time}`,
        { timeout: TIMEOUT_MS });
      const settled = await settle(page, io, t0, capMs);
      extra = { logRequests: io.requests, loadedS: io.last && Math.round((io.last - t0) / 1000),
        waitedS: Math.round((Date.now() - t0) / 1000), settled };
    }
    const lastOfPage = !seekIn || name === shots[shots.length - 1][0];
    console.log(JSON.stringify(await capture(page, out, name, openLogs && lastOfPage, extra,
      consoleLines)));
  }
  await page.close();
}

async function liveShots(browser, app, ws, layoutUrl, out, shots, capMs, size, openLogs) {
  const page = await browser.newPage({ viewport: size, timezoneId: "UTC" });
  page.setDefaultTimeout(TIMEOUT_MS);
  const consoleLines = watchConsole(page);
  const t0 = Date.now();
  await page.goto(`${app}/?ds=foxglove-websocket&ds.url=${ws}&layoutUrl=${layoutUrl}`,
    { timeout: TIMEOUT_MS });
  await waitForTime(page, t0, capMs);
  const t1 = Date.now();
  for (const [name, seconds] of shots) {
    const left = t1 + 1000 * Number(seconds) - Date.now();
    if (left > 0) await page.waitForTimeout(left);
    const waitedS = Math.round((Date.now() - t0) / 1000);
    const last = name === shots[shots.length - 1][0];
    console.log(JSON.stringify(await capture(page, out, name, openLogs && last, { waitedS },
      consoleLines)));
  }
  await page.close();
}

(async () => {
  let argv = process.argv.slice(2);
  const openLogs = argv.includes("--logs");
  const seekIn = argv.includes("--seek");
  argv = argv.filter((a) => a !== "--logs" && a !== "--seek");
  const live = argv.indexOf("--live");
  let ws = null;
  if (live >= 0) {
    ws = argv[live + 1];
    argv.splice(live, 2, ws);
  }
  const [app, source, layoutUrl, out, maxWaitS, wh, ...args] = argv;
  const [width, height] = (wh || "").split("x").map(Number);
  const shots = args.map((a) => a.split("="));
  if (!shots.length || !(width > 0 && height > 0) || !(Number(maxWaitS) > 0)
      || shots.some((s) => s.length !== 2 || !s[0] || !s[1])) {
    console.error("usage: lichtblick_shots.js APP_URL LOG_URL LAYOUT_URL OUT_DIR MAX_WAIT_S WxH [--logs] [--seek] NAME=TIME ...\n"
      + "       lichtblick_shots.js APP_URL --live WS_URL LAYOUT_URL OUT_DIR MAX_WAIT_S WxH [--logs] NAME=SECONDS ...");
    process.exit(2);
  }
  const size = { width, height };
  const capMs = 1000 * Number(maxWaitS);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium", args: ARGS, timeout: TIMEOUT_MS });
  try {
    if (ws) {
      await liveShots(browser, app, ws, layoutUrl, out, shots, capMs, size, openLogs);
    } else {
      await fileShots(browser, app, source, layoutUrl, out, shots, capMs, size, openLogs, seekIn);
    }
  } finally {
    await browser.close();
  }
})().catch((e) => {
  console.error(`lichtblick_shots.js: ${String(e).split("\n")[0]}`);
  process.exit(1);
});
