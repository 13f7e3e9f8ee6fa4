// Headless Chromium for the viewer's tests (Debian's chromium, driven by playwright-core from
// examples/viewer/node_modules). Without either, a test exits 77, which CTest reports as
// skipped, unless SB_REQUIRE_BROWSER=1 (set by .ci/test), where that is a failure.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

export const kSkip = 77;
const chromiumPath = process.env.SB_CHROMIUM || '/usr/bin/chromium';

export function option(name) {
  const i = process.argv.indexOf(name);
  if (i < 0 || i + 1 >= process.argv.length) throw new Error(`missing ${name}`);
  return path.resolve(process.argv[i + 1]);
}

function unavailable(why) {
  if (process.env.SB_REQUIRE_BROWSER === '1') {
    console.error(`browser test: ${why} (SB_REQUIRE_BROWSER=1: failing; run .ci/install)`);
    process.exit(1);
  }
  console.log(`browser test skipped: ${why} (run .ci/install)`);
  process.exit(kSkip);
}

// Exits 77 (or 1, see above) unless Chromium and the viewer's npm packages are installed;
// returns playwright-core's entry point.
export function requireBrowser(sourceDir) {
  const modules = path.join(sourceDir, 'examples/viewer/node_modules');
  const module = path.join(modules, 'playwright-core/index.mjs');
  if (!fs.existsSync(module) || !fs.existsSync(path.join(modules, 'three/package.json'))) {
    unavailable(`no three.js or playwright-core in ${modules}`);
  }
  if (!fs.existsSync(chromiumPath)) unavailable(`no ${chromiumPath}`);
  return module;
}

// Starts Chromium with a fresh profile; returns { context, close }.
export async function launch(sourceDir) {
  const module = requireBrowser(sourceDir);
  const { chromium } = await import(pathToFileURL(module).href);
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'sb-chromium-'));
  // As root Chromium needs --no-sandbox; the rest keeps it off the network (the machine's is
  // closed) and quiet.
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: chromiumPath,
    headless: true,
    viewport: { width: 1100, height: 760 },
    deviceScaleFactor: 1,
    timeout: 120000,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  // The machine may be busy (2 cores shared by builds): generous waits, never part of a check.
  context.setDefaultTimeout(120000);
  context.setDefaultNavigationTimeout(120000);
  return {
    context,
    async close() {
      await context.close();
      fs.rmSync(profile, { recursive: true, force: true });
    },
  };
}

// Opens `file` (a path) from disk; collects console errors and uncaught exceptions.
export async function open(context, file) {
  const page = await context.newPage();
  const errors = [];
  page.on('console', (message) => { if (message.type() === 'error') errors.push(message.text()); });
  page.on('pageerror', (error) => errors.push(error.message));
  page.on('requestfailed', (request) => errors.push(`request failed: ${request.url()}`));
  const requests = [];
  page.on('request', (request) => requests.push(request.url()));
  await page.goto(pathToFileURL(file).href);
  await page.waitForSelector('body[data-ready="true"]');
  return { page, errors, requests };
}

// Pixels of a PNG (a Buffer) that differ from `background` ([r, g, b]) by more than `tolerance`
// in some channel, and those that are coloured (max - min channel > 60), decoded by the
// browser itself.
export async function countPixels(page, png, background, tolerance = 24) {
  return page.evaluate(async ({ base64, background, tolerance }) => {
    const image = new Image();
    image.src = `data:image/png;base64,${base64}`;
    await image.decode();
    const canvas = document.createElement('canvas');
    canvas.width = image.width;
    canvas.height = image.height;
    const context = canvas.getContext('2d');
    context.drawImage(image, 0, 0);
    const { data } = context.getImageData(0, 0, image.width, image.height);
    let differ = 0;
    let coloured = 0;
    for (let i = 0; i < data.length; i += 4) {
      const [r, g, b] = [data[i], data[i + 1], data[i + 2]];
      if (Math.abs(r - background[0]) > tolerance || Math.abs(g - background[1]) > tolerance ||
          Math.abs(b - background[2]) > tolerance) ++differ;
      if (Math.max(r, g, b) - Math.min(r, g, b) > 60) ++coloured;
    }
    return { differ, coloured, total: data.length / 4 };
  }, { base64: png.toString('base64'), background, tolerance });
}
