// Yafrid-WEB: one page, routed by the URL's fragment (#/projects/ID), speaking the server's JSON
// API with the session cookie. Each page is a module: render(main, params) returns an optional
// cleanup (closing its live-update stream) that runs when the route changes.
import { api } from './api.js';
import { h, toast } from './ui.js';
import * as login from './page-login.js';
import * as projects from './page-projects.js';
import * as create from './page-new.js';
import * as project from './page-project.js';
import * as account from './page-account.js';
import * as groups from './page-groups.js';
import * as machines from './page-machines.js';
import * as admin from './page-admin.js';

const routes = [
  [/^#\/login$/, login, null],
  [/^#\/projects$/, projects, 'any'],
  [/^#\/new$/, create, 'client'],
  [/^#\/new\/([\w-]+)$/, create, 'client'],
  [/^#\/projects\/([\w-]+)$/, project, 'client'],
  [/^#\/account$/, account, 'any'],
  [/^#\/groups$/, groups, 'any'],
  [/^#\/machines$/, machines, 'provider'],
  [/^#\/admin$/, admin, 'administrator'],
];

export const session = { user: null };
let cleanup = null;
let generation = 0;  // a page that finishes rendering after the route changed is dropped

function nav() {
  const n = document.getElementById('nav');
  const who = document.getElementById('who');
  n.replaceChildren();
  who.replaceChildren();
  const u = session.user;
  if (!u) return;
  const links = [];
  if (u.role !== 'provider') links.push(['#/projects', 'Projects'], ['#/new', 'New project']);
  if (u.role !== 'client') links.push(['#/machines', u.role === 'provider' ? 'My machines' : 'Machines']);
  links.push(['#/groups', 'Groups']);
  if (u.role === 'administrator') links.push(['#/admin', 'Administration']);
  links.push(['#/account', 'Account']);
  for (const [href, text] of links) {
    const current = location.hash === href || (href === '#/projects' && location.hash.startsWith('#/projects/'));
    n.append(h('a', { href, 'aria-current': current ? 'page' : null }, text));
  }
  who.append(h('span', { class: 'user', 'data-testid': 'who' }, `${u.name} (${u.role})`),
    h('button', { class: 'link', type: 'button', onclick: signOut }, 'Sign out'));
}

async function signOut() {
  await api.logout().catch(() => {});
  session.user = null;
  location.hash = '#/login';
}

// Where a user starts: a provider account at its machines, others at their projects.
function home() {
  return session.user && session.user.role === 'provider' ? '#/machines' : '#/projects';
}

export function signedIn(user) {
  session.user = user;
  const back = sessionStorage.getItem('yafrid.after-login');
  sessionStorage.removeItem('yafrid.after-login');
  location.hash = back && back !== '#/login' ? back : home();
}

async function route() {
  const mine = ++generation;
  if (cleanup) cleanup();
  cleanup = null;
  const main = document.getElementById('main');
  const hash = location.hash || home();
  const match = routes.find(([re]) => re.test(hash));
  if (!match) {
    location.hash = home();
    return;
  }
  const [re, page, need] = match;
  if (need && !session.user) {
    try {
      session.user = await api.get('/api/v1/me');
    } catch {
      sessionStorage.setItem('yafrid.after-login', hash);
      location.hash = '#/login';
      return;
    }
  }
  const role = session.user ? session.user.role : '';
  const refused = (need === 'client' && role === 'provider') || (need === 'provider' && role === 'client') ||
    (need === 'administrator' && role !== 'administrator');
  if (refused) {
    main.replaceChildren(h('p', { class: 'notice' }, `This page is not for the role ${role}.`));
    nav();
    return;
  }
  if (mine !== generation) return;
  nav();
  // Each page renders into a fresh container; it replaces the last only if no other route came
  // meanwhile (else its streams and timers are closed at once).
  const view = h('div');
  const params = hash.match(re).slice(1);
  let done = null;
  try {
    done = (await page.render(view, params, session)) || null;
  } catch (e) {
    view.replaceChildren(h('p', { class: 'notice error', role: 'alert' }, e.message));
  }
  if (mine !== generation) {
    if (done) done();
    return;
  }
  cleanup = done;
  main.replaceChildren(view);
  main.focus({ preventScroll: true });
}

window.addEventListener('hashchange', route);
// The skip link moves the focus; following it as a link would change the route.
document.querySelector('.skip').addEventListener('click', (e) => {
  e.preventDefault();
  document.getElementById('main').focus();
});
window.addEventListener('yafrid:signed-out', () => {
  // Only a session that was signed in can end (the first look at /api/v1/me is not one).
  if (location.hash === '#/login' || !session.user) return;
  session.user = null;
  toast('Your session ended: sign in again.');
  sessionStorage.setItem('yafrid.after-login', location.hash);
  location.hash = '#/login';
});
route();
