// The provider's own page (yafrid provider --ui): polls the provider's loopback API, shows the
// unit being rendered as its tiles finish, and changes pause, threads and hours.
import { h, seconds, stateBadge, progressBar, percent, onSubmit, toast, sparkline } from '/app/ui.js';

const POLL_MS = 500;
const $ = (id) => document.getElementById(id);
let last = null;        // the last status
let shownVersion = -1;  // of the preview on screen
let editing = false;    // the settings form is being edited: do not overwrite it
let edits = 0;          // changes typed into the settings form…
let applied = 0;        // …and how many of them the provider has taken
let changes = 0;        // settings and pause changes the provider has answered

class FieldError extends Error {
  constructor(message, field) {
    super(message);
    this.field = field;
  }
}

async function call(method, path, body) {
  const res = await fetch(path, {
    method,
    headers: method === 'POST' ? { 'Content-Type': 'application/json', 'X-Yafrid-Ui': '1' } : {},
    body: body === undefined ? undefined : JSON.stringify(body),
    cache: 'no-store',
  });
  const data = await res.json().catch(() => null);
  if (!res.ok) {
    const message = data?.error?.message || `HTTP ${res.status}`;
    const m = /^settings\.(\w+)/.exec(message);
    throw new FieldError(message, m ? m[1] : undefined);
  }
  return data;
}

function figures(dl, rows) {
  dl.replaceChildren(...rows.flatMap(([k, v]) => [h('dt', {}, k), h('dd', {}, v)]));
}

function renderStatus(s) {
  last = s;
  $('who').textContent = s.name;
  document.title = `${s.paused ? 'Paused' : s.state} · Yafrid provider ${s.name}`;
  const state = s.paused ? 'paused' : s.state;
  figures($('machine'), [
    ['State', stateBadge(state)],
    ['Server', s.server],
    ['Provider id', s.provider_id || '—'],
    ['Working hours', s.hours ? `${s.hours}${s.in_hours ? '' : ' (outside them now)'}` : 'all day'],
    ['Threads', `${s.threads} of ${s.max_threads}`],
    ['Speed', s.speed ? `${s.speed.toFixed(2)} Mpaths/s` : '—'],
    ['Units done', String(s.units_done)],
    ['Units failed', String(s.units_failed)],
    ['CPU time', seconds(s.cpu_seconds)],
  ]);
  const o = s.on_server;
  figures($('on-server'), o && o.units_by_hour?.length ? [
    ['Units done', `${o.units_done} (today ${o.units_today})`],
    ['Units failed', String(o.units_failed)],
    ['Validation', `${o.agreed} agreed, ${o.disagreed} disagreed`],
    ['Blocked', o.blocked ? 'yes: an administrator must unblock it' : 'no'],
    ...(o.error ? [['Last fetch', `failed: ${o.error}`]] : []),
  ] : [['Figures', o?.error ? `not available: ${o.error}` : 'once registered…']]);
  $('hours-chart').hidden = !o?.units_by_hour?.length;
  if (o?.units_by_hour?.length) sparkline($('hours-chart'), o.units_by_hour);
  $('queue').replaceChildren(...(s.queue.length ? s.queue.map((q) =>
    h('li', {}, `unit ${q.unit_id}: about ${seconds(q.seconds)}`)) : [h('li', {}, 'empty')]));
  const pause = $('pause');
  pause.textContent = s.paused ? 'Resume' : 'Pause';
  pause.setAttribute('aria-pressed', s.paused ? 'true' : 'false');
  if (!editing) {
    $('f-threads').value = s.threads;
    $('f-threads').max = s.max_threads;
    $('f-hours').value = s.hours;
  }
  $('threads-help').textContent = `1 to ${s.max_threads}; the next unit renders with them.`;

  const u = s.unit;
  $('idle').hidden = !!u;
  $('idle').textContent = s.paused ? 'Paused: taking no work.' : 'Not rendering: waiting for work.';
  if (u) {
    const pct = percent(u.tiles_done, u.tiles_total);
    $('unit-progress').replaceChildren(progressBar(pct, 'Tiles of this unit finished'),
      h('p', { class: 'live-line', id: 'tiles' }, `${u.tiles_done} of ${u.tiles_total || '?'} tiles`));
    const [x0, y0, x1, y1] = u.region;
    figures($('unit'), [
      ['Project', u.project_id],
      ['Unit', `${u.unit_id} (${u.kind})`],
      ['Frame', String(u.frame)],
      ['Region', `${x0},${y0} – ${x1},${y1} of ${u.width}×${u.height}`],
      ['Samples', `${u.spp} per pixel, ${u.light_samples} light, depth ${u.max_depth}`],
      ['Threads', String(u.threads)],
      ['Elapsed', seconds(u.seconds)],
    ]);
  } else {
    $('unit-progress').replaceChildren();
    $('unit').replaceChildren();
  }
  const p = s.preview;
  const img = $('preview');
  if (p && p.version !== shownVersion) {
    shownVersion = p.version;
    img.src = `/api/preview.png?v=${p.version}`;
    img.dataset.unit = p.unit_id;
    img.alt = `Work unit ${p.unit_id}${u ? ' as it renders' : ', the last one rendered'}`;
  }
  img.hidden = !p;

  $('recent').replaceChildren(...s.recent.map((r) => h('tr', {},
    h('td', {}, String(r.unit_id)), h('td', {}, r.project_id), h('td', {}, r.kind),
    h('td', {}, r.region.join(',')), h('td', {}, seconds(r.seconds)),
    h('td', { title: r.error || '' }, r.error ? `failed: ${r.error}` : r.outcome))));
}

async function poll() {
  try {
    // A status asked for before a change was answered is older than the change's own answer:
    // it must not put the old settings back on the page.
    const asked = changes;
    const s = await call('GET', '/api/status');
    if (asked === changes) renderStatus(s);
    $('reach').textContent = '';
    $('reach').className = 'notice';
  } catch (err) {
    $('reach').textContent = `This provider does not answer (${err.message}); trying again…`;
    $('reach').className = 'notice error';
  }
  setTimeout(poll, POLL_MS);
}

$('pause').addEventListener('click', async () => {
  try {
    const s = await call('POST', last?.paused ? '/api/resume' : '/api/pause');
    changes++;
    renderStatus(s);
    toast(last.paused ? 'Paused: the unit in hand finishes, then no more work.' : 'Taking work again.');
  } catch (err) {
    toast(err.message);
  }
});

const form = $('settings');
form.addEventListener('focusin', () => { editing = true; });
form.addEventListener('input', () => { editing = true; edits++; });
// Leaving the form gives it back to the polls, unless it holds changes not applied yet.
form.addEventListener('focusout', (e) => {
  if (!form.contains(e.relatedTarget) && edits === applied) editing = false;
});
onSubmit(form, async (data) => {
  const threads = Number(data.get('threads'));
  if (!Number.isInteger(threads)) throw new FieldError('Threads must be a whole number.', 'threads');
  const typed = edits;
  // One change at a time, applied in the order made: a second submit waits for the first.
  const button = form.querySelector('button[type="submit"]');
  button.disabled = true;
  let status;
  try {
    status = await call('POST', '/api/settings', { threads, hours: String(data.get('hours')).trim() });
  } finally {
    button.disabled = false;
  }
  // Show what was applied, unless the user typed more while it was sent: that is kept, and is
  // what the next submit sends (a poll must not put the old values back under the cursor).
  applied = typed;
  changes++;
  if (edits === typed) editing = false;
  renderStatus(status);
  toast('Settings applied.');
});

poll();
