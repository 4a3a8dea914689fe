// Drives a real headless Chromium for tests/tests/dashboard.rs: one JSON command per stdin
// line, one JSON answer per stdout line; playwright gives it a fresh, empty profile. The test
// decides what to check; this only reads the page the way a person would see it (the cells'
// data-value attributes hold the raw numbers).
import { chromium } from "playwright-core";
import { createInterface } from "node:readline";

const executablePath = process.env.HOMEWARD_CHROMIUM || "/usr/bin/chromium";
const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const page = await browser.newPage({ viewport: { width: 1280, height: 1000 } });
const consoleErrors = [];
page.on("console", (m) => { if (m.type() === "error") consoleErrors.push({ text: m.text(), url: m.location().url }); });
page.on("pageerror", (e) => consoleErrors.push({ text: String(e), url: "" }));

const frames = () => page.$eval("#frames", (e) => Number(e.dataset.value || 0));

const ops = {
  async open({ url }) {
    await page.goto(url);
    await page.waitForFunction(() => Number(document.querySelector("#frames").dataset.value) > 0, null, { timeout: 30000 });
    return { frames: await frames() };
  },
  async wait_frames({ n }) {
    const start = await frames();
    await page.waitForFunction((k) => Number(document.querySelector("#frames").dataset.value) >= k, start + n, { timeout: 30000 });
    return { frames: await frames() };
  },
  async rows() {
    return page.evaluate(() => ({
      frames: Number(document.querySelector("#frames").dataset.value),
      now: Number(document.querySelector("#now").dataset.value),
      link: document.querySelector("#link").textContent,
      rows: [...document.querySelectorAll("#fleet tbody tr")].map((tr) => ({
        robot: tr.dataset.robot,
        stale: tr.dataset.stale === "true",
        fields: Object.fromEntries([...tr.querySelectorAll("td")].map((td) => [td.dataset.field, td.dataset.value])),
      })),
    }));
  },
  async timeline() {
    return page.evaluate(() => ({
      intervals: [...document.querySelectorAll("#timeline rect.interval")].map((r) => ({
        robot: r.dataset.robot, start: Number(r.dataset.start), end: r.dataset.end === "" ? null : Number(r.dataset.end),
      })),
      predicted: [...document.querySelectorAll("#timeline rect.predicted")].map((r) => ({
        robot: r.dataset.robot, at: Number(r.dataset.at), conflict: r.dataset.conflict === "true",
      })),
      plotted: [...document.querySelectorAll("#voltages polyline[data-robot]")].map((p) => p.dataset.robot),
    }));
  },
  async capacity() {
    return page.evaluate(() => Object.fromEntries(
      [...document.querySelectorAll("#capacity > dl [data-field]")].map((d) => [d.dataset.field, d.dataset.value])));
  },
  async whatif({ robots, delta_t, t_ch }) {
    for (const [k, v] of Object.entries({ robots, delta_t, t_ch })) await page.fill(`#whatif input[name=${k}]`, v ?? "");
    await page.evaluate(() => { document.querySelector("#whatif-result").dataset.state = ""; });
    await page.click("#whatif button");
    await page.waitForFunction(() => ["answered", "error"].includes(document.querySelector("#whatif-result").dataset.state), null, { timeout: 15000 });
    return page.evaluate(() => {
      const out = document.querySelector("#whatif-result");
      return { state: out.dataset.state, ...Object.fromEntries([...out.querySelectorAll("[data-field]")].map((d) => [d.dataset.field, d.dataset.value])) };
    });
  },
  async viewport({ width, height }) {
    await page.setViewportSize({ width, height });
    return page.evaluate(() => ({
      overflow: document.documentElement.scrollWidth - window.innerWidth,
      columns: getComputedStyle(document.querySelector("main")).gridTemplateColumns.split(" ").length,
    }));
  },
  async screenshot({ path }) {
    await page.screenshot({ path, fullPage: true });
    return { path };
  },
  async perf() {
    return page.evaluate(() => {
      const nav = performance.getEntriesByType("navigation")[0];
      const bytes = performance.getEntriesByType("resource").reduce((a, r) => a + (r.transferSize || 0), nav ? nav.transferSize : 0);
      const h = window.homeward;
      return { render_ms: h.renderMs, frames: h.frames, first_frame_ms: h.firstFrameMs ?? null, load_ms: nav ? nav.loadEventEnd - nav.startTime : null, load_bytes: bytes };
    });
  },
  async errors() {
    return { errors: consoleErrors };
  },
};

const lines = createInterface({ input: process.stdin });
for await (const line of lines) {
  if (!line.trim()) continue;
  const cmd = JSON.parse(line);
  if (cmd.op === "quit") break;
  try {
    const out = await ops[cmd.op](cmd);
    process.stdout.write(JSON.stringify({ ok: true, ...out }) + "\n");
  } catch (e) {
    process.stdout.write(JSON.stringify({ ok: false, error: String(e) }) + "\n");
  }
}
await browser.close();
