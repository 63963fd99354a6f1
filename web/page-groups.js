// Render groups: a client creates a group and invites users or approves their requests; members
// leave, the owner removes them; anyone asks to join a group by its id. A group's projects are
// rendered only by its provider members' machines.
import { api } from './api.js';
import { h, field, onSubmit, toast, stateBadge } from './ui.js';

export async function render(main, _params, session) {
  const me = session.user;
  const box = h('div');
  const draw = async () => {
    const { groups } = await api.get('/api/v1/groups');
    box.replaceChildren(...(groups.length ? groups.map((g) => group(g, me, draw))
      : [h('p', { class: 'notice' }, 'You belong to no group yet.')]));
  };
  const forms = [];
  if (me.role !== 'provider') {
    const create = h('form', { class: 'inline card', 'aria-label': 'New group' },
      field('New group', 'name', { maxlength: 64, placeholder: 'letters, digits, . - _' }),
      h('p', { class: 'form-error', role: 'alert', hidden: true }),
      h('button', { type: 'submit' }, 'Create'));
    onSubmit(create, async (d) => {
      await api.post('/api/v1/groups', { name: d.get('name') });
      create.reset();
      await draw();
    });
    forms.push(create);
  }
  const join = h('form', { class: 'inline card', 'aria-label': 'Join a group' },
    field('Join the group with id', 'group', { placeholder: 'g-…' }),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    h('button', { type: 'submit' }, 'Ask to join'));
  onSubmit(join, async (d) => {
    const r = await api.post(`/api/v1/groups/${encodeURIComponent(d.get('group'))}/join`);
    toast(r.state === 'active' ? 'You joined the group.' : 'Asked: the owner approves.');
    join.reset();
    await draw();
  });
  main.append(h('h1', {}, 'Groups'), ...forms, join, box);
  await draw();
  return null;
}

function group(g, me, redraw) {
  const owner = g.owner_id === me.id || me.role === 'administrator';
  const base = `/api/v1/groups/${g.id}`;
  const run = async (fn) => {
    try {
      await fn();
      await redraw();
    } catch (e) { toast(e.message); }
  };
  const rows = g.members.map((m) => h('tr', { 'data-member': m.name },
    h('td', {}, m.name), h('td', {}, m.role), h('td', {}, stateBadge(m.state)),
    h('td', {}, owner && m.state === 'requested'
      ? h('button', { type: 'button', class: 'small', onclick: () => run(() => api.post(`${base}/approve`, { user: m.name })) }, 'Approve') : null,
    owner && m.user_id !== g.owner_id
      ? h('button', { type: 'button', class: 'small danger', onclick: () => run(() => api.post(`${base}/remove`, { user: m.name })) }, 'Remove') : null,
    !owner && m.user_id === me.id
      ? h('button', { type: 'button', class: 'small', onclick: () => run(() => api.post(`${base}/leave`)) }, 'Leave') : null)));
  const invite = h('form', { class: 'inline', 'aria-label': `Invite to ${g.name}` },
    field('Invite user', 'user', { maxlength: 64 }),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    h('button', { type: 'submit' }, 'Invite'));
  onSubmit(invite, async (d) => {
    await api.post(`${base}/invite`, { user: d.get('user') });
    await redraw();
  });
  return h('section', { class: 'card', 'data-group': g.id, 'aria-label': g.name },
    h('h2', {}, g.name, ' ', h('small', { class: 'help' }, g.id)),
    owner ? invite : null,
    h('div', { class: 'scroll' }, h('table', {},
      h('thead', {}, h('tr', {}, ...['Member', 'Role', 'State', ''].map((t) => h('th', { scope: 'col' }, t)))),
      h('tbody', {}, ...rows))));
}
