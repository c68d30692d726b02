// Vetor dashboard: live attitude plots, gain editor, step test, records and
// identification, on the gcs HTTP API (/api/v1) and its WebSocket message stream.
'use strict';

const API = '/api/v1';
const $ = (id) => document.getElementById(id);
const DEG = 180 / Math.PI;
const TUNING_GROUPS = ['control', 'pole placement', 'lqr', 'pid', 'scheduled lqr', 'raw gains', 'estimator'];
const CONTROLLERS = ['pole-placement', 'lqr', 'tvlqr', 'pid', 'scheduled-lqr', 'robust-lqr', 'raw-gains'];

const ui = {
  token: localStorage.getItem('vetor-token') || '',
  vehicle: null,
  params: new Map(), // name -> row from /params
  paused: false,
  windowS: 10,
  previousStep: null,
  thrustSp: 0,
  climbing: false,
  identifyIds: new Set(), // records ticked for an identification
  identified: null, // the last answer of /records/{id}/identify
};

// ---- API ------------------------------------------------------------------

async function api(method, path, body, rawText) {
  const opt = { method, headers: {} };
  // Writes always need it; reads too when gcs listens beyond loopback.
  if (method !== 'GET' || ui.token) opt.headers.Authorization = 'Bearer ' + ui.token;
  if (body !== undefined) {
    opt.body = rawText ? body : JSON.stringify(body);
    opt.headers['Content-Type'] = rawText ? 'text/plain' : 'application/json';
  }
  let r;
  try {
    r = await fetch(API + path, opt);
  } catch (e) {
    throw new Error('the ground station does not answer (' + e.message + ')');
  }
  const text = await r.text();
  let data = text;
  try { data = JSON.parse(text); } catch (_) { /* not JSON: keep the text */ }
  if (!r.ok) {
    const err = new Error((data && data.error) || (r.status + ' ' + r.statusText));
    err.status = r.status;
    throw err;
  }
  return data;
}

function say(msg, kind) {
  const m = $('message');
  m.textContent = msg;
  m.className = 'message ' + (kind || '');
}

function needToken() {
  if (ui.token) return false;
  say('Enter the API token first (printed by gcs at first start, stored in gcs-data/api-token).', 'error');
  $('token').focus();
  return true;
}

async function act(label, fn) {
  if (needToken()) return;
  try {
    const r = await fn();
    say(label + ': ' + (r && r.result ? r.result : 'done'), 'ok');
  } catch (e) {
    say(label + ' failed: ' + e.message, 'error');
  }
}

// ---- Live data and plots ----------------------------------------------------

const LIVE_CAP = 100 * 70; // 70 s at 100 Hz
const cols = ['t', 'roll', 'roll_sp', 'pitch', 'pitch_sp', 'yaw', 'yaw_sp', 'p', 'p_sp', 'q', 'q_sp', 'r', 'r_sp', 'm1', 'm2', 'm3', 'm4'];
const live = Object.fromEntries(cols.map((c) => [c, []]));
const latest = { target: null, servo: null };
let attCount = 0;

function pushAttitude(a) {
  const tg = latest.target;
  const sv = latest.servo;
  const row = {
    t: a.time_boot_ms / 1000,
    roll: a.roll * DEG, pitch: a.pitch * DEG, yaw: a.yaw * DEG,
    p: a.rollspeed * DEG, q: a.pitchspeed * DEG, r: a.yawspeed * DEG,
    roll_sp: tg ? tg.roll : null, pitch_sp: tg ? tg.pitch : null, yaw_sp: tg ? tg.yaw : null,
    p_sp: tg ? tg.p : null, q_sp: tg ? tg.q : null, r_sp: tg ? tg.r : null,
    m1: sv ? sv[0] : null, m2: sv ? sv[1] : null, m3: sv ? sv[2] : null, m4: sv ? sv[3] : null,
  };
  // A vehicle restart sends time backwards: start over.
  const n = live.t.length;
  if (n && row.t < live.t[n - 1]) for (const c of cols) live[c].length = 0;
  for (const c of cols) live[c].push(row[c]);
  if (live.t.length > LIVE_CAP * 1.2) for (const c of cols) live[c].splice(0, live.t.length - LIVE_CAP);
  attCount++;
  $('v-roll').textContent = row.roll.toFixed(2);
  $('v-pitch').textContent = row.pitch.toFixed(2);
  $('v-yaw').textContent = row.yaw.toFixed(2);
}

