// Builds what the browser tests of examples/viewer look at, with the project's programs:
// two sites with tiny models (a few training steps), a coordinator on 127.0.0.1, a client that
// restyles a 10 s walk through it (vanilla and KMCG, receipts kept), a bundle and a transfer
// the coordinator refuses; then the pages: `render html` of the source and its two transfers,
// `render audit` of the store, and `render audit` of a copy whose log was edited.
//
//   node make_fixture.mjs --source SOURCE_DIR --build BUILD_DIR --work DIR
//
// Everything goes to DIR (emptied first); what the tests need is listed in DIR/fixture.json.
import { execFileSync, spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';

import { option, requireBrowser } from './browser.mjs';

// Nothing to build the pages for when the tests cannot open them (exit 77: skipped).
requireBrowser(option('--source'));
const build = option('--build');
const work = option('--work');
const exe = {
  synth: path.join(build, 'examples/synth_motion/synth_motion'),
  site: path.join(build, 'site_trainer/site_trainer'),
  coordinator: path.join(build, 'coordinator/coordinator'),
  render: path.join(build, 'examples/render/render'),
};

function run(program, args, { allowFailure = false } = {}) {
  try {
    return execFileSync(program, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
  } catch (error) {
    if (allowFailure) return null;
    throw new Error(`${path.basename(program)} ${args.join(' ')} failed (exit ${error.status}):\n${error.stderr}`);
  }
}

fs.rmSync(work, { recursive: true, force: true });
fs.mkdirSync(work, { recursive: true });
const at = (...parts) => path.join(work, ...parts);
const store = at('store');

// ---- sites: data, keys, tiny models (a few steps: these tests look at pages, not quality)
const sites = [
  { name: 'riverside', style: 'neutral', seed: 100 },
  { name: 'hillcrest', style: 'happy', seed: 101 },
];
for (const s of sites) {
  run(exe.synth, ['--out', at('sites', s.name, 'data'), '--style', s.style, '--clips', '2',
    '--seed', String(s.seed), '--frames', '120']);
  run(exe.site, ['keygen', '--out', at('sites', s.name, 'keys')]);
  run(exe.site, ['train', '--data', at('sites', s.name, 'data'), '--style', s.style, '--out',
    at('sites', s.name, 'model'), '--preset', 'tiny', '--steps', '3', '--checkpoint-every', '0']);
}
// hillcrest also trains a model of riverside's style, which the coordinator will refuse.
run(exe.site, ['train', '--data', at('sites', 'hillcrest', 'data'), '--style', 'neutral', '--out',
  at('sites', 'hillcrest', 'model-neutral'), '--preset', 'tiny', '--steps', '3',
  '--checkpoint-every', '0']);
run(exe.site, ['keygen', '--out', at('client', 'keys')]);
// The client's motion: a 10 s walk at 30 fps that no site trained on.
run(exe.synth, ['--out', at('client', 'motions'), '--style', 'neutral', '--clips', '1',
  '--seed', '9001', '--frames', '300', '--fps', '30']);
const source = path.join(at('client', 'motions'), fs.readdirSync(at('client', 'motions'))[0]);

// ---- the coordinator
run(exe.coordinator, ['init', '--store', store]);
for (const s of sites) {
  run(exe.coordinator, ['sites', 'add', '--store', store, '--name', s.name, '--pub',
    at('sites', s.name, 'keys', 'site.pub'), '--role', 'site']);
}
run(exe.coordinator, ['sites', 'add', '--store', store, '--name', 'physio-app', '--pub',
  at('client', 'keys', 'site.pub'), '--role', 'client']);
const serveLog = fs.openSync(at('serve.log'), 'w');
const serve = spawn(exe.coordinator, ['serve', '--store', store, '--bind', 'tcp://127.0.0.1:0',
  '--workers', '1'], { stdio: ['ignore', serveLog, serveLog] });
let serveExit = null;
serve.on('exit', (code, signal) => { serveExit = code ?? signal; });
try {
  const endpointFile = path.join(store, 'serve.endpoint');
  for (let i = 0; i < 600 && !(fs.existsSync(endpointFile) && fs.statSync(endpointFile).size > 0); ++i) {
    if (serveExit !== null) throw new Error(`coordinator serve exited (${serveExit}):\n${fs.readFileSync(at('serve.log'), 'utf8')}`);
    await sleep(100);
  }
  const endpoint = fs.readFileSync(endpointFile, 'utf8').trim();
  const pub = path.join(store, 'keys', 'coordinator.pub');
  for (const s of sites) {
    run(exe.site, ['publish', '--model', at('sites', s.name, 'model'), '--key',
      at('sites', s.name, 'keys', 'site.key'), '--coordinator', endpoint, '--coordinator-key', pub]);
  }
  // Refused: the style belongs to riverside.
  const refused = run(exe.site, ['publish', '--model', at('sites', 'hillcrest', 'model-neutral'),
    '--key', at('sites', 'hillcrest', 'keys', 'site.key'), '--coordinator', endpoint,
    '--coordinator-key', pub], { allowFailure: true });
  if (refused !== null) throw new Error('the coordinator accepted a bundle of a style another site owns');

  const client = ['--connect', endpoint, '--key', at('client', 'keys', 'site.key'),
    '--coordinator-key', pub];
  fs.mkdirSync(at('client', 'transfers'));
  fs.mkdirSync(at('client', 'receipts'));
  for (const method of ['vanilla', 'kmcg']) {
    const json = run(exe.coordinator, ['transfer', ...client, '--from', 'neutral', '--to', 'happy',
      '--motion', source, '--out', at('client', 'transfers', `neutral-to-happy-${method}.bvh`),
      '--method', method, '--steps', '4', '--receipt', at('client', 'receipts', `${method}.json`),
      '--json']);
    fs.writeFileSync(at('client', 'transfers', `neutral-to-happy-${method}.json`), json);
  }
  // Refused: no site publishes "tired".
  if (run(exe.coordinator, ['transfer', ...client, '--from', 'neutral', '--to', 'tired', '--motion',
    source, '--out', at('client', 'transfers', 'never.bvh'), '--steps', '4'], { allowFailure: true }) !== null) {
    throw new Error('the coordinator transferred to a style nobody published');
  }
} finally {
  serve.kill('SIGTERM');
  for (let i = 0; i < 100 && serveExit === null; ++i) await sleep(100);
  if (serveExit === null) serve.kill('SIGKILL');
}

// ---- the pages
const transfer = (method) => at('client', 'transfers', `neutral-to-happy-${method}`);
fs.mkdirSync(at('pages'));
const motionPage = at('pages', 'transfers.html');
run(exe.render, ['html', '--out', motionPage,
  '--motion', source, '--label', 'source (neutral)',
  '--motion', `${transfer('vanilla')}.bvh`, '--label', 'vanilla -> happy',
  '--motion', `${transfer('kmcg')}.bvh`, '--label', 'KMCG -> happy',
  '--transfer', `${transfer('vanilla')}.json`, '--transfer', `${transfer('kmcg')}.json`]);
const receipts = ['vanilla', 'kmcg'].map((m) => at('client', 'receipts', `${m}.json`));
const auditPage = at('pages', 'audit.html');
run(exe.render, ['audit', '--store', store, '--out', auditPage,
  ...receipts.flatMap((r) => ['--receipt', r])]);
fs.writeFileSync(at('audit-report.json'), run(exe.coordinator, ['audit', 'report', '--store', store, '--json']));
fs.writeFileSync(at('verify.json'), run(exe.coordinator, ['audit', 'verify', '--store', store, '--json']));

// A copy of the store whose log has one record edited, as someone hiding a refusal would: the
// refused bundle's record now says "accepted".
const edited = at('edited-store');
fs.cpSync(store, edited, { recursive: true });
const log = path.join(edited, 'audit.log');
const lines = fs.readFileSync(log, 'utf8').split('\n');
const line = lines.findIndex((l) => l.includes('"kind":"publish-') && l.includes('"decision":"refused"'));
if (line < 0) throw new Error('no refused publish record to edit');
lines[line] = lines[line].replace('"decision":"refused"', '"decision":"accepted"');
fs.writeFileSync(log, lines.join('\n'));
const editedPage = at('pages', 'audit-edited.html');
run(exe.render, ['audit', '--store', edited, '--out', editedPage]);
fs.writeFileSync(at('edited-report.json'), run(exe.coordinator, ['audit', 'report', '--store', edited, '--json']));
const verify = spawnSync(exe.coordinator, ['audit', 'verify', '--store', edited, '--json'], { encoding: 'utf8' });
if (verify.status !== 1) throw new Error(`audit verify of an edited log: exit ${verify.status}, expected 1`);
fs.writeFileSync(at('edited-verify.json'), verify.stdout);

fs.writeFileSync(at('fixture.json'), JSON.stringify({
  source,
  motions: [source, `${transfer('vanilla')}.bvh`, `${transfer('kmcg')}.bvh`],
  labels: ['source (neutral)', 'vanilla -> happy', 'KMCG -> happy'],
  transfers: { vanilla: `${transfer('vanilla')}.json`, kmcg: `${transfer('kmcg')}.json` },
  receipts,
  store,
  edited_store: edited,
  edited_line: line + 1,
  pages: { motion: motionPage, audit: auditPage, audit_edited: editedPage },
  audit_report: at('audit-report.json'),
  verify: at('verify.json'),
  edited_report: at('edited-report.json'),
  edited_verify: at('edited-verify.json'),
}, null, 2));
console.log(`viewer fixture ready in ${work}`);
