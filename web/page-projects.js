// The projects the caller sees (an administrator: all), kept current by the list's event stream;
// sort and filter in the page.
import { api } from './api.js';
import { liveStream } from './live.js';
import { h, seconds, when, stateBadge, percent, progressBar } from './ui.js';

const SORTS = {
  newest: (a, b) => b.created_ms - a.created_ms,
  oldest: (a, b) => a.created_ms - b.created_ms,
  name: (a, b) => a.name.localeCompare(b.name),
  state: (a, b) => a.state.localeCompare(b.state) || b.created_ms - a.created_ms,
};

export async function render(main, _params, session) {
  const all = new Map();
  const projects = session.user.role === 'provider' ? [] : await api.all('/api/v1/projects', 'projects');
  for (const p of projects) all.set(p.id, p);

  const filter = h('input', { type: 'search', id: 'filter', placeholder: 'Filter by name or state',
    'aria-label': 'Filter projects' });
  const sort = h('select', { id: 'sort', 'aria-label': 'Sort projects' },
    ...Object.keys(SORTS).map((k) => h('option', { value: k }, `Sort: ${k}`)));
  const status = h('span', { class: 'live-status', 'data-testid': 'live-status' }, 'connecting');
  const body = h('tbody');
  const table = h('table', { class: 'projects' },
    h('caption', { class: 'sr-only' }, 'Projects'),
    h('thead', {}, h('tr', {}, ...['', 'Name', 'State', 'Progress', 'Elapsed', 'Predicted', 'Created']
      .map((t) => h('th', { scope: 'col' }, t)))),
    body);
  const empty = h('p', { class: 'notice', hidden: true }, 'No projects yet. ',
    session.user.role === 'provider' ? '' : h('a', { href: '#/new' }, 'Submit one.'));

  const draw = () => {
    const q = filter.value.trim().toLowerCase();
    const rows = [...all.values()]
      .filter((p) => !q || p.name.toLowerCase().includes(q) || p.state.includes(q))
      .sort(SORTS[sort.value]);
    body.replaceChildren(...rows.map(row));
    empty.hidden = all.size > 0;
  };
  filter.addEventListener('input', draw);
  sort.addEventListener('change', draw);

  main.append(h('div', { class: 'page-head' }, h('h1', {}, 'Projects'), status),
    h('div', { class: 'tools' }, filter, sort), h('div', { class: 'scroll' }, table), empty);
  draw();

  if (session.user.role === 'provider') return null;
  const live = liveStream('/api/v1/events', {
    projects: ({ changed = [], removed = [] }) => {
      for (const p of changed) all.set(p.id, p);
      for (const id of removed) all.delete(id);
      draw();
    },
  }, (s) => { status.textContent = s; status.dataset.state = s; });
  return () => live.close();
}

function row(p) {
  const pct = percent(p.units_done, p.units_total);
  const thumb = p.state === 'done'
    ? h('img', { class: 'thumb', src: `/api/v1/projects/${p.id}/result?format=png`, alt: '', loading: 'lazy' })
    : h('span', { class: 'thumb placeholder', 'aria-hidden': 'true' });
  const predicted = p.settings && p.settings.predicted_wall_seconds;
  return h('tr', { 'data-project': p.id },
    h('td', {}, thumb),
    h('td', {}, h('a', { href: `#/projects/${p.id}` }, p.name || p.id)),
    h('td', {}, stateBadge(p.state)),
    h('td', {}, progressBar(pct, `${p.name}: ${pct} %`), h('small', {}, `${p.units_done}/${p.units_total}`)),
    h('td', {}, seconds(p.wall_seconds)),
    h('td', {}, predicted ? seconds(predicted) : '—'),
    h('td', {}, when(p.created_ms)));
}