function onMessage(m) {
  const msg = m.message;
  if (!msg) return;
  if (m.name === 'ATTITUDE') pushAttitude(msg);
  else if (m.name === 'ATTITUDE_TARGET' && m.attitude_target) {
    // The station gives the setpoint's angles in degrees beside the message.
    const t = m.attitude_target;
    latest.target = { roll: t.roll_deg, pitch: t.pitch_deg, yaw: t.yaw_deg,
      p: t.roll_rate_deg_s, q: t.pitch_rate_deg_s, r: t.yaw_rate_deg_s };
    ui.thrustSp = msg.thrust;
  } else if (m.name === 'SERVO_OUTPUT_RAW') {
    latest.servo = [msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw];
  }
}

function connectStream() {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  // A WebSocket cannot carry headers: the token, if any, goes in the query.
  const auth = ui.token ? '&access_token=' + encodeURIComponent(ui.token) : '';
  const ws = new WebSocket(proto + '//' + location.host + API + '/stream?filter=' +
    encodeURIComponent('^(ATTITUDE|ATTITUDE_TARGET|SERVO_OUTPUT_RAW)$') + auth);
  ws.onmessage = (ev) => {
    try { onMessage(JSON.parse(ev.data)); } catch (_) { /* a lag notice or partial message */ }
  };
  ws.onclose = () => setTimeout(connectStream, 1000);
  ws.onerror = () => ws.close();
}

const COLORS = { meas: '#4dabf7', sp: '#ffa94d', p: '#4dabf7', q: '#69db7c', r: '#f783ac' };
const plotDefs = [
  { title: 'Roll [deg]', series: [['roll', 'measured', COLORS.meas], ['roll_sp', 'setpoint', COLORS.sp]] },
  { title: 'Pitch [deg]', series: [['pitch', 'measured', COLORS.meas], ['pitch_sp', 'setpoint', COLORS.sp]] },
  { title: 'Yaw [deg]', series: [['yaw', 'measured', COLORS.meas], ['yaw_sp', 'setpoint', COLORS.sp]] },
  { title: 'Body rates [deg/s]', series: [['p', 'p', COLORS.p], ['p_sp', 'p sp', COLORS.p, [4, 4]], ['q', 'q', COLORS.q], ['q_sp', 'q sp', COLORS.q, [4, 4]], ['r', 'r', COLORS.r], ['r_sp', 'r sp', COLORS.r, [4, 4]]] },
  { title: 'Motors [us]', series: [['m1', 'ESC 1', '#4dabf7'], ['m2', 'ESC 2', '#69db7c'], ['m3', 'ESC 3', '#ffa94d'], ['m4', 'ESC 4', '#f783ac']] },
];
const plots = [];
const allPlots = []; // live, step and record plots: all follow the window size

function plotWidth(el) {
  return Math.max(200, Math.floor(el.getBoundingClientRect().width) - 4);
}

function makePlot(parent, title, series, height) {
  const div = document.createElement('div');
  div.className = 'plot';
  parent.appendChild(div);
  const opts = {
    title,
    width: plotWidth(div),
    height: height || 180,
    scales: { x: { time: false } },
    axes: [{ stroke: '#8a96a3', grid: { stroke: '#232b33' } }, { stroke: '#8a96a3', grid: { stroke: '#232b33' } }],
    series: [{ label: 't [s]' }].concat(series.map(([, label, stroke, dash]) => ({ label, stroke, width: 1.5, dash, spanGaps: false }))),
    legend: { live: false },
  };
  const u = new uPlot(opts, [[]].concat(series.map(() => [])), div);
  const p = { u, div, height: opts.height };
  allPlots.push(p);
  return p;
}

