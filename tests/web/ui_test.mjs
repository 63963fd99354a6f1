// Yafrid-WEB in a real browser, headless, driven by Playwright (playwright-core) against a real
// `yafrid server` with two real providers on loopback, then a third in visual mode (--ui).
//
//   node tests/web/ui_test.mjs BUILD/yafrid BUILD/examples [ARTIFACTS] [chromium|firefox]
//
// Chromium is Debian's (/usr/bin/chromium, over CDP); Firefox is Debian's firefox-esr, driven over
// WebDriver BiDi (Playwright's moz-firefox channel), so no patched browser build is needed.
//
// Checks: sign-in; a client uploads the Cornell box with the form and watches the live image reach
// 100 % without reloading, then downloads the PNG, which equals the grid's result byte for byte;
// another client can open neither the project's page nor its files; a validation error appears
// next to its field; a cancelled project shows as cancelled; the live updates reconnect after
// the server restarts and go on; an optimized render shows its difference against level none; the
// provider's own page shows the unit it renders, and a pause stops it taking work. Screenshots of
// every page at desktop and phone sizes go to ARTIFACTS (default: BUILD/web-artifacts).
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const browserName = process.argv[5] || 'chromium';
const browsers = {
  chromium: { executable: '/usr/bin/chromium', package: 'chromium',
    launch: (pw) => pw.chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: ['--no-sandbox'] }) },
  firefox: { executable: '/usr/bin/firefox-esr', package: 'firefox-esr',
    launch: (pw) => pw.firefox.launch({ channel: 'moz-firefox', executablePath: '/usr/bin/firefox-esr', headless: true }) },
};
const chosen = browsers[browserName];
if (!chosen) {
  console.error(`FAIL unknown browser '${browserName}': chromium or firefox`);
  process.exit(1);
}
let playwright;
try {
  playwright = await import('playwright-core');
} catch {
  console.error('FAIL playwright-core is not installed: run `npm ci --prefix tests/web` (scripts/test.sh does)');
  process.exit(1);
}
if (!fs.existsSync(chosen.executable)) {
  console.error(`FAIL ${chosen.executable} is missing: install Debian's ${chosen.package} (scripts/install-deps.sh does)`);
  process.exit(1);
}
const [yafrid, examples, artifactsArg] = process.argv.slice(2);
if (!yafrid || !examples) {
  console.error('usage: node ui_test.mjs BUILD/yafrid BUILD/examples [ARTIFACTS]');
  process.exit(2);
}
const artifacts = artifactsArg || path.join(path.dirname(yafrid), 'web-artifacts');
fs.mkdirSync(artifacts, { recursive: true });
const work = fs.mkdtempSync(path.join(os.tmpdir(), 'yafrid-web-'));
const data = path.join(work, 'data');
const cornell = path.join(examples, 'cornell-box', 'cornell-box.gltf');
const children = [];
let failed = 0, passed = 0;

function check(name, ok, detail = '') {
  if (ok) {
    passed++;
    console.log(`PASS ${name}`);
  } else {
    failed++;
    console.log(`FAIL ${name}${detail ? `: ${detail}` : ''}`);
  }
}

async function step(name, fn) {
  try {
    await fn();
  } catch (e) {
    check(name, false, e.stack || e.message);
  }
}

// Processes
function start(args, log) {
  const out = fs.openSync(path.join(work, log), 'a');
  const child = spawn(yafrid, args, { stdio: ['ignore', out, out] });
  children.push(child);
  return child;
}

