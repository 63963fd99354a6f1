// The caller's account: who it is, a new password, and its API tokens (create, list, revoke).
import { api } from './api.js';
import { h, field, onSubmit, when, toast } from './ui.js';

export async function render(main, _params, session) {
  const me = await api.get('/api/v1/me');
  main.append(h('h1', {}, 'Account'),
    h('p', {}, `Signed in as `, h('strong', {}, me.name), ` (${me.role}) since ${when(me.created_ms)}.`));

  const pw = h('form', { class: 'card', 'aria-labelledby': 'pw-title' },
    h('h2', { id: 'pw-title' }, 'Change password'),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    field('Current password', 'current_password', { type: 'password', autocomplete: 'current-password', required: true }),
    field('New password', 'password', { type: 'password', autocomplete: 'new-password', required: true, minlength: 8 },
      'At least 8 characters. Your other sessions and tokens end; this one stays.'),
    h('button', { type: 'submit' }, 'Change password'));
  onSubmit(pw, async (d) => {
    await api.post('/api/v1/me/password', { current_password: d.get('current_password'), password: d.get('password') });
    pw.reset();
    toast('Password changed.');
  });

  const list = h('tbody');
  const shown = h('p', { class: 'secret', hidden: true, role: 'status' });
  const refresh = async () => {
    const { tokens } = await api.get('/api/v1/tokens');
    list.replaceChildren(...tokens.map((t) => h('tr', { 'data-token': t.id },
      h('td', {}, t.label), h('td', {}, t.session ? 'web session' : 'API token'),
      h('td', {}, when(t.created_ms)), h('td', {}, when(t.expires_ms)),
      h('td', {}, t.current ? h('em', {}, 'this session')
        : h('button', { type: 'button', class: 'small', onclick: async () => {
          await api.del(`/api/v1/tokens/${t.id}`);
          toast(`Revoked ${t.label}.`);
          refresh();
        } }, 'Revoke')))));
  };
  const make = h('form', { class: 'inline', 'aria-label': 'New API token' },
    field('Label', 'label', { value: 'cli', maxlength: 64 }),
    field('Days', 'days', { type: 'number', value: 90, min: 1, max: 3650 }),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    h('button', { type: 'submit' }, 'Create token'));
  onSubmit(make, async (d) => {
    const t = await api.post('/api/v1/tokens', { label: d.get('label'), days: Number(d.get('days')) });
    shown.hidden = false;
    shown.replaceChildren('New token (shown once; keep it in a file for --token-file): ', h('code', {}, t.token));
    refresh();
  });
  main.append(pw, h('section', { class: 'card', 'aria-labelledby': 'tok-title' },
    h('h2', { id: 'tok-title' }, 'Tokens and sessions'), make, shown,
    h('div', { class: 'scroll' }, h('table', {},
      h('thead', {}, h('tr', {}, ...['Label', 'Kind', 'Created', 'Expires', ''].map((t) => h('th', { scope: 'col' }, t)))),
      list))));
  await refresh();
  return null;
}