function setupPlots() {
  const box = $('plots');
  for (const d of plotDefs) plots.push({ ...makePlot(box, d.title, d.series), keys: d.series.map((s) => s[0]) });
  window.addEventListener('resize', () => {
    for (const p of allPlots) if (p.div.isConnected) p.u.setSize({ width: plotWidth(p.div), height: p.height });
  });
}

function redraw() {
  if (!ui.paused && live.t.length) {
    const tEnd = live.t[live.t.length - 1];
    let i0 = live.t.length - 1;
    while (i0 > 0 && live.t[i0 - 1] >= tEnd - ui.windowS) i0--;
    const x = live.t.slice(i0);
    for (const p of plots) p.u.setData([x].concat(p.keys.map((k) => live[k].slice(i0))));
  }
  setTimeout(() => requestAnimationFrame(redraw), 33);
}

setInterval(() => {
  $('live-rate').textContent = attCount ? '— ATTITUDE ' + attCount + ' Hz' : '— no ATTITUDE';
  attCount = 0;
}, 1000);

// ---- Status -----------------------------------------------------------------

function badge(id, text, kind) {
  const b = $(id);
  b.textContent = text;
  b.className = 'badge ' + (kind || '');
}

async function pollStatus() {
  try {
    const v = await api('GET', '/vehicle');
    ui.vehicle = v;
    const age = v.heartbeat ? v.heartbeat.heartbeat_age_s : Infinity;
    badge('link-state', v.connected && age < 3 ? 'link: up (' + v.link + ')' : 'link: down', v.connected && age < 3 ? 'ok' : 'bad');
    badge('armed-state', v.armed ? 'ARMED' : 'disarmed', v.armed ? 'warn' : '');
    badge('failsafe-state', v.failsafe ? 'FAILSAFE' : 'failsafe: none', v.failsafe ? 'bad' : '');
    badge('controller-state', 'controller: ' + (v.controller || '–'));
    badge('hb-age', 'heartbeat: ' + (isFinite(age) ? age.toFixed(1) + ' s ago' : 'never'), age < 3 ? '' : 'bad');
    if (v.controller && document.activeElement !== $('controller')) $('controller').value = String(CONTROLLERS.indexOf(v.controller));
    $('texts').replaceChildren(...(v.status_texts || []).map((t) => {
      const li = document.createElement('li');
      li.textContent = t.text;
      return li;
    }));
    const l = await api('GET', '/link');
    badge('rates', 'rx ' + Math.round(l.rx_rate_hz) + ' msg/s · drops (seq gaps) ' + l.sequence_gaps + ' · crc errors ' + l.crc_errors);
    updateStepGate();
  } catch (e) {
    badge('link-state', 'ground station unreachable', 'bad');
  }
}

// ---- Gains ------------------------------------------------------------------

function fmt(v, type) {
  if (v === null || v === undefined) return '';
  return type === 'INT32' ? String(Math.round(v)) : String(Number(v.toPrecision(6)));
}

function renderParams(rows) {
  const box = $('param-groups');
  const groups = new Map();
  for (const p of rows) {
    if (!groups.has(p.group)) groups.set(p.group, []);
    groups.get(p.group).push(p);
  }
  box.replaceChildren();
  for (const [g, list] of groups) {
    const h = document.createElement('h3');
    h.textContent = g;
    box.appendChild(h);
    for (const p of list) box.appendChild(paramRow(p));
  }
}

