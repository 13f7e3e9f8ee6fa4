// The auditor's page of `render audit` in headless Chromium (examples/viewer): it loads from
// disk without an error, lists exactly the records `coordinator audit report --json` reports for
// the fixture's store (bundles, transfers per client, refusals, ...), shows the chain verified
// with the head hash `coordinator audit verify` prints and the kept receipts as matching; for a
// copy of the store whose log was edited it shows the failed verification where `audit verify`
// finds it. It leaves screenshots of both.
//
//   node audit_page_test.mjs --source SOURCE_DIR --work FIXTURE_DIR   (after make_fixture.mjs)
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { test, before, after } from 'node:test';

import { countPixels, launch, open, option, requireBrowser } from './browser.mjs';

const source = option('--source');
const work = option('--work');
requireBrowser(source);
const fixture = JSON.parse(fs.readFileSync(path.join(work, 'fixture.json'), 'utf8'));
const readJson = (file) => JSON.parse(fs.readFileSync(file, 'utf8'));
const report = readJson(fixture.audit_report);
const verify = readJson(fixture.verify);

let browser;
let good;
let edited;

before(async () => {
  browser = await launch(source);
  good = await open(browser.context, fixture.pages.audit);
  edited = await open(browser.context, fixture.pages.audit_edited);
});
after(async () => { if (browser) await browser.close(); });

const seqsOf = (view, selector) => view.page.locator(selector)
  .evaluateAll((rows) => rows.map((r) => Number(r.dataset.seq)).sort((a, b) => a - b));
const sorted = (list) => [...list].sort((a, b) => a - b);

// The records of a report, by what the page lists them as.
function expectedRecords(r) {
  const sites = Object.values(r.sites);
  const clients = Object.values(r.clients);
  return {
    bundles: sorted(sites.flatMap((s) => s.accepted.map((b) => b.seq))),
    refusals: sorted([
      ...sites.flatMap((s) => s.refused.map((b) => b.seq)),
      ...clients.flatMap((c) => c.transfers_refused.map((t) => t.seq)),
      ...r.refused_connections.map((c) => c.seq),
    ]),
    transfers: sorted(r.transfers.map((t) => t.seq)),
    operator: sorted(r.operator.map((o) => o.seq)),
  };
}

async function expectRecords(view, r) {
  const embedded = await view.page.evaluate(() => JSON.parse(document.getElementById('sb-data').textContent).report);
  assert.deepEqual(embedded, r, 'the page is made from what `audit report --json` prints');
  const expected = expectedRecords(r);
  assert.deepEqual(await seqsOf(view, 'tr[data-kind="bundle"]'), expected.bundles);
  assert.deepEqual(await seqsOf(view, 'tr[data-kind="refusal"]'), expected.refusals);
  assert.deepEqual(await seqsOf(view, 'tr[data-kind="transfer"]'), expected.transfers);
  assert.deepEqual(await seqsOf(view, 'tr[data-kind="operator"]'), expected.operator);
  const keys = async (kind) => view.page.locator(`tr[data-kind="${kind}"]`)
    .evaluateAll((rows) => rows.map((row) => row.dataset.site || row.dataset.worker || row.dataset.key).sort());
  assert.deepEqual(await keys('site'), Object.keys(r.sites).sort());
  assert.deepEqual(await keys('worker'), Object.keys(r.workers).sort());
  assert.deepEqual(await keys('malformed'), Object.keys(r.malformed).sort());
  assert.deepEqual(await keys('other'), Object.keys(r.other).sort());
  // Each bundle row says what the report says of it.
  for (const [site, s] of Object.entries(r.sites)) {
    for (const b of s.accepted) {
      const cells = await view.page.locator(`tr[data-kind="bundle"][data-seq="${b.seq}"] td`).allTextContents();
      assert.deepEqual(cells.slice(0, 7), [site, b.style, b.version, String(b.seq), b.time, b.dp_epsilon,
        b.audit]);
      // The base column: "-" until the report names a base for bundles.
      if (b.base === undefined) assert.equal(cells[7], '-');
      else assert.notEqual(cells[7], '-');
    }
  }
}

test('the page loads from disk with no console error and fetches nothing', () => {
  for (const view of [good, edited]) {
    assert.deepEqual(view.errors, []);
    assert.deepEqual(view.requests.filter((url) => !url.startsWith('file:') && !url.startsWith('data:')), []);
  }
});

test('it lists exactly the records of `coordinator audit report --json`', async () => {
  // The fixture made two accepted bundles, one refused bundle, two transfers and one refused
  // transfer: the comparison below is not between two empty lists.
  const expected = expectedRecords(report);
  assert.equal(expected.bundles.length, 2);
  assert.equal(expected.transfers.length, 2);
  assert.ok(expected.refusals.length >= 2);
  await expectRecords(good, report);
});

test('the chain is shown verified, with the head hash `audit verify` prints', async () => {
  assert.equal(verify.ok, true);
  assert.equal(await good.page.locator('#verification').getAttribute('data-ok'), 'true');
  assert.equal(await good.page.locator('#verdict').textContent(), 'verified');
  assert.equal(await good.page.locator('#head-hash').textContent(), verify.last_hash);
});

test("the client's receipts are shown matching their transfer records", async () => {
  const receipts = fixture.receipts.map(readJson);
  for (const r of receipts) {
    const cell = good.page.locator(`tr[data-kind="transfer"][data-seq="${r.audit_seq}"] td[data-receipt]`);
    assert.equal(await cell.getAttribute('data-receipt'), 'ok');
    const hash = await good.page.locator(`tr[data-kind="transfer"][data-seq="${r.audit_seq}"] td.hash`).getAttribute('title');
    assert.equal(hash, r.audit_hash);
  }
  assert.deepEqual(await good.page.locator('tr[data-kind="receipt"]').evaluateAll(
    (rows) => rows.map((row) => row.dataset.ok)), receipts.map(() => 'true'));
});

test('an edited log shows the failed verification where `audit verify` finds it', async () => {
  const broken = readJson(fixture.edited_verify);
  assert.equal(broken.ok, false);
  assert.equal(broken.bad_line, fixture.edited_line);
  assert.equal(await edited.page.locator('#verification').getAttribute('data-ok'), 'false');
  assert.equal(await edited.page.locator('#verdict').textContent(), 'FAILED');
  const problem = await edited.page.locator('#chain-problem').textContent();
  assert.ok(problem.includes(`line ${broken.bad_line} `), problem);
  assert.ok(problem.includes(broken.problem), problem);
  assert.equal(await edited.page.locator('#head-hash').textContent(), broken.last_hash);
  // Only the records before the broken one are listed, as `audit report` does.
  await expectRecords(edited, readJson(fixture.edited_report));
});

test('the pages are drawn: screenshots differ from the background', async () => {
  for (const [view, name] of [[good, 'audit-page.png'], [edited, 'audit-page-edited.png']]) {
    const png = await view.page.screenshot({ fullPage: false });
    const pixels = await countPixels(view.page, png, [0xf4, 0xf5, 0xf7]);
    assert.ok(pixels.differ > pixels.total * 0.05, `${name}: ${pixels.differ} pixels differ`);
    fs.writeFileSync(path.join(work, name), png);
  }
  // The whole page, for the documentation (docs/viewer.md).
  await good.page.screenshot({ path: path.join(work, 'audit-page-full.png'), fullPage: true });
});
