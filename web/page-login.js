// Sign in: a web session (an HttpOnly cookie, and a CSRF token the page keeps).
import { api } from './api.js';
import { signedIn } from './app.js';
import { h, field, showError, clearErrors } from './ui.js';

export function render(main) {
  const form = h('form', { class: 'card narrow', 'aria-labelledby': 'login-title' },
    h('h1', { id: 'login-title' }, 'Sign in'),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    field('User name', 'name', { autocomplete: 'username', required: true, autofocus: true }),
    field('Password', 'password', { type: 'password', autocomplete: 'current-password', required: true }),
    h('button', { type: 'submit' }, 'Sign in'));
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clearErrors(form);
    const data = new FormData(form);
    try {
      signedIn(await api.login(data.get('name'), data.get('password')));
    } catch (err) {
      showError(form, err);
    }
  });
  main.append(form);
}
