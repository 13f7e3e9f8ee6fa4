// The auditor's page: tables of what crossed a coordinator's boundary, drawn from the data
// embedded by `render audit` (#sb-data): the report `coordinator audit report --json` prints,
// the chain's verification, the hashes of the records listed and the receipts checked.
// Plain script, no library: it must work from file:// on any browser. Data is only ever put
// into the page as text (textContent), never as markup.
(function () {
  'use strict';

  var data = JSON.parse(document.getElementById('sb-data').textContent);
  var report = data.report;
  var hashes = data.hashes || {};

  function el(name, attributes, children) {
    var e = document.createElement(name);
    Object.keys(attributes || {}).forEach(function (key) {
      if (key === 'text') e.textContent = attributes[key];
      else if (key === 'className') e.className = attributes[key];
      else e.setAttribute(key, attributes[key]);
    });
    (children || []).forEach(function (c) { e.append(c); });
    return e;
  }

  function text(value) {
    if (value === undefined || value === null || value === '') return '-';
    if (typeof value === 'object') {
      if (value.style !== undefined && value.version !== undefined) return value.style + '/' + value.version;
      return JSON.stringify(value);
    }
    return String(value);
  }

  function timeCell(time) { return el('td', { className: 'time', text: text(time) }); }

  function hashCell(seq) {
    var hash = hashes[String(seq)];
    return el('td', { className: 'hash', title: hash || '', text: hash ? hash.slice(0, 16) + '...' : '-' });
  }

  // A table with a header row; rows are [cells, attributes] pairs (cells: strings or <td>s).
  function table(kind, headings, rows, empty) {
    if (rows.length === 0) return el('p', { className: 'none', 'data-empty': kind, text: empty });
    var head = el('tr', {}, headings.map(function (h) { return el('th', { text: h }); }));
    var body = rows.map(function (row) {
      var cells = row[0].map(function (c) { return c instanceof Node ? c : el('td', { text: text(c) }); });
      var attributes = row[1] || {};
      attributes['data-kind'] = kind;
      return el('tr', attributes, cells);
    });
    return el('table', { 'data-table': kind }, [el('thead', {}, [head]), el('tbody', {}, body)]);
  }

  function names(object) { return Object.keys(object || {}).sort(); }

  // ---- summary and chain
  var summary = report.records + ' records';
  if (report.records > 0) summary += ' from ' + report.first + ' to ' + report.last;
  document.getElementById('summary').textContent = 'store ' + data.store + ': ' + summary;

  var verify = data.verify;
  var chain = document.getElementById('chain');
  var section = document.getElementById('verification');
  section.dataset.ok = String(verify.ok);
  section.dataset.headHash = verify.head_hash;
  chain.append(el('span', { className: 'verdict ' + (verify.ok ? 'ok' : 'bad'), id: 'verdict',
    text: verify.ok ? 'verified' : 'FAILED' }), ' ');
  if (verify.ok) {
    chain.append(verify.records + ' records verified; head hash ',
      el('code', { id: 'head-hash', text: verify.head_hash || '-' }),
      verify.records > 0 ? ' (record ' + verify.records + ')' : '');
  } else {
    chain.append(el('span', { className: 'bad-text', id: 'chain-problem',
      text: 'the chain breaks at line ' + verify.bad_line + ' (record ' + verify.bad_seq + '): ' +
        verify.problem + (verify.torn_tail ? ' (a torn last line: `coordinator audit repair`)' : '') }),
    el('br'), verify.records + ' records verified before it; their head hash ',
    el('code', { id: 'head-hash', text: verify.head_hash || '-' }),
    '. Everything below covers only those records.');
  }

  // ---- sites and bundles
  var sites = document.getElementById('sites');
  sites.append(table('site', ['site', 'bundles accepted', 'refused', 'upload bytes', 'publish messages'],
    names(report.sites).map(function (name) {
      var s = report.sites[name];
      return [[name, String(s.accepted.length), String(s.refused.length),
        el('td', { className: 'num', text: String(s.upload_bytes) }),
        el('td', { className: 'num', text: String(s.messages) })], { 'data-site': name }];
    }), 'No site has published anything.'));
  var bundles = [];
  names(report.sites).forEach(function (name) {
    report.sites[name].accepted.forEach(function (b) {
      bundles.push([[name, b.style, b.version, String(b.seq), timeCell(b.time), b.dp_epsilon, b.audit, text(b.base),
        el('td', { className: 'hash', title: b.weights_sha256, text: (b.weights_sha256 || '').slice(0, 16) + '...' }),
        hashCell(b.seq)], { 'data-seq': String(b.seq), 'data-site': name }]);
    });
  });
  sites.append(el('h3', { text: 'Bundles accepted' }),
    table('bundle', ['site', 'style', 'version', 'record', 'time', 'DP epsilon', 'audit verdict', 'base',
      'weights sha256', 'record hash'], bundles, 'No bundle was accepted.'));

  // ---- transfers per client, with the receipts given for them
  var receiptsBySeq = {};
  (data.receipts || []).forEach(function (r) { (receiptsBySeq[r.seq] = receiptsBySeq[r.seq] || []).push(r); });
  function receiptCell(seq) {
    var list = receiptsBySeq[seq] || [];
    if (list.length === 0) return el('td', { className: 'none', text: 'none given' });
    var bad = list.filter(function (r) { return !r.ok; });
    return el('td', { className: bad.length ? 'bad-text' : 'ok-text', 'data-receipt': bad.length ? 'bad' : 'ok',
      title: list.map(function (r) { return r.file + ': ' + (r.ok ? 'matches' : r.problem); }).join('\n'),
      text: bad.length ? 'does not match: ' + bad[0].problem : 'matches (' + list.length + ')' });
  }
  var clients = document.getElementById('clients');
  var clientNames = names(report.clients);
  report.transfers.forEach(function (t) { if (clientNames.indexOf(t.client) < 0) clientNames.push(t.client); });
  if (clientNames.length === 0) clients.append(el('p', { className: 'none', text: 'No client asked for a transfer.' }));
  clientNames.forEach(function (name) {
    var c = report.clients[name] || {};
    clients.append(el('h3', { 'data-client': name, text: name + ': ' + text(c.transfers_accepted) +
      ' transfer(s) accepted, ' + (c.transfers_refused || []).length + ' refused, ' + text(c.motions_sent) +
      ' motion(s) sent back (' + text(c.motion_bytes_sent) + ' bytes), ' + text(c.transfers_failed) + ' failed' }));
    clients.append(table('transfer', ['record', 'request', 'from', 'to', 'answer', 'ran on', 'record hash', 'receipt'],
      report.transfers.filter(function (t) { return t.client === name; }).map(function (t) {
        return [[String(t.seq), t.request_seq, t.from, t.to, t.decision, t.ran_on, hashCell(t.seq), receiptCell(t.seq)],
          { 'data-seq': String(t.seq), 'data-client': name, className: t.decision === 'sent' ? '' : 'refused' }];
      }), 'No transfer answered.'));
  });

  // ---- refusals: bundles, transfers, connections
  var refusals = [];
  names(report.sites).forEach(function (name) {
    report.sites[name].refused.forEach(function (r) {
      refusals.push([['bundle', String(r.seq), timeCell(r.time), name, r.style, r.reason],
        { 'data-seq': String(r.seq), 'data-refusal': 'bundle', className: 'refused' }]);
    });
  });
  names(report.clients).forEach(function (name) {
    report.clients[name].transfers_refused.forEach(function (r) {
      refusals.push([['transfer', String(r.seq), timeCell(r.time), name, r.from + ' -> ' + r.to, r.reason],
        { 'data-seq': String(r.seq), 'data-refusal': 'transfer', className: 'refused' }]);
    });
  });
  report.refused_connections.forEach(function (r) {
    var what = r.refused !== undefined ? r.refused + ' handshake(s) in ' + text(r.interval_s) + ' s' : text(r.curve_public);
    refusals.push([['connection', String(r.seq), timeCell(r.time), text(r.address || r.addresses), what, r.reason],
      { 'data-seq': String(r.seq), 'data-refusal': 'connection', className: 'refused' }]);
  });
  refusals.sort(function (a, b) { return Number(a[0][1]) - Number(b[0][1]); });
  document.getElementById('refusals').append(table('refusal', ['refused', 'record', 'time', 'who', 'what', 'reason'],
    refusals, 'Nothing was refused.'));

  // ---- receipts
  document.getElementById('receipts').append(table('receipt', ['file', 'what', 'record', 'verdict'],
    (data.receipts || []).map(function (r) {
      return [[r.file, r.what, String(r.seq),
        el('td', { className: r.ok ? 'ok-text' : 'bad-text', text: r.ok ? 'matches the log' : r.problem })],
      { 'data-seq': String(r.seq), 'data-ok': String(r.ok) }];
    }), 'No receipt was given (render audit --receipt FILE).'));

  // ---- the rest of the report
  var others = document.getElementById('others');
  others.append(el('h3', { text: 'Workers' }), table('worker',
    ['worker', 'ready', 'jobs sent', 'replies', 'lost', 'model chunks', 'model bytes', 'refused'],
    names(report.workers).map(function (name) {
      var w = report.workers[name];
      return [[name, w.ready, w.jobs_sent, w.replies, w.lost, w.model_chunks, w.model_bytes, w.refused].map(String),
        { 'data-worker': name }];
    }), 'No transfer worker connected.'));
  others.append(el('h3', { text: 'Operator and recovery actions' }), table('operator', ['record', 'time', 'action', 'reason', 'detail'],
    report.operator.map(function (o) {
      return [[String(o.seq), timeCell(o.time), o.kind, o.reason, JSON.stringify(o.detail)], { 'data-seq': String(o.seq) }];
    }), 'None.'));
  others.append(el('h3', { text: 'Malformed messages' }), table('malformed', ['peer', 'messages'],
    names(report.malformed).map(function (peer) {
      return [[peer, String(report.malformed[peer])], { 'data-key': peer }];
    }), 'None.'));
  others.append(el('h3', { text: 'Other messages' }), table('other', ['peer, kind and answer', 'messages'],
    names(report.other).map(function (key) {
      return [[key, String(report.other[key])], { 'data-key': key }];
    }), 'None.'));
  // Parts of the report this page does not know yet are shown as they are.
  var known = ['records', 'first', 'last', 'sites', 'clients', 'workers', 'transfers', 'refused_connections',
    'malformed', 'operator', 'other', 'chain_ok', 'chain_problem'];
  names(report).filter(function (key) { return known.indexOf(key) < 0; }).forEach(function (key) {
    others.append(el('h3', { text: key }), el('pre', { 'data-key': key, text: JSON.stringify(report[key], null, 2) }));
  });

  document.body.dataset.ready = 'true';
})();