function paramRow(p) {
  const row = document.createElement('div');
  row.className = 'param';
  row.dataset.param = p.name;
  const name = document.createElement('span');
  name.className = 'name';
  name.textContent = p.name;
  name.title = p.doc;
  const edit = document.createElement('span');
  edit.className = 'edit';
  const input = document.createElement('input');
  input.type = 'number';
  input.step = p.type === 'INT32' ? '1' : 'any';
  input.min = p.min;
  input.max = p.max;
  input.value = fmt(p.value, p.type);
  input.dataset.confirmed = input.value;
  input.setAttribute('data-testid', 'param-' + p.name);
  input.setAttribute('aria-label', p.name);
  const unit = document.createElement('span');
  unit.className = 'unit';
  unit.textContent = (p.unit ? p.unit + ' ' : '') + '[' + fmt(p.min) + ', ' + fmt(p.max) + ']';
  const minus = document.createElement('button');
  minus.textContent = '−5%';
  const plus = document.createElement('button');
  plus.textContent = '+5%';
  const st = document.createElement('span');
  st.className = 'state ' + (p.synced ? 'applied' : 'pending');
  st.textContent = p.synced ? 'applied' : 'not read yet';
  st.setAttribute('data-testid', 'state-' + p.name);
  const doc = document.createElement('span');
  doc.className = 'doc';
  doc.textContent = p.doc;
  const send = (value) => setParam(p, input, st, value);
  input.addEventListener('change', () => send(Number(input.value)));
  const nudge = (k) => {
    const v = Number(input.dataset.confirmed || input.value);
    send(p.type === 'INT32' ? Math.round(v + Math.sign(k) * Math.max(1, Math.abs(v * 0.05))) : v * (1 + k));
  };
  minus.addEventListener('click', () => nudge(-0.05));
  plus.addEventListener('click', () => nudge(0.05));
  edit.append(input, unit, minus, plus);
  row.append(name, edit, st, doc);
  return row;
}

async function setParam(p, input, st, value) {
  if (needToken()) {
    input.value = input.dataset.confirmed;
    return false;
  }
  st.className = 'state pending';
  st.textContent = 'sending…';
  input.value = fmt(value, p.type);
  try {
    const r = await api('PUT', '/params/' + p.name, { value: Number.isFinite(value) ? value : String(value) });
    input.value = fmt(r.value, p.type);
    input.dataset.confirmed = input.value;
    st.className = 'state applied';
    st.textContent = 'applied';
    say(p.name + ' = ' + input.value + ' (confirmed by the vehicle)', 'ok');
    return true;
  } catch (e) {
    input.value = input.dataset.confirmed;
    st.className = 'state rejected';
    st.textContent = 'rejected';
    st.title = e.message;
    say(p.name + ' rejected: ' + e.message, 'error');
    return false;
  }
}

async function loadParams() {
  try {
    const r = await api('GET', '/params');
    const focused = document.activeElement && document.activeElement.closest('.param');
    for (const p of r.params) ui.params.set(p.name, p);
    if (!$('param-groups').children.length || !focused) {
      const keepStates = new Map([...document.querySelectorAll('.param .state.rejected')].map((s) => [s.closest('.param').dataset.param, s.title]));
      renderParams(r.params);
      for (const [name, why] of keepStates) {
        const s = document.querySelector('[data-testid="state-' + name + '"]');
        if (s) { s.className = 'state rejected'; s.textContent = 'rejected'; s.title = why; }
      }
    }
  } catch (e) {
    say('Cannot read parameters: ' + e.message, 'error');
  }
}

function snapshot() {
  const snap = {};
  for (const p of ui.params.values()) if (TUNING_GROUPS.includes(p.group) && p.value !== null) snap[p.name] = p.value;
  localStorage.setItem('vetor-snapshot', JSON.stringify(snap));
  say('Snapshot of ' + Object.keys(snap).length + ' gains kept in this browser.', 'ok');
}

async function restore() {
  const snap = JSON.parse(localStorage.getItem('vetor-snapshot') || 'null');
  if (!snap) { say('No snapshot yet.', 'error'); return; }
  if (needToken()) return;
  let ok = 0;
  const failed = [];
  for (const [name, value] of Object.entries(snap)) {
    const cur = ui.params.get(name);
    if (cur && cur.value === value) { ok++; continue; }
    try { await api('PUT', '/params/' + name, { value }); ok++; } catch (e) { failed.push(name + ': ' + e.message); }
  }
  await loadParams();
  say('Restored ' + ok + ' gains' + (failed.length ? '; refused: ' + failed.join('; ') : ''), failed.length ? 'error' : 'ok');
}

async function importParams(file) {
  if (needToken()) return;
  const text = await file.text();
  try {
    const r = await api('POST', '/params/import', text, true);
    say('Imported ' + r.applied.length + ' parameters' + (r.failed.length ? '; refused: ' + r.failed.map((f) => f.name + ': ' + f.error).join('; ') : ''),
      r.failed.length ? 'error' : 'ok');
  } catch (e) {
    say('Import refused: ' + e.message, 'error');
  }
  await loadParams();
}

