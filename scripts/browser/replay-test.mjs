// The replay page in a real headless browser (Debian's Chromium, driven by playwright-core; no
// browser download, no network): it must render with no console error, and moving the slider,
// pressing play and orbiting must each change the picture. harness/tests/replay.rs runs it:
//   node scripts/browser/replay-test.mjs PAGE.html OUT_DIR
// It writes OUT_DIR/replay-first.png and OUT_DIR/replay-later.png, prints one JSON line of what
// it saw, and exits 1 when a check fails (the reasons on stderr).
import { chromium } from "playwright-core";
import { writeFileSync } from "node:fs";
import { resolve, join } from "node:path";

const [pagePath, outDir] = process.argv.slice(2);
if (!pagePath || !outDir) {
  console.error("usage: replay-test.mjs PAGE.html OUT_DIR");
  process.exit(2);
}
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
const failures = [];
const consoleErrors = [];
const requests = [];
try {
  const page = await browser.newPage({ viewport: { width: 1300, height: 900 } });
  page.on("console", (m) => { if (m.type() === "error") consoleErrors.push(m.text()); });
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
  page.on("request", (r) => { if (!r.url().startsWith("file:")) requests.push(r.url()); });
  await page.goto("file://" + resolve(pagePath));
  await page.waitForSelector("body:not([data-status=\"loading\"])", { timeout: 20000 });
  const status = async () => JSON.parse(await page.locator("#status").textContent());
  const first = await status();
  const shotFirst = await page.screenshot({ path: join(outDir, "replay-first.png") });

  const max = Number(await page.locator("#step").getAttribute("max"));
  const target = Math.max(1, Math.round(max * 0.8));
  await page.locator("#step").fill(String(target));
  const later = await status();
  const shotLater = await page.screenshot({ path: join(outDir, "replay-later.png") });

  await page.locator("#step").fill("0");
  await page.locator("#play").click();
  await page.waitForTimeout(600);
  await page.locator("#play").click();
  const played = await status();

  const box = await page.locator("canvas").first().boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 120, box.y + box.height / 2 + 30, { steps: 5 });
  await page.mouse.up();
  const orbited = await status();

  if (consoleErrors.length || first.errors.length) failures.push("console errors: " + JSON.stringify(consoleErrors.concat(first.errors)));
  if (requests.length) failures.push("the page asked the network for " + JSON.stringify(requests));
  if (!first.views.length) failures.push("no view drawn");
  if (first.views.some((v) => v.inked < 0.02)) failures.push("a view is nearly blank: " + JSON.stringify(first.views));
  if (later.step !== target) failures.push(`the slider did not move the step (${later.step}, wanted ${target})`);
  if (first.views.some((v, k) => v.hash === later.views[k].hash)) failures.push("moving the slider left a view unchanged");
  if (Buffer.compare(shotFirst, shotLater) === 0) failures.push("the two screenshots are the same");
  if (!(played.step > 0)) failures.push("play did not advance the step");
  if (orbited.views[0].hash === played.views[0].hash) failures.push("orbiting left the picture unchanged");
  const seen = { first, later, played_to: played.step, orbit_changed: orbited.views[0].hash !== played.views[0].hash, console_errors: consoleErrors };
  writeFileSync(join(outDir, "replay-browser.json"), JSON.stringify(seen, null, 1));
  console.log(JSON.stringify(seen));
} finally {
  await browser.close();
}
if (failures.length) {
  console.error(failures.join("\n"));
  process.exit(1);
}
