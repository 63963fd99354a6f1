// A provider account's machines (an administrator: every machine), with their figures: units
// done, failed and validated, CPU time, speed, trust; whether the account takes public work. An
// administrator unblocks a machine caught lying here.
import { api } from './api.js';
import { h, seconds, when, stateBadge, toast, sparkline } from './ui.js';

export async function render(main, _params, session) {
  const me = await api.get('/api/v1/me');
  const body = h('tbody');
  const totals = h('p', { class: 'notice', 'data-testid': 'machine-totals' });
  const draw = async () => {
    const providers = await api.all('/api/v1/providers', 'providers');
    body.replaceChildren(...providers.map((p) => h('tr', { 'data-machine': p.id },
      h('td', {}, p.name, h('br'), h('small', { class: 'help' }, p.id)),
      h('td', {}, stateBadge(p.state), p.rendering
        ? h('small', { class: 'help', 'data-testid': 'rendering' }, h('br'), `unit ${p.rendering.unit_id} of ${p.rendering.project_id}`)
        : null),
      h('td', {}, p.threads), h('td', {}, p.speed ? `${p.speed.toFixed(2)} M paths/s` : '—'),
      h('td', {}, p.units_done), h('td', {}, p.units_failed),
      h('td', {}, `${p.trust.agreed} agreed, ${p.trust.disagreed} disagreed`),
      h('td', {}, seconds(p.cpu_seconds)), h('td', {}, when(p.last_seen_ms)),
      h('td', {}, history(p)),
      h('td', {}, p.blocked && session.user.role === 'administrator'
        ? h('button', { type: 'button', class: 'small', onclick: async () => {
          try {
            await api.post(`/api/v1/providers/${p.id}/unblock`);
            toast(`${p.name} is unblocked (and checked again from its next unit).`);
            await draw();
          } catch (e) { toast(e.message); }
        } }, 'Unblock') : null))));
    const done = providers.reduce((a, p) => a + p.units_done, 0);
    const cpu = providers.reduce((a, p) => a + p.cpu_seconds, 0);
    totals.textContent = `${providers.length} machines, ${done} units done, ${seconds(cpu)} of CPU time.`;
  };
  const pub = h('input', { type: 'checkbox', id: 'public-work', checked: me.public_work });
  pub.addEventListener('change', async () => {
    try {
      await api.patch('/api/v1/me', { public_work: pub.checked });
      toast(pub.checked ? 'Your machines take public projects too.' : 'Your machines take only your groups’ projects.');
    } catch (e) {
      pub.checked = !pub.checked;
      toast(e.message);
    }
  });
  main.append(h('h1', {}, session.user.role === 'administrator' ? 'Provider machines' : 'My machines'),
    session.user.role === 'provider' ? h('p', {}, pub, ' ', h('label', { for: 'public-work' }, 'Take public projects (not only my groups’)')) : null,
    h('p', { class: 'help' }, 'A machine joins with `yafrid provider --server URL --token-file F` and a token of this account (Account page).'),
    totals,
    h('div', { class: 'scroll' }, h('table', {},
      h('thead', {}, h('tr', {}, ...['Machine', 'State', 'Threads', 'Speed', 'Done', 'Failed', 'Validation', 'CPU time', 'Last seen', 'Last 24 h', '']
        .map((t) => h('th', { scope: 'col' }, t)))), body)));
  await draw();
  const timer = setInterval(() => draw().catch(() => {}), 5000);
  return () => clearInterval(timer);
}

// Units done per hour over the last day (GET /api/v1/providers/{id}/history), drawn once fetched.
function history(p) {
  const canvas = h('canvas', { class: 'spark', role: 'img', 'aria-label': `${p.name}: units done per hour, last 24 hours` });
  const total = h('small', { class: 'help', 'data-testid': 'units-24h' });
  api.get(`/api/v1/providers/${p.id}/history?hours=24`).then((r) => {
    const units = r.buckets.map((b) => b.units_done);
    total.textContent = `${units.reduce((a, x) => a + x, 0)} units`;
    requestAnimationFrame(() => sparkline(canvas, units));
  }).catch(() => { total.textContent = '—'; });
  return h('div', { class: 'history' }, canvas, total);
}