// ---- Step test --------------------------------------------------------------

let stepPlot = null;

function stepGate() {
  const v = ui.vehicle;
  if (!v || !v.connected) return 'No vehicle connected.';
  if ((v.heartbeat ? v.heartbeat.heartbeat_age_s : Infinity) > 3) return 'The vehicle link is down.';
  if (v.failsafe) return 'A failsafe is active.';
  if (!v.armed) return 'Arm and take off first: a step test needs the vehicle flying.';
  if (ui.climbing) return 'Climbing: wait for the hover.';
  if (ui.thrustSp < 0.15) return 'The vehicle is not flying (thrust setpoint below 0.15): use "Climb & hover".';
  return '';
}

function updateStepGate() {
  const why = stepGate();
  $('step-run').disabled = !!why;
  $('step-why').textContent = why;
  $('step-why').className = 'message' + (why ? ' error' : '');
}

async function waitRecord(id) {
  for (let i = 0; i < 120; i++) {
    await new Promise((r) => setTimeout(r, 500));
    const l = await api('GET', '/records');
    if (!l.active || l.active.id !== id) {
      return await api('GET', '/records/' + id);
    }
  }
  throw new Error('the record did not finish');
}

async function fetchCsv(id) {
  const r = await fetch(API + '/records/' + id + '.csv',
    { headers: ui.token ? { Authorization: 'Bearer ' + ui.token } : {} });
  if (!r.ok) throw new Error('cannot read ' + id + '.csv');
  const lines = (await r.text()).trim().split('\n');
  const head = lines.shift().split(',');
  const data = Object.fromEntries(head.map((h) => [h, []]));
  for (const l of lines) l.split(',').forEach((c, i) => data[head[i]].push(c === '' ? null : Number(c)));
  return data;
}

function metricRow(label, m) {
  const tr = document.createElement('tr');
  const f = (v, k) => (v === null || v === undefined ? '–' : (v * (k || 1)).toFixed(3));
  for (const c of [label, f(m.rise_time_s), f(m.overshoot_pct), f(m.settling_time_s), f(m.steady_state_error_deg)]) {
    const td = document.createElement('td');
    td.textContent = c;
    tr.appendChild(td);
  }
  return tr;
}

async function runStep() {
  if (needToken()) return;
  const axis = $('step-axis').value;
  const deg = Number($('step-deg').value);
  $('step-run').disabled = true;
  say('Step test: ' + axis + ' ' + deg + '°…');
  try {
    const rec = await api('POST', '/records', { samples: 400, period_s: 0.01, step: { axis, deg, at_s: 0.5 } });
    const meta = await waitRecord(rec.id);
    const csv = await fetchCsv(rec.id);
    const run = { t: csv.time_s, y: csv[axis + '_rad'].map((v) => (v === null ? null : v * DEG)), sp: csv[axis + '_sp_rad'].map((v) => (v === null ? null : v * DEG)), metrics: meta.metrics || {} };
    const prev = ui.previousStep;
    const series = [['y', 'measured', COLORS.meas], ['sp', 'setpoint', COLORS.sp]];
    if (prev) series.push(['prev', 'previous run', '#868e96', [4, 4]]);
    $('step-plot').replaceChildren();
    stepPlot = makePlot($('step-plot'), 'Step response, ' + axis + ' [deg]', series, 220);
    const cols = [run.t, run.y, run.sp];
    if (prev) cols.push(run.t.map((_, i) => (i < prev.y.length ? prev.y[i] : null)));
    stepPlot.u.setData(cols);
    $('step-metrics').replaceChildren(metricRow('this run', run.metrics), ...(prev ? [metricRow('previous', prev.metrics)] : []));
    ui.previousStep = run;
    say('Step test done: ' + rec.id, 'ok');
    loadRecords();
  } catch (e) {
    say('Step test failed: ' + e.message, 'error');
  }
  updateStepGate();
}

