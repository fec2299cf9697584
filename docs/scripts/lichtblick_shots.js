// Screenshots of a riotlog log in Lichtblick's web app, in headless Chromium.
//
//   NODE_PATH=DIR/node_modules node docs/scripts/lichtblick_shots.js \
//       APP_URL LOG_URL LAYOUT_URL OUT_DIR WAIT_S WIDTHxHEIGHT [--logs] NAME=TIME [NAME=TIME ...]
//
// DIR holds playwright-core (npm install playwright-core@1.66.0); Chromium is /usr/bin/chromium
// (or $CHROMIUM), with WebGL through SwiftShader. For each NAME=TIME (RFC 3339, e.g.
// 2017-05-23T00:40:00Z) a fresh page opens APP_URL?ds=remote-file&ds.url=LOG_URL
// &layoutUrl=LAYOUT_URL&time=TIME, waits WAIT_S seconds of real time (the app preloads the
// whole log; on 2 cores a 21 MB log takes about 90 s), reads what a user would check, closes
// the left sidebar, and writes OUT_DIR/NAME.png (the window) and OUT_DIR/NAME-3d.png (the 3D
// panel). With --logs it then opens the 3D panel's logs and writes OUT_DIR/NAME-logs.png.
// It prints one JSON line a shot: the time bar, each panel's "Show logs" button title (a red
// badge shows while a panel has logs), the Alerts tab and the browser console's errors and
// warnings. Nothing of Lichtblick is in this repository; docs/viewers.md says how it was built.
const { chromium } = require("playwright-core");

const ARGS = ["--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
  "--disable-component-update", "--disable-sync", "--use-angle=swiftshader",
  "--enable-unsafe-swiftshader"];

async function shoot(browser, url, out, name, waitS, size, openLogs) {
  const page = await browser.newPage({ viewport: size });
  const consoleLines = [];
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warning") {
      consoleLines.push(`${m.type()}: ${m.text().slice(0, 160)}`);
    }
  });
  page.on("pageerror", (e) => consoleLines.push(`pageerror: ${String(e).slice(0, 160)}`));
  await page.goto(url);
  await page.waitForTimeout(waitS * 1000);
  const panelLogs = await page.evaluate(() =>
    [...document.querySelectorAll('[title^="Show logs"]')]
      .filter((e) => !e.disabled).map((e) => e.getAttribute("title")));
  const timeBar = await page.evaluate(() =>
    (document.body.innerText.match(/\d{4}-\d\d-\d\d \d+:\d\d:\d\d\.\d+ [AP]M \w+/) || [null])[0]);
  let alerts = null;
  const tab = page.getByRole("tab", { name: /Alerts/ });
  if (await tab.count()) {
    await tab.first().click();
    await page.waitForTimeout(1000);
    alerts = await page.evaluate(() =>
      (document.querySelector('[role="tabpanel"]') || { innerText: "" }).innerText.trim());
  }
  await page.keyboard.press("[");  // close the left sidebar
  await page.waitForTimeout(5000);  // the panels resize and draw again
  await page.screenshot({ path: `${out}/${name}.png` });
  // the 3D panel: its canvas (the largest one) and the panel's toolbar above it
  const box = await page.evaluate(() => {
    const c = [...document.querySelectorAll("canvas")].map((e) => e.getBoundingClientRect())
      .sort((a, b) => b.width * b.height - a.width * a.height)[0];
    return c && { x: c.x, y: Math.max(c.y - 30, 0), width: c.width, height: c.height + 30 };
  });
  if (box) {
    await page.screenshot({ path: `${out}/${name}-3d.png`, clip: box });
  }
  if (openLogs) {
    const button = page.locator('[title^="Show logs ("]');
    if (await button.count()) {
      await button.first().click();
      await page.waitForTimeout(1500);
      await page.screenshot({ path: `${out}/${name}-logs.png` });
    }
  }
  await page.close();
  return { name, url, timeBar, panelLogs, alerts, console: [...new Set(consoleLines)] };
}

(async () => {
  const argv = process.argv.slice(2);
  const openLogs = argv.includes("--logs");
  const [app, log, layoutUrl, out, waitS, wh, ...shots] = argv.filter((a) => a !== "--logs");
  if (!shots.length) {
    console.error("usage: lichtblick_shots.js APP_URL LOG_URL LAYOUT_URL OUT_DIR WAIT_S WxH [--logs] NAME=TIME ...");
    process.exit(2);
  }
  const [width, height] = wh.split("x").map(Number);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium", args: ARGS });
  try {
    for (const shot of shots) {
      const [name, time] = shot.split("=");
      const url = `${app}/?ds=remote-file&ds.url=${log}&layoutUrl=${layoutUrl}&time=${time}`;
      console.log(JSON.stringify(
        await shoot(browser, url, out, name, +waitS, { width, height }, openLogs)));
    }
  } finally {
    await browser.close();
  }
})();
