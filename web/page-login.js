// Sign in: a web session (an HttpOnly cookie, and a CSRF token the page keeps).
import { api } from './api.js';
import { signedIn } from './app.js';
import { h, field, onSubmit } from './ui.js';

export function render(main) {
  const form = h('form', { class: 'card narrow', 'aria-labelledby': 'login-title' },
    h('h1', { id: 'login-title' }, 'Sign in'),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    field('User name', 'name', { autocomplete: 'username', required: true, autofocus: true }),
    field('Password', 'password', { type: 'password', autocomplete: 'current-password', required: true }),
    h('button', { type: 'submit' }, 'Sign in'));
  onSubmit(form, async (data) => {
    signedIn(await api.login(data.get('name'), data.get('password')));
  });
  main.append(form);
}