// ---- Records ----------------------------------------------------------------

let recordPlot = null;

async function loadRecords() {
  try {
    const r = await api('GET', '/records');
    const rows = r.records.map((m) => {
      const tr = document.createElement('tr');
      const use = document.createElement('input');
      use.type = 'checkbox';
      use.dataset.testid = 'identify-use';
      use.checked = ui.identifyIds.has(m.id);
      use.addEventListener('change', () => { if (use.checked) ui.identifyIds.add(m.id); else ui.identifyIds.delete(m.id); });
      const useCell = document.createElement('td');
      useCell.appendChild(use);
      tr.appendChild(useCell);
      const cells = [m.id, m.controller || '–', m.sample_count + ' × ' + m.period_s + ' s', (m.gaps || []).length];
      for (const c of cells) {
        const td = document.createElement('td');
        td.textContent = c;
        tr.appendChild(td);
      }
      const td = document.createElement('td');
      const plot = document.createElement('button');
      plot.textContent = 'Plot';
      plot.addEventListener('click', () => plotRecord(m.id));
      td.appendChild(plot);
      for (const ext of ['csv', 'json', 'tlog', 'rrd']) {
        if (ext !== 'csv' && ext !== 'json' && !(m.files && m.files[ext])) continue;
        const a = document.createElement('a');
        a.href = API + '/records/' + m.id + '.' + ext;
        a.download = m.id + '.' + ext;
        a.textContent = ext;
        td.appendChild(a);
      }
      const del = document.createElement('button');
      del.textContent = 'Delete';
      del.addEventListener('click', async () => {
        if (!confirm('Delete record ' + m.id + '?')) return;
        await act('Delete ' + m.id, () => api('DELETE', '/records/' + m.id));
        loadRecords();
      });
      td.appendChild(del);
      tr.appendChild(td);
      return tr;
    });
    $('record-list').replaceChildren(...rows);
    $('record').disabled = !!r.active;
  } catch (e) {
    say('Cannot list records: ' + e.message, 'error');
  }
}

async function plotRecord(id) {
  try {
    const c = await fetchCsv(id);
    const d = (k) => c[k].map((v) => (v === null ? null : v * DEG));
    $('record-plot').replaceChildren();
    recordPlot = makePlot($('record-plot'), id + ' [deg]', [['roll', 'roll', '#4dabf7'], ['roll_sp', 'roll sp', '#4dabf7', [4, 4]], ['pitch', 'pitch', '#69db7c'], ['pitch_sp', 'pitch sp', '#69db7c', [4, 4]], ['yaw', 'yaw', '#f783ac'], ['yaw_sp', 'yaw sp', '#f783ac', [4, 4]]], 240);
    recordPlot.u.setData([c.time_s, d('roll_rad'), d('roll_sp_rad'), d('pitch_rad'), d('pitch_sp_rad'), d('yaw_rad'), d('yaw_sp_rad')]);
  } catch (e) {
    say(e.message, 'error');
  }
}

// ---- Identification -----------------------------------------------------------

const AXES = ['roll', 'pitch', 'yaw'];
const MODEL_PARAMS = ['MDL_IXX', 'MDL_IYY', 'MDL_IZZ'];

// A chirp on one axis over 8 s of a 10 s record: within the attitude
// limits, up to where the motors' lag shows.
function chirp(axis) {
  const [f0, f1] = axis === 'yaw' ? [0.2, 2.0] : [0.3, 4.0];
  return { kind: 'chirp', axis, amplitude_deg: 5, f0_hz: f0, f1_hz: f1, duration_s: 8, at_s: 1 };
}

async function exciteRecord() {
  if (needToken()) return;
  const axis = $('excite-axis').value;
  $('excite').disabled = true;
  say('Chirp record on ' + axis + '…');
  try {
    const rec = await api('POST', '/records', { samples: 1000, period_s: 0.01, excitation: chirp(axis) });
    await waitRecord(rec.id);
    ui.identifyIds.add(rec.id);
    say('Chirp record on ' + axis + ' done: ' + rec.id, 'ok');
    loadRecords();
  } catch (e) {
    say('Chirp record failed: ' + e.message, 'error');
  }
  $('excite').disabled = false;
}

