// Headless Chromium opens the service's page, uploads the demo's photos, plates and
// camera file through the form, waits for the result and screenshots it; checks the
// measurement table (height, volume, mass, chest, waist, hip) and the overlays.
// Usage: node browser_test.mjs URL DEMO_DIR SCREENSHOT.png
import { chromium } from "playwright-core";
import path from "node:path";

const [url, demo, screenshot] = process.argv.slice(2);
if (!url || !demo || !screenshot) {
  console.error("usage: node browser_test.mjs URL DEMO_DIR SCREENSHOT.png");
  process.exit(2);
}
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 1200 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  await page.goto(url);
  await page.setInputFiles('input[name="front"]', path.join(demo, "photo_front.png"));
  await page.setInputFiles('input[name="side"]', path.join(demo, "photo_side.png"));
  await page.click("details summary");
  await page.setInputFiles('input[name="front_bg"]', path.join(demo, "plate_front.png"));
  await page.setInputFiles('input[name="side_bg"]', path.join(demo, "plate_side.png"));
  await page.setInputFiles('input[name="cameras"]', path.join(demo, "cameras.json"));
  await page.click("#submit");
  await page.waitForSelector("body[data-state=done]", { timeout: 120000 });
  const rows = await page.$$eval("#measurements tbody tr", (trs) => trs.map((tr) => tr.dataset.key));
  for (const key of ["height_m", "volume_l", "mass_kg", "chest_circ_m", "waist_circ_m", "hip_circ_m"]) {
    if (!rows.includes(key)) { console.error(`the table has no ${key} row: ${rows}`); failed = true; }
  }
  const overlays = await page.$$eval("#overlays img", (imgs) => imgs.filter((i) => i.naturalWidth > 0).length);
  if (overlays < 2) { console.error(`${overlays} overlays shown, expected 2`); failed = true; }
  const triangles = await page.$eval("#viewer", (c) => Number(c.dataset.triangles || 0));
  if (triangles < 1000) { console.error(`the viewer drew ${triangles} triangles`); failed = true; }
  if (errors.length) { console.error("page errors:", errors); failed = true; }
  const height = await page.$eval('#measurements tr[data-key="height_m"] td:nth-child(2)', (td) => td.textContent);
  console.log(`the page shows height ${height}, ${rows.length} measurements, ${overlays} overlays, ${triangles} triangles`);
  await page.screenshot({ path: screenshot, fullPage: true });
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