async function waitFor(what, fn, seconds = 30) {
  const end = Date.now() + seconds * 1000;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out waiting for ${what}`);
    await new Promise((r) => setTimeout(r, 100));
  }
}

let server = null, url = '';
async function startServer(port = 0) {
  const log = path.join(work, 'server.log');
  fs.writeFileSync(log, '');
  server = start(['server', '--listen', `127.0.0.1:${port}`, '--data', data, '--lease-seconds', '2',
    '--poll-seconds', '1', '--stats-seconds', '1'], 'server.log');
  url = await waitFor('the server to listen', () => {
    const m = /(http:\/\/127\.0\.0\.1:\d+)/.exec(fs.readFileSync(log, 'utf8'));
    return m && m[1];
  });
}
async function stopServer() {
  const gone = new Promise((r) => server.once('exit', r));
  server.kill('SIGTERM');
  await gone;
}

// The API, as an administrator or a user with a bearer token.
async function apiCall(token, method, p, body) {
  const r = await fetch(url + p, {
    method,
    headers: { Authorization: `Bearer ${token}`, 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await r.text();
  if (!r.ok) throw new Error(`${method} ${p}: HTTP ${r.status} ${text}`);
  return text ? JSON.parse(text) : {};
}
async function tokenOf(name, password) {
  const r = await fetch(`${url}/api/v1/login`, { method: 'POST', body: JSON.stringify({ name, password }) });
  return (await r.json()).token;
}

// The Browser
async function signIn(page, name, password) {
  await page.goto(`${url}/#/login`);
  await page.fill('#f-name', name);
  await page.fill('#f-password', password);
  await page.click('form button[type="submit"]');
  await page.waitForURL(/#\/projects$/);
}

// Fills the new-project form with the Cornell box and `fields` ({id: value}; a select's value for
// #f-optimization), then submits it.
async function newProject(page, fields) {
  await page.goto(`${url}/#/new`);
  await page.setInputFiles('#f-files', cornell);
  for (const [id, value] of Object.entries(fields)) {
    if (id === 'f-optimization') await page.selectOption(`#${id}`, value);
    else if (id === 'f-quote') await page.check(`#${id}`);
    else await page.fill(`#${id}`, value);
  }
  await page.click('form button[type="submit"]');
}

// Over WebDriver BiDi, Playwright's own script in the page adds <style> elements, which our CSP
// refuses and Firefox reports as page errors. The pages never add one (Chromium, whose driver
// bypasses the CSP, would report theirs), so in Firefox these reports are the driver's.
function driversOwn(message) {
  return browserName === 'firefox' && /blocked an inline style \(style-src-elem\)/.test(message);
}

async function shoot(page, name) {
  for (const [size, viewport] of [['desktop', { width: 1280, height: 800 }], ['phone', { width: 390, height: 844 }]]) {
    await page.setViewportSize(viewport);
    await page.waitForTimeout(150);
    await page.screenshot({ path: path.join(artifacts, `${name}-${size}.png`), fullPage: true });
  }
  await page.setViewportSize({ width: 1280, height: 800 });
}

async function main() {
  fs.mkdirSync(data, { recursive: true });
  execFileSync(yafrid, ['admin', 'create-user', 'admin', '--role', 'administrator', '--no-password', '--data', data]);
  const adminTokenFile = path.join(work, 'admin.token');
  execFileSync(yafrid, ['admin', 'create-token', 'admin', '--data', data, '-o', adminTokenFile]);
  const admin = fs.readFileSync(adminTokenFile, 'utf8').trim();
  await startServer();

  // The administrator makes a client, a second client and a provider account; two machines of
  // the provider account render.
  await apiCall(admin, 'POST', '/api/v1/users', { name: 'cleo', role: 'client', password: 'cleo password' });
  await apiCall(admin, 'POST', '/api/v1/users', { name: 'carl', role: 'client', password: 'carl password' });
  await apiCall(admin, 'POST', '/api/v1/users', { name: 'pia', role: 'provider', password: 'pia password' });
  const providerToken = path.join(work, 'pia.token');
  fs.writeFileSync(providerToken, await tokenOf('pia', 'pia password'), { mode: 0o600 });
  const providers = () => ['A', 'B'].map((name) => start(['provider', '--server', url, '--name', name, '--threads', '1',
    '--token-file', providerToken, '--cache', path.join(work, `cache-${name}`)], `provider-${name}.log`));
  const machines = providers();

  const browser = await chosen.launch(playwright);
  const cleo = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true });
  const page = await cleo.newPage();
  const pageErrors = [];
  page.on('pageerror', (e) => { if (!driversOwn(e.message)) pageErrors.push(e.message); });
  // Errors the pages' own code logs or throws (the browser's notes on answers such as the 401 of
  // a wrong password, which the pages show, are not).
  page.on('console', (m) => {
    if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) pageErrors.push(m.text());
  });
  let projectId = '';

  await step('sign_in', async () => {
    await page.goto(url);
    await page.waitForURL(/#\/login$/);
    await shoot(page, 'login');
    await page.fill('#f-name', 'cleo');
    await page.fill('#f-password', 'wrong password');
    await page.click('form button[type="submit"]');
    const shown = page.locator('.form-error');
    await shown.waitFor({ state: 'visible' });
    const err = await shown.textContent();
    check('a_wrong_password_is_said', /wrong user name or password/.test(err), err);
    await page.fill('#f-password', 'cleo password');
    await page.click('form button[type="submit"]');
    await page.waitForURL(/#\/projects$/);
    check('signs_in_to_the_projects_page', (await page.textContent('[data-testid="who"]')).includes('cleo'));
  });

  await step('upload_and_watch', async () => {
    await page.click('a[href="#/new"]');
    await page.setInputFiles('#f-files', cornell);
    await page.fill('#f-width', '96');
    await page.fill('#f-height', '96');
    await page.fill('#f-spp', '32');
    await page.fill('#f-max_depth', '4');
    await page.fill('#f-workunit', '24');
    await shoot(page, 'new-project');
    await page.click('form button[type="submit"]');
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    projectId = page.url().split('/').pop();
    const before = await page.evaluate(() => performance.getEntriesByType('navigation').length);
    await page.waitForFunction(() => document.querySelector('[data-testid="live-progress"]')?.dataset.value === '100',
      null, { timeout: 180000 });
    const after = await page.evaluate(() => performance.getEntriesByType('navigation').length);
    check('live_image_reaches_100_percent_without_reloading', before === after && before === 1);
    await page.waitForSelector('.page-head [data-state="done"]');
    check('project_shows_done', true);
    await page.hover('[data-testid="frame"]', { position: { x: 20, y: 20 } });
    const tip = await page.textContent('.tip');
    check('hovering_a_tile_names_its_provider', /Provider prov-/.test(tip), tip);
    await page.click('details.units summary');
    await shoot(page, 'project');
    const [download] = await Promise.all([page.waitForEvent('download'), page.click('[data-testid="download-png"]')]);
    const saved = path.join(work, 'download.png');
    await download.saveAs(saved);
    const grid = Buffer.from(await (await fetch(`${url}/api/v1/projects/${projectId}/result?format=png`,
      { headers: { Authorization: `Bearer ${admin}` } })).arrayBuffer());
    const got = fs.readFileSync(saved);
    check('downloaded_png_equals_the_grids_result', got.length > 0 && Buffer.compare(got, grid) === 0,
      `${got.length} bytes vs ${grid.length}`);
  });

  await step('list_and_account', async () => {
    await page.click('a[href="#/projects"]');
    await page.waitForSelector(`tr[data-project="${projectId}"]`);
    check('the_list_shows_the_project_done', (await page.textContent(`tr[data-project="${projectId}"]`)).includes('done'));
    await shoot(page, 'projects');
    await page.click('a[href="#/account"]');
    await page.waitForSelector('tr[data-token]');
    await shoot(page, 'account');
  });

  await step('rerun', async () => {
    await page.goto(`${url}/#/projects/${projectId}`);
    await page.click('[data-testid="rerun"]');
    await page.waitForURL(/#\/new\/p-[\w-]+$/);
    check('re_run_keeps_the_scene_on_the_server', (await page.textContent('[data-testid="files"]')).includes('on the server'));
    check('re_run_keeps_the_settings', (await page.inputValue('#f-width')) === '96');
    await page.fill('#f-spp', '8');
    await page.click('form button[type="submit"]');
    await page.waitForURL((u) => /#\/projects\/p-[\w-]+$/.test(u.hash) && !u.hash.endsWith(projectId), { timeout: 30000 });
    const again = page.url().split('/').pop();
    await page.waitForFunction(() => document.querySelector('[data-testid="live-progress"]')?.dataset.value === '100',
      null, { timeout: 180000 });
    const [a, b] = await Promise.all([projectId, again].map((id) => apiCall(admin, 'GET', `/api/v1/projects/${id}/scene`)));
    // Every tile in is not yet done: the server still composes the image (slow under
    // ThreadSanitizer).
    const p = await waitFor('the re-run to be done', async () => {
      const q = await apiCall(admin, 'GET', `/api/v1/projects/${again}`);
      return q.state === 'done' && q;
    }, 60);
    check('the_re_run_renders_the_same_scene_with_the_changed_settings',
      JSON.stringify(a) === JSON.stringify(b) && p.settings.spp === 8 && p.state === 'done', JSON.stringify([a, b, p.settings]));
  });

  await step('photons_and_import_warnings', async () => {
    // A scene without light: the server takes it with a warning, which the project's page shows
    // once; photons asked for in the form make a photon unit, shown with the settings.
    const tri = path.join(work, 'tri.obj');
    fs.writeFileSync(tri, 'v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n');
    await page.goto(`${url}/#/new`);
    await page.setInputFiles('#f-files', tri);
    for (const [id, value] of [['f-width', '16'], ['f-height', '16'], ['f-spp', '2'], ['f-photons', '5000'], ['f-photon_radius', '0.05']])
      await page.fill(`#${id}`, value);
    await page.selectOption('#f-pixel_filter', 'importance');
    await page.click('form button[type="submit"]');
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    const id = page.url().split('/').pop();
    const notice = page.locator('[data-testid="warnings"]');
    await notice.waitFor();
    check('import_warnings_are_shown_after_submitting', /no light/.test(await notice.textContent()), await notice.textContent());
    await page.waitForSelector('.page-head [data-state="done"]', { timeout: 120000 });
    const settings = await page.textContent('[data-figure="Settings"]');
    check('the_photon_count_is_in_the_settings', settings.includes('5000 photons per frame'), settings);
    check('the_pixel_filter_is_in_the_settings', settings.includes('pixel filter importance-sampled'), settings);
    const p = await apiCall(admin, 'GET', `/api/v1/projects/${id}/units`);
    const kinds = p.units.map((u) => u.kind);
    check('the_form_makes_a_photon_unit', kinds.filter((k) => k === 'photons').length === 1, JSON.stringify(kinds));
    const q = await apiCall(admin, 'GET', `/api/v1/projects/${id}`);
    check('the_form_sends_the_photon_settings', q.settings.photons === 5000 && q.settings.photon_radius === 0.05,
      JSON.stringify(q.settings));
    check('the_form_sends_the_pixel_filter', q.settings.pixel_filter === 'importance', JSON.stringify(q.settings));
    await page.reload();
    await page.waitForSelector('.page-head [data-state="done"]');
    check('import_warnings_are_shown_once', await page.locator('[data-testid="warnings"]').count() === 0);
  });

  await step('groups', async () => {
    await page.click('a[href="#/groups"]');
    await page.fill('#f-name', 'studio');
    await page.click('form[aria-label="New group"] button');
    const group = page.locator('section[data-group]');
    await group.waitFor();
    await page.fill('section[data-group] #f-user', 'carl');
    await page.click('section[data-group] form button');
    await page.waitForSelector('tr[data-member="carl"] [data-state="invited"]');
    check('a_client_creates_a_group_and_invites', true);
    await page.fill('section[data-group] #f-user', 'nobody-here');
    await page.click('section[data-group] form button');
    const err = page.locator('section[data-group] .form-error');
    await err.waitFor({ state: 'visible' });
    check('inviting_an_unknown_user_is_said', /nobody-here/.test(await err.textContent()), await err.textContent());
    await shoot(page, 'groups');
  });

  await step('administrator_and_provider_pages', async () => {
    const adminContext = await browser.newContext();
    const ap = await adminContext.newPage();
    // The administrator signs in with a password an administrator set for it.
    await apiCall(admin, 'POST', '/api/v1/users', { name: 'ada', role: 'administrator', password: 'ada password' });
    await signIn(ap, 'ada', 'ada password');
    await ap.click('a[href="#/admin"]');
    await ap.waitForSelector('tr[data-user="cleo"]');
    await ap.fill('form[aria-label="New user"] #f-name', 'dora');
    await ap.fill('form[aria-label="New user"] #f-password', 'dora password');
    await ap.click('form[aria-label="New user"] button');
    await ap.waitForSelector('tr[data-user="dora"]');
    check('an_administrator_creates_a_user', true);
    await ap.fill('form[aria-label="New user"] #f-name', 'bad name!');
    await ap.click('form[aria-label="New user"] button');
    const err = ap.locator('form[aria-label="New user"] .field-error:not([hidden]), form[aria-label="New user"] .form-error:not([hidden])');
    await err.first().waitFor();
    check('a_bad_user_name_is_said', (await err.first().textContent()).length > 0);
    await ap.waitForSelector('[data-figure="Providers online"]:text("2")', { timeout: 15000 });
    check('the_system_figures_show_two_providers_online', true);
    // The charts draw the server's samples (one a second here), which saw the renders above.
    await ap.waitForFunction(() => /The last hour: \d+ samples/.test(document.querySelector('#sys-title').nextElementSibling.textContent),
      null, { timeout: 15000 });
    const done = await ap.evaluate(async () => (await (await fetch('/api/v1/system/history?minutes=60')).json())
      .samples.reduce((a, x) => a + x.units_done, 0));
    check('the_system_history_counts_the_units_done', done >= 16, `${done} units`);
    await shoot(ap, 'admin');
    await ap.click('a[href="#/machines"]');
    await ap.waitForSelector('tr[data-machine]');
    check('the_administrator_sees_both_machines', (await ap.locator('tr[data-machine]').count()) === 2);
    await adminContext.close();
    // The provider account sees its own machines and their figures.
    const pc = await browser.newContext();
    const pp = await pc.newPage();
    await pp.goto(`${url}/#/login`);
    await pp.fill('#f-name', 'pia');
    await pp.fill('#f-password', 'pia password');
    await pp.click('form button[type="submit"]');
    await pp.waitForURL(/#\/machines$/);
    await pp.waitForSelector('tr[data-machine]');
    const totals = await pp.textContent('[data-testid="machine-totals"]');
    check('a_provider_account_sees_its_machines_and_their_units', /2 machines, \d+ units done/.test(totals) && !/ 0 units done/.test(totals), totals);
    await pp.waitForFunction(() => [...document.querySelectorAll('[data-testid="units-24h"]')].every((e) => /\d+ units/.test(e.textContent)));
    const last24 = await pp.$$eval('[data-testid="units-24h"]', (es) => es.map((e) => parseInt(e.textContent, 10)));
    check('each_machines_last_day_counts_its_units', last24.length === 2 && last24.reduce((a, x) => a + x, 0) >= 16, JSON.stringify(last24));
    await shoot(pp, 'machines');
    await pc.close();
  });

  await step('another_client', async () => {
    const carlContext = await browser.newContext();
    const carl = await carlContext.newPage();
    await signIn(carl, 'carl', 'carl password');
    check('another_clients_list_is_empty', (await carl.locator(`tr[data-project="${projectId}"]`).count()) === 0);
    await carl.goto(`${url}/#/projects/${projectId}`);
    const text = await carl.waitForSelector('.notice.error').then((e) => e.textContent());
    check('another_client_cannot_open_the_project_page', /no project/.test(text), text);
    const status = await carl.evaluate(async (id) => (await fetch(`/api/v1/projects/${id}/result?format=png`)).status, projectId);
    check('another_client_cannot_fetch_its_files', status === 404, `HTTP ${status}`);
    const unit = await carl.evaluate(async (id) => (await fetch(`/api/v1/projects/${id}/units/1/image`)).status, projectId);
    check('another_client_cannot_fetch_its_tiles', unit === 404, `HTTP ${unit}`);
    await carlContext.close();
  });

  await step('validation_error', async () => {
    await newProject(page, { 'f-width': '0' });
    const err = page.locator('#err-width');
    await err.waitFor({ state: 'visible' });
    const text = await err.textContent();
    check('a_validation_error_appears_next_to_its_field', /width/.test(text), text);
    check('the_field_is_marked_invalid', (await page.getAttribute('#f-width', 'aria-invalid')) === 'true');
    await shoot(page, 'new-project-error');
  });

  await step('magarro', async () => {
    await newProject(page, { 'f-width': '96', 'f-height': '96', 'f-spp': '16', 'f-workunit': 'auto',
      'f-optimization': 'normal' });
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    await page.waitForFunction(() => document.querySelector('[data-testid="live-progress"]')?.dataset.value === '100',
      null, { timeout: 180000 });
    await page.waitForSelector('figure.analysis img', { state: 'visible' });
    const loaded = await page.evaluate(() => document.querySelector('figure.analysis img').decode().then(() => true, () => false));
    check('a_magarro_project_shows_its_importance_map', loaded);
    // The share is shown once the project is done (its render's CPU time is known).
    const shared = await page.waitForFunction(() => /CPU \([0-9.]+ % of the render\)/.test(
      document.querySelector('dd[data-figure="Analysis"]')?.textContent || ''), null, { timeout: 20000 })
      .then(() => true, () => false);
    check('a_magarro_project_shows_what_its_analysis_cost', shared,
      await page.textContent('dd[data-figure="Analysis"]'));
    // Figure 7 f: nothing to compare with until the same render exists at level none.
    await page.waitForSelector('[data-testid="difference"] figcaption a[href^="#/new/"]');
    check('an_optimized_render_offers_a_render_at_level_none', true);
    const optimizedUrl = page.url();
    await page.click('[data-testid="difference"] figcaption a[href^="#/new/"]');
    await page.waitForSelector('#f-optimization');
    await page.selectOption('#f-optimization', 'none');
    await page.click('form button[type="submit"]');
    await page.waitForURL((u) => /#\/projects\/p-[\w-]+$/.test(u.href) && u.href !== optimizedUrl, { timeout: 30000 });
    await page.waitForFunction(() => document.querySelector('[data-testid="live-progress"]')?.dataset.value === '100',
      null, { timeout: 180000 });
    await page.goto(optimizedUrl);
    await page.waitForSelector('[data-testid="difference"] img:not([hidden])', { timeout: 20000 });
    const shown = await page.evaluate(() => document.querySelector('[data-testid="difference"] img').decode().then(() =>
      document.querySelector('[data-testid="difference"] img').naturalWidth, () => 0));
    const caption = await page.textContent('[data-testid="difference"] figcaption');
    check('an_optimized_render_shows_its_difference_from_level_none', shown === 96 && /PSNR .* dB/.test(caption), caption);
    await shoot(page, 'project-magarro');
  });

  await step('quote', async () => {
    await newProject(page, { 'f-width': '96', 'f-height': '96', 'f-spp': '16', 'f-quote': 'yes' });
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    await page.waitForSelector('.page-head [data-state="quoted"]', { timeout: 120000 });
    const quote = await page.textContent('dd[data-figure="Quote: very-big"]');
    check('a_quote_shows_every_levels_predicted_time', /CPU/.test(quote) &&
      (await page.locator('dd[data-figure^="Quote: "]').count()) === 6, quote);
    const units = await page.textContent('dd[data-figure="Units"]');
    check('a_quote_renders_nothing', /^1 of 1 done/.test(units), units);
    // A deadline: the page says what the Analyst chose for it.
    await newProject(page, { 'f-width': '64', 'f-height': '64', 'f-spp': '4', 'f-deadline_seconds': '6' });
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    await page.waitForFunction(() => /at \d+ spp \(asked: none, 4 spp\)/.test(
      document.querySelector('dd[data-figure="Deadline"]')?.textContent || ''), null, { timeout: 60000 });
    check('a_deadline_project_shows_the_level_and_samples_chosen', true);
    await page.waitForFunction(() => document.querySelector('[data-testid="live-progress"]')?.dataset.value === '100',
      null, { timeout: 120000 });
  });

  await step('cancel', async () => {
    await newProject(page, { 'f-width': '320', 'f-height': '320', 'f-spp': '512' });
    await page.waitForURL(/#\/projects\/p-[\w-]+$/, { timeout: 30000 });
    await page.click('.actions button:text("Cancel")');
    await page.waitForSelector('.page-head [data-state="cancelled"]', { timeout: 20000 });
    check('a_cancelled_project_shows_as_cancelled', true);
  });

  await step('reconnect', async () => {
    await page.goto(`${url}/#/projects`);
    await page.waitForSelector('[data-testid="live-status"][data-state="live"]');
    const port = new URL(url).port;
    await stopServer();
    await page.waitForSelector('[data-testid="live-status"][data-state="reconnecting"]', { timeout: 20000 });
    check('the_page_sees_the_server_go', true);
    await startServer(port);
    await page.waitForSelector('[data-testid="live-status"][data-state="live"]', { timeout: 30000 });
    check('live_updates_reconnect_after_a_server_restart', true);
    // And they flow: a project submitted now (by the CLI) appears without a reload.
    const cleoToken = path.join(work, 'cleo.token');
    fs.writeFileSync(cleoToken, await tokenOf('cleo', 'cleo password'), { mode: 0o600 });
    const id = execFileSync(yafrid, ['submit', cornell, '--server', url, '--token-file', cleoToken,
      '--width', '32', '--height', '32', '--spp', '1'], { encoding: 'utf8' }).trim();
    await page.waitForSelector(`tr[data-project="${id}"]`, { timeout: 20000 });
    check('updates_flow_after_reconnecting', true);
  });

  await step('provider_page', async () => {
    // The two machines leave; one in visual mode (yafrid provider --ui) takes over.
    await Promise.all(machines.map((m) => { const gone = new Promise((r) => m.once('exit', r)); m.kill('SIGTERM'); return gone; }));
    const log = path.join(work, 'provider-C.log');
    start(['provider', '--server', url, '--name', 'C', '--threads', '1', '--token-file', providerToken,
      '--cache', path.join(work, 'cache-C'), '--ui', '127.0.0.1:0'], 'provider-C.log');
    const pageUrl = await waitFor('the provider page', () => {
      const m = /provider page at (http:\/\/127\.0\.0\.1:\d+\/)/.exec(fs.readFileSync(log, 'utf8'));
      return m && m[1];
    });
    const status = async () => (await fetch(`${pageUrl}api/status`)).json();
    const cleoToken = path.join(work, 'cleo.token');
    const id = execFileSync(yafrid, ['submit', cornell, '--server', url, '--token-file', cleoToken,
      '--width', '192', '--height', '128', '--spp', '256', '--workunit', '64'], { encoding: 'utf8' }).trim();
    const mine = await browser.newPage();
    mine.on('pageerror', (e) => { if (!driversOwn(e.message)) pageErrors.push(`provider page: ${e.message}`); });
    await mine.goto(pageUrl);
    await mine.waitForSelector('#machine [data-state="rendering"]', { timeout: 30000 });
    await mine.waitForFunction(() => {
      const img = document.getElementById('preview');
      return img && !img.hidden && img.complete && img.naturalWidth === 64;
    }, null, { timeout: 20000 });
    const unit = await mine.textContent('#unit');
    check('the_provider_page_shows_the_unit_it_renders', unit.includes(id) && unit.includes('256 per pixel'), unit);
    check('the_provider_page_shows_its_picture', true);
    await shoot(mine, 'provider');
    // Pause: the unit in hand finishes, then no more is taken while the project still waits.
    await mine.click('#pause');
    await mine.waitForSelector('#machine [data-state="paused"]');
    // Finished means uploaded: the unit leaves the page when its render ends, and the count of
    // units done moves when the server has taken the upload.
    await waitFor('the unit in hand to finish', async () => {
      const s = await status();
      return s.unit === null && !['rendering', 'uploading', 'reporting failure'].includes(s.state);
    }, 30);
    const before = (await status()).units_done;
    await new Promise((r) => setTimeout(r, 3000));
    const after = await status();
    const project = await apiCall(await tokenOf('cleo', 'cleo password'), 'GET', `/api/v1/projects/${id}`);
    check('a_paused_provider_takes_no_work', after.unit === null && after.units_done === before &&
      project.state !== 'done', `${before} -> ${after.units_done}, project ${project.state}`);
    check('the_page_says_it_is_paused', (await mine.textContent('#idle')).includes('Paused'));
    // The settings form: a refused value is shown at its field; a good one applies.
    await mine.fill('#f-threads', '4096');
    await mine.click('#settings button[type="submit"]');
    await mine.waitForSelector('#err-threads:not([hidden])');
    check('a_refused_setting_is_shown_at_its_field', /between 1 and/.test(await mine.textContent('#err-threads')));
    await mine.fill('#f-threads', '1');
    await mine.fill('#f-hours', '8-20');
    await mine.click('#settings button[type="submit"]');
    await waitFor('the hours to apply', async () => (await status()).hours === '08:00-20:00', 10);
    check('settings_apply_from_the_page', true);
    // The page has the first change's answer (the provider applies a change before it answers):
    // the next change starts from a settled form.
    await mine.waitForSelector('#settings button[type="submit"]:not([disabled])');
    await mine.fill('#f-hours', '');
    await mine.click('#settings button[type="submit"]');
    await waitFor('all day again', async () => (await status()).hours === '', 10).catch(async (e) => {
      const form = await mine.evaluate(() => JSON.stringify({
        threads: document.getElementById('f-threads').value, hours: document.getElementById('f-hours').value,
        errors: [...document.querySelectorAll('#settings .field-error, #settings .form-error')].map((x) => x.textContent),
      }));
      throw new Error(`${e.message}; the form: ${form}; the provider: ${JSON.stringify(await status())}`);
    });
    // Resume: the project is finished.
    await mine.click('#pause');
    await mine.waitForSelector('#machine [data-state]:not([data-state="paused"])');
    const cleo = await tokenOf('cleo', 'cleo password');
    // One thread from here on: under ThreadSanitizer, beside the grid's fault test, a unit takes
    // a minute (a second without it).
    await waitFor('the project to finish', async () =>
      (await apiCall(cleo, 'GET', `/api/v1/projects/${id}`)).state === 'done', 400);
    check('a_resumed_provider_finishes_the_project', true);
    await mine.waitForFunction(() => document.querySelectorAll('#recent tr').length >= 2);
    check('the_provider_page_lists_its_recent_units', true);
    // Its figures on the server (units done today, validation) arrive within a few seconds.
    await mine.waitForFunction(() => /today [4-9]/.test(document.getElementById('on-server').textContent),
      null, { timeout: 20000 }).catch(() => {});
    const onServer = await mine.textContent('#on-server');
    check('the_provider_page_shows_its_figures_on_the_server', /today [4-9]/.test(onServer) && /agreed/.test(onServer), onServer);
    await mine.close();
  });

  check('no_errors_in_the_pages', pageErrors.length === 0, pageErrors.join(' | '));
  await browser.close();
}

try {
  await main();
} catch (e) {
  check('the_test_ran_to_its_end', false, e.stack || e.message);
} finally {
  for (const c of children) if (c.exitCode === null) c.kill('SIGKILL');
  if (failed) {
    for (const log of fs.readdirSync(work).filter((f) => f.endsWith('.log'))) {
      console.log(`--- ${log} (last lines)`);
      console.log(fs.readFileSync(path.join(work, log), 'utf8').split('\n').slice(-15).join('\n'));
    }
  }
  fs.rmSync(work, { recursive: true, force: true });
  console.log(`${passed} passed, ${failed} failed (screenshots in ${artifacts})`);
  process.exit(failed ? 1 : 0);
}