function cell(tr, text) {
  const td = document.createElement('td');
  td.textContent = text;
  tr.appendChild(td);
}

async function identifyRecords() {
  if (needToken()) return;
  const ids = [...ui.identifyIds];
  if (!ids.length) { say('Tick the records to identify from (a chirp on each axis).', 'error'); return; }
  $('identify-run').disabled = true;
  say('Identifying from ' + ids.length + ' record(s)…');
  try {
    const r = await api('POST', '/records/' + ids[0] + '/identify', { with: ids.slice(1) });
    ui.identified = r;
    renderIdentified(r);
    $('identify-apply').disabled = false;
    say('Identified from ' + r.records.join(', '), 'ok');
  } catch (e) {
    say('Identification failed: ' + e.message, 'error');
  }
  $('identify-run').disabled = false;
}

function renderIdentified(r) {
  const f = (v, d) => (v === null || v === undefined ? '–' : Number(v).toFixed(d));
  $('identify-estimates').replaceChildren(...r.axes.map((a) => {
    const tr = document.createElement('tr');
    const i = a.inertia_kg_m2;
    const now = ui.params.get(MODEL_PARAMS[a.axis]) || {};
    const m = a.motor_time_constant_s;
    for (const c of [AXES[a.axis], f(i.value, 5), f(i.low, 5) + ' … ' + f(i.high, 5), f(now.value ?? now.default, 5),
      f(m.value * 1e3, 1) + ' (' + f(m.low * 1e3, 1) + ' … ' + f(m.high * 1e3, 1) + ')', f(a.delay_s * 1e3, 0), f(a.residual, 3)]) cell(tr, c);
    return tr;
  }));
  const t = r.thrust;
  $('identify-thrust').textContent = 'Motor time constant over the axes: ' + f(r.motor_time_constant_s.value * 1e3, 1) + ' ms. ' + (t
    ? 'Thrust over the ESC map\'s: ' + f(t.esc_thrust_scale.value, 3) + ' (' + f(t.esc_thrust_scale.low, 3) + ' … ' + f(t.esc_thrust_scale.high, 3) + '); hover thrust ' + f(t.hover_thrust.value, 4) + '.'
    : 'No record carries the accelerometer: no thrust model.') + (r.notes && r.notes.length ? ' ' + r.notes.join(' ') + '.' : '');
  $('identify-fits').replaceChildren();
  for (const fit of r.fits) {
    const p = makePlot($('identify-fits'), AXES[fit.axis] + ': angular acceleration, filtered [rad/s²]',
      [['m', 'measured', COLORS.meas], ['f', 'model', COLORS.sp, [4, 4]]], 180);
    p.u.setData([fit.time_s, fit.measured_rad_s2, fit.model_rad_s2]);
  }
  const k = (g) => (g.length ? g.map((v) => v.toFixed(3)).join(' ') : '(the PID\'s own)');
  $('identify-gains').replaceChildren(...r.retune.axes.map((a) => {
    const tr = document.createElement('tr');
    for (const c of [a.axis, k(a.k_now), k(a.k_new), f(a.predicted_now.overshoot_pct, 1) + ' → ' + f(a.predicted_new.overshoot_pct, 1),
      f(a.predicted_now.settling_time_s, 2) + ' → ' + f(a.predicted_new.settling_time_s, 2)]) cell(tr, c);
    return tr;
  }));
  $('identify-steps').replaceChildren();
  const dt = r.retune.sample_time_s;
  for (const a of r.retune.axes) {
    const p = makePlot($('identify-steps'), a.axis + ': ' + r.retune.step_deg + '° step predicted on the model [deg]',
      [['now', 'gains in force', '#868e96'], ['new', 'gains on the model', COLORS.meas], ['sp', 'setpoint', COLORS.sp, [4, 4]]], 180);
    const time = a.predicted_new.angle_deg.map((_, i) => (i + 1) * dt);
    p.u.setData([time, a.predicted_now.angle_deg, a.predicted_new.angle_deg, time.map(() => r.retune.step_deg)]);
  }
}

