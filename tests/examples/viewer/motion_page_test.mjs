// The motion page of `render html` in headless Chromium (examples/viewer): it loads from disk
// without an error, shows one skeleton per BVH file with its joints and frames, the slider
// moves every skeleton to the same frame of its file, the keyframe marks are the frames the
// transfer's JSON names, play and pause work, and the view is drawn. It also measures the
// frame rate the page plays at (reported, never asserted) and leaves a screenshot.
//
//   node motion_page_test.mjs --source SOURCE_DIR --work FIXTURE_DIR   (after make_fixture.mjs)
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { test, before, after } from 'node:test';

import { countPixels, launch, open, option, requireBrowser } from './browser.mjs';

const source = option('--source');
const work = option('--work');
requireBrowser(source);
const fixture = JSON.parse(fs.readFileSync(path.join(work, 'fixture.json'), 'utf8'));
const kCentimetre = 0.01; // synth_motion writes centimetres; the page draws metres

// What the test knows of a BVH file, read here independently of the project's parser.
function readBvh(file) {
  const lines = fs.readFileSync(file, 'utf8').split(/\r?\n/);
  let joints = 0;
  let rootChannels = null;
  let i = 0;
  for (; i < lines.length && lines[i].trim() !== 'MOTION'; ++i) {
    const words = lines[i].trim().split(/\s+/);
    if (words[0] === 'ROOT' || words[0] === 'JOINT') ++joints;
    if (words[0] === 'CHANNELS' && rootChannels === null) rootChannels = words.slice(2);
  }
  const frames = Number(lines[i + 1].split(':')[1]);
  const frameTime = Number(lines[i + 2].split(':')[1]);
  const root = lines.slice(i + 3, i + 3 + frames).map((line) => {
    const values = line.trim().split(/\s+/).map(Number);
    return ['X', 'Y', 'Z'].map((axis) => values[rootChannels.indexOf(`${axis}position`)] * kCentimetre);
  });
  return { joints, frames, fps: 1 / frameTime, root };
}

const files = fixture.motions.map(readBvh);
let browser;
let view;

before(async () => {
  browser = await launch(source);
  view = await open(browser.context, fixture.pages.motion);
});
after(async () => { if (browser) await browser.close(); });

const skeletons = () => view.page.evaluate(() => window.sbViewer.skeletons());

test('the page loads from disk with no console error and fetches nothing', () => {
  assert.deepEqual(view.errors, []);
  const fetched = view.requests.filter((url) => !url.startsWith('file:') && !url.startsWith('data:'));
  assert.deepEqual(fetched, []);
});

test('one skeleton per BVH file, with its joints and frames', async () => {
  const shown = await skeletons();
  assert.equal(shown.length, files.length);
  shown.forEach((s, i) => {
    assert.equal(s.label, fixture.labels[i]);
    assert.equal(s.joints, files[i].joints, `${s.label}: joints`);
    assert.equal(s.frames, files[i].frames, `${s.label}: frames`);
  });
  assert.equal(await view.page.locator('#frame').getAttribute('max'),
    String(Math.max(...files.map((f) => f.frames)) - 1));
  assert.equal(await view.page.locator('.lane[data-motion]').count(), files.length);
});

// Every skeleton shows `frame` and draws its root where its file puts it (plus its place in the
// row of figures).
async function expectAllAt(frame) {
  assert.equal(Number(await view.page.locator('#frame').inputValue()), frame);
  const shown = await skeletons();
  shown.forEach((s, i) => {
    assert.equal(s.shownFrame, Math.min(frame, files[i].frames - 1), `${s.label}: frame`);
    const expected = files[i].root[s.shownFrame];
    s.drawnRoot.forEach((value, axis) => {
      assert.ok(Math.abs(value - s.offset[axis] - expected[axis]) < 1e-3,
        `${s.label}: root ${axis} at frame ${frame} is ${value - s.offset[axis]}, the file says ${expected[axis]}`);
    });
  });
}

test('the slider moves every skeleton to the same frame', async () => {
  const slider = view.page.locator('#frame');
  const box = await slider.boundingBox();
  for (const fraction of [0.3, 0.75]) {
    await view.page.mouse.click(box.x + box.width * fraction, box.y + box.height / 2);
    const frame = Number(await slider.inputValue());
    assert.ok(frame > 0, 'a click on the slider moved it');
    await expectAllAt(frame);
  }
  await slider.focus();
  const before = Number(await slider.inputValue());
  await view.page.keyboard.press('ArrowRight');
  await expectAllAt(before + 1);
  await view.page.keyboard.press('End');
  await expectAllAt(Math.max(...files.map((f) => f.frames)) - 1);
  await view.page.keyboard.press('Home');
  await expectAllAt(0);
});

