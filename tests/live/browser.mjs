// A real browser on the dashboard, for tests/live.rs: Debian's Chromium, headless,
// driven by playwright-core. Opens the page during a run, waits until the SoC and
// funnel plots have data and the event list shows each of TEXTS (`|`-separated:
// the scenario's fault, …), saves a full-page screenshot and prints what the page
// drew as JSON.
//
//   node browser.mjs http://HOST:PORT/ SCREENSHOT.png TEXTS MAX_SECONDS
import { chromium } from "playwright-core";

const [url, screenshot, texts, maxSeconds] = process.argv.slice(2);
const timeout = Number(maxSeconds) * 1000;
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  // Flags for this closed, root-run machine (no sandbox for root, no background
  // connections that the network refuses).
  args: [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
});
try {
  const page = await browser.newPage({ viewport: { width: 1500, height: 1100 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  await page.goto(url);
  await page.waitForFunction(
    () => window.bessLive && window.bessLive.points.soc > 100 && window.bessLive.points["funnel-soc"] > 50,
    null,
    { timeout },
  );
  await page
    .waitForFunction(
      (ts) => ts.split("|").every((t) => window.bessLive.events.some((e) => e.includes(t))),
      texts,
      { timeout },
    )
    .catch(async (e) => {
      await page.screenshot({ path: screenshot, fullPage: true });
      const events = await page.evaluate(() => window.bessLive.events);
      throw new Error(`${e.message}; events seen: ${JSON.stringify(events)}; page errors: ${errors}`);
    });
  // Let a few more frames draw before the picture.
  await page.waitForTimeout(1500);
  await page.screenshot({ path: screenshot, fullPage: true });
  const seen = await page.evaluate(() => ({
    connected: window.bessLive.connected,
    points: window.bessLive.points,
    messages: window.bessLive.messages,
    events: window.bessLive.events,
    canvases: document.querySelectorAll("figure.plot canvas").length,
    status: document.getElementById("status").textContent,
    dropped: document.getElementById("dropped").textContent,
  }));
  seen.errors = errors;
  console.log(JSON.stringify(seen));
} finally {
  await browser.close();
}