async function applyModel() {
  const r = ui.identified;
  if (!r || needToken()) return;
  const names = Object.keys(r.parameters).join(', ');
  if (!confirm('Upload the identified model (' + names + ')? The vehicle redesigns its gains on it.')) return;
  try {
    const out = await api('POST', '/params/import', r.params_file, true);
    if (out.failed && out.failed.length) throw new Error(out.failed.map((x) => x.name + ': ' + x.error).join('; '));
    say('Model applied: ' + names + ' (confirmed by the vehicle)', 'ok');
  } catch (e) {
    say('Model not applied: ' + e.message, 'error');
  }
  loadParams();
}

// ---- Wiring -----------------------------------------------------------------

function wire() {
  $('token').value = ui.token;
  $('token-save').addEventListener('click', () => {
    ui.token = $('token').value.trim();
    localStorage.setItem('vetor-token', ui.token);
    say(ui.token ? 'Token kept in this browser.' : 'Token cleared.', 'ok');
  });
  $('kill').addEventListener('click', () => {
    if (confirm('KILL: stop all motors now, even in flight?')) act('Kill', () => api('POST', '/kill'));
  });
  $('arm').addEventListener('click', () => { if (confirm('Arm the vehicle?')) act('Arm', () => api('POST', '/arm')); });
  $('disarm').addEventListener('click', () => { if (confirm('Disarm the vehicle?')) act('Disarm', () => api('POST', '/disarm')); });
  $('takeoff').addEventListener('click', () => act('Climb & hover', async () => {
    // The vehicle's value, else the table's default (both from /api/v1/params).
    const p = ui.params.get('THR_HOVER') || {};
    const hover = p.value ?? p.default;
    ui.climbing = true;
    updateStepGate();
    try {
      await api('POST', '/setpoint', { thrust: Math.min(1, hover * 1.2) });
      await new Promise((r) => setTimeout(r, 1500));
      return await api('POST', '/setpoint', { thrust: hover });
    } finally {
      ui.climbing = false;
      updateStepGate();
    }
  }));
  $('land').addEventListener('click', () => act('Cut thrust', () => api('POST', '/setpoint', { thrust: 0 })));
  $('controller').addEventListener('change', async () => {
    const sel = $('controller');
    const want = Number(sel.value);
    const cur = ui.vehicle && ui.vehicle.controller ? CONTROLLERS.indexOf(ui.vehicle.controller) : 0;
    if (!confirm('Switch the controller to ' + CONTROLLERS[want] + '?') || needToken()) { sel.value = String(cur); return; }
    try {
      await api('PUT', '/params/CTRL_TYPE', { value: want });
      say('Controller: ' + CONTROLLERS[want] + ' (confirmed by the vehicle)', 'ok');
    } catch (e) {
      sel.value = String(cur);
      say('Controller not changed: ' + e.message, 'error');
    }
    loadParams();
  });
  $('pause').addEventListener('click', () => {
    ui.paused = !ui.paused;
    $('pause').textContent = ui.paused ? 'Resume' : 'Pause';
  });
  $('window').addEventListener('change', () => { ui.windowS = Number($('window').value); });
  $('snapshot').addEventListener('click', snapshot);
  $('restore').addEventListener('click', restore);
  $('import').addEventListener('change', (e) => { if (e.target.files[0]) importParams(e.target.files[0]); e.target.value = ''; });
  $('step-run').addEventListener('click', runStep);
  $('record').addEventListener('click', () => act('Record', async () => {
    const r = await api('POST', '/records', {});
    setTimeout(loadRecords, 10500);
    return { result: 'recording ' + r.id };
  }));
  $('records-refresh').addEventListener('click', loadRecords);
  $('excite').addEventListener('click', exciteRecord);
  $('identify-run').addEventListener('click', identifyRecords);
  $('identify-apply').addEventListener('click', applyModel);
}

wire();
setupPlots();
connectStream();
requestAnimationFrame(redraw);
pollStatus();
setInterval(pollStatus, 1000);
loadParams();
setInterval(loadParams, 5000);
loadRecords();