test("the keyframe marks are the frames the transfer's JSON names", async () => {
  const marks = async (lane) => view.page.locator(`.lane[data-motion="${lane}"] .keyframe`)
    .evaluateAll((elements) => elements.map((e) => Number(e.dataset.frame)));
  const kmcg = JSON.parse(fs.readFileSync(fixture.transfers.kmcg, 'utf8'));
  const vanilla = JSON.parse(fs.readFileSync(fixture.transfers.vanilla, 'utf8'));
  assert.ok(kmcg.keyframe_frames.length > 0, 'KMCG pinned some frames');
  assert.deepEqual(vanilla.keyframe_frames, []);
  assert.deepEqual(await marks(0), []); // the source: no transfer
  assert.deepEqual(await marks(1), vanilla.keyframe_frames);
  assert.deepEqual(await marks(2), kmcg.keyframe_frames);
  // A click on a mark goes to its frame.
  const target = kmcg.keyframe_frames[kmcg.keyframe_frames.length - 1];
  await view.page.locator(`.lane[data-motion="2"] .keyframe[data-frame="${target}"]`).dispatchEvent('click');
  await expectAllAt(target);
  // "key <" and "> key" step through them.
  await view.page.locator('#previous-key').click();
  await expectAllAt(kmcg.keyframe_frames[kmcg.keyframe_frames.length - 2]);
});

test('play advances every skeleton together and pause stops them', async () => {
  await view.page.keyboard.press('Home');
  await view.page.locator('#play').click();
  await view.page.waitForFunction(() => window.sbViewer.frame() > 10, null, { timeout: 30000 });
  await view.page.locator('#play').click();
  const stopped = await view.page.evaluate(() => window.sbViewer.frame());
  await view.page.waitForTimeout(500);
  await expectAllAt(stopped);
  assert.equal(await view.page.evaluate(() => window.sbViewer.playing()), false);
});

test('the view is drawn: a screenshot differs from the background', async () => {
  await view.page.locator('#frame').focus();
  await view.page.keyboard.press('Home');
  for (let i = 0; i < 40; ++i) await view.page.keyboard.press('ArrowRight');
  const png = await view.page.locator('#stage').screenshot();
  const pixels = await countPixels(view.page, png, [0xf4, 0xf5, 0xf7]);
  console.log(`# stage: ${pixels.differ} of ${pixels.total} pixels differ from the background, ${pixels.coloured} coloured`);
  // The grey grid alone differs from the background; the figures are the coloured pixels.
  assert.ok(pixels.coloured > pixels.total * 0.002, `only ${pixels.coloured} coloured pixels`);
  await view.page.screenshot({ path: path.join(work, 'motion-page.png') });
});

test('the page with three 10 s motions is under 2 MB', () => {
  for (const f of files) assert.ok(Math.abs(f.frames / f.fps - 10) < 1e-6, `${f.frames} frames at ${f.fps} fps`);
  const bytes = fs.statSync(fixture.pages.motion).size;
  console.log(`# ${fixture.pages.motion}: ${bytes} bytes`);
  assert.ok(bytes < 2 * 1024 * 1024, `${bytes} bytes`);
});

test('frame rate while playing (a measurement, not a check)', async () => {
  await view.page.locator('#play').click();
  const stamps = await view.page.evaluate(() => new Promise((resolve) => {
    const times = [];
    const step = (t) => {
      times.push(t);
      if (t - times[0] < 5000) requestAnimationFrame(step); else resolve(times);
    };
    requestAnimationFrame(step);
  }));
  await view.page.locator('#play').click();
  const gaps = stamps.slice(1).map((t, i) => t - stamps[i]).sort((a, b) => a - b);
  const seconds = (stamps[stamps.length - 1] - stamps[0]) / 1000;
  const result = {
    frames: gaps.length,
    seconds,
    fps: gaps.length / seconds,
    median_ms: gaps[Math.floor(gaps.length / 2)],
    p95_ms: gaps[Math.floor(gaps.length * 0.95)],
    page_bytes: fs.statSync(fixture.pages.motion).size,
  };
  fs.writeFileSync(path.join(work, 'frame-rate.json'), `${JSON.stringify(result, null, 2)}\n`);
  console.log(`# frame rate: ${result.fps.toFixed(1)} frames/s over ${seconds.toFixed(1)} s ` +
    `(median ${result.median_ms.toFixed(1)} ms, 95th percentile ${result.p95_ms.toFixed(1)} ms)`);
});
