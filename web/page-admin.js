// The administrator's page: users (create, disable, change role, reset password) and the
// system's figures now and over the last hour, as small charts.
import { api } from './api.js';
import { h, field, onSubmit, when, toast, sparkline } from './ui.js';

// The system's figures now (GET /api/v1/system) and over the last hour (the server's samples,
// GET /api/v1/system/history).
const SERIES = [
  ['Providers online', (s) => s.providers.online, (x) => x.providers_online],
  ['Providers busy', (s) => s.providers.busy, (x) => x.providers_busy],
  ['Queue (units)', (s) => s.queue.units_queued, (x) => x.units_queued],
  ['Units rendering', (s) => s.queue.units_leased, (x) => x.units_leased],
  ['Projects rendering', (s) => s.projects.rendering, (x) => x.projects_rendering],
  ['Units done per sample', null, (x) => x.units_done],
  ['Lease expiries', null, (x) => x.lease_expiries],
  ['Validation failures', (s) => s.validation.disagreements, (x) => x.validation_failures],
];

export async function render(main, _params, session) {
  if (session.user.role !== 'administrator') {
    main.append(h('p', { class: 'notice' }, 'This page is for administrators.'));
    return null;
  }
  // System figures
  const cards = SERIES.map(([name]) => {
    const value = h('strong', { 'data-figure': name });
    const canvas = h('canvas', { class: 'spark', role: 'img', 'aria-label': `${name} over the last hour` });
    return { name, value, canvas, el: h('div', { class: 'stat' }, h('span', {}, name), value, canvas) };
  });
  const note = h('p', { class: 'help' });
  const sample = async () => {
    const [now, history] = await Promise.all([api.get('/api/v1/system'), api.get('/api/v1/system/history?minutes=60')]);
    const xs = history.samples;
    note.textContent = xs.length
      ? `The last hour: ${xs.length} samples, one every ${Math.round(history.interval_ms / 1000)} s.`
      : `No samples yet (the server keeps one every ${Math.round(history.interval_ms / 1000)} s).`;
    SERIES.forEach(([, current, past], i) => {
      const last = xs.length ? past(xs[xs.length - 1]) : 0;
      cards[i].value.textContent = String(current ? current(now) : last);
      sparkline(cards[i].canvas, xs.map(past));
    });
  };

  // Users
  const body = h('tbody');
  const drawUsers = async () => {
    const { users } = await api.get('/api/v1/users');
    body.replaceChildren(...users.map((u) => {
      const role = h('select', { 'aria-label': `Role of ${u.name}` },
        ...['client', 'provider', 'administrator'].map((r) => h('option', { value: r, selected: r === u.role }, r)));
      role.addEventListener('change', () => change(u, { role: role.value }));
      return h('tr', { 'data-user': u.name },
        h('td', {}, u.name), h('td', {}, role),
        h('td', {}, u.disabled ? 'disabled' : 'active'), h('td', {}, when(u.created_ms)),
        h('td', {},
          h('button', { type: 'button', class: 'small', onclick: () => change(u, { disabled: !u.disabled }) },
            u.disabled ? 'Enable' : 'Disable'), ' ',
          h('button', { type: 'button', class: 'small', onclick: () => reset(u) }, 'Reset password')));
    }));
  };
  const change = async (u, what) => {
    try {
      await api.patch(`/api/v1/users/${u.id}`, what);
      toast(`${u.name}: changed.`);
    } catch (e) { toast(e.message); }
    await drawUsers();
  };
  const reset = async (u) => {
    const password = prompt(`New password for ${u.name} (at least 8 characters; their sessions and tokens end):`);
    if (password) await change(u, { password });
  };
  const create = h('form', { class: 'inline', 'aria-label': 'New user', novalidate: true },
    field('Name', 'name', { maxlength: 64 }),
    field('Role', 'role', { tag: 'select', value: 'client', options: [['client', 'client'], ['provider', 'provider'], ['administrator', 'administrator']] }),
    field('Password', 'password', { type: 'password', autocomplete: 'new-password' }),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    h('button', { type: 'submit' }, 'Create user'));
  onSubmit(create, async (d) => {
    const body = { name: d.get('name'), role: d.get('role') };
    if (d.get('password')) body.password = d.get('password');
    await api.post('/api/v1/users', body);
    create.reset();
    toast(`${body.name} created.`);
    await drawUsers();
  });

  main.append(h('h1', {}, 'Administration'),
    h('section', { class: 'card', 'aria-labelledby': 'sys-title' },
      h('h2', { id: 'sys-title' }, 'System'),
      note,
      h('div', { class: 'stats' }, ...cards.map((c) => c.el))),
    h('section', { class: 'card', 'aria-labelledby': 'users-title' },
      h('h2', { id: 'users-title' }, 'Users'), create,
      h('div', { class: 'scroll' }, h('table', {},
        h('thead', {}, h('tr', {}, ...['Name', 'Role', 'State', 'Created', ''].map((t) => h('th', { scope: 'col' }, t)))),
        body))),
    h('p', {}, h('a', { href: '#/machines' }, 'Provider machines'), ' · ', h('a', { href: '#/projects' }, 'All projects')));
  await Promise.all([sample(), drawUsers()]);
  const timer = setInterval(() => sample().catch(() => {}), 10000);
  return () => clearInterval(timer);
}
