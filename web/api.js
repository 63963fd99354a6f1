// The JSON API as the pages call it: the session cookie goes with every request (the browser
// sends it; scripts cannot read it), and every change carries the session's CSRF token.
const CSRF_KEY = 'yafrid.csrf';

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
    // "settings.width: at most 16384" names the field "width".
    const m = /^([\w.\[\]']+): /.exec(message || '');
    this.field = m ? m[1].split('.').pop().replace(/\[.*$/, '') : '';
  }
}

export function csrf() { return localStorage.getItem(CSRF_KEY) || ''; }

async function call(method, path, body, { raw = false, type = 'application/json' } = {}) {
  const headers = {};
  if (method !== 'GET' && method !== 'HEAD') headers['X-CSRF-Token'] = csrf();
  let payload;
  if (body !== undefined) {
    headers['Content-Type'] = type;
    payload = type === 'application/json' ? JSON.stringify(body) : body;
  }
  let r;
  try {
    r = await fetch(path, { method, headers, body: payload, credentials: 'same-origin' });
  } catch (e) {
    throw new ApiError(0, 'network', `the server cannot be reached (${e.message})`);
  }
  if (!r.ok) {
    let code = 'http', message = `${method} ${path}: HTTP ${r.status}`;
    try {
      const j = await r.json();
      if (j.error) ({ code, message } = j.error);
    } catch { /* not JSON */ }
    const err = new ApiError(r.status, code, message);
    if (r.status === 401) window.dispatchEvent(new CustomEvent('yafrid:signed-out'));
    throw err;
  }
  if (raw) return r;
  if (r.status === 204) return {};
  return r.json();
}

export const api = {
  get: (path) => call('GET', path),
  post: (path, body = {}) => call('POST', path, body),
  patch: (path, body) => call('PATCH', path, body),
  del: (path) => call('DELETE', path),
  blob: (path) => call('GET', path, undefined, { raw: true }).then((r) => r.blob()),
  putBytes: (path, bytes) => call('PUT', path, bytes, { type: 'application/octet-stream' }),
  // Every page of a listing (?after= the last page's next_after): the items under `key`.
  async all(path, key) {
    const items = [];
    for (let after; ;) {
      const sep = path.includes('?') ? '&' : '?';
      const page = await call('GET', after === undefined ? path : `${path}${sep}after=${encodeURIComponent(after)}`);
      items.push(...page[key]);
      if (page.next_after === undefined) return items;
      after = page.next_after;
    }
  },

  async login(name, password) {
    const r = await call('POST', '/api/v1/login', { name, password, session: true, label: 'web' });
    localStorage.setItem(CSRF_KEY, r.csrf_token);
    return r.user;
  },
  async logout() {
    try { await call('POST', '/api/v1/logout'); } finally { localStorage.removeItem(CSRF_KEY); }
  },
};

// SHA-256 of a file's bytes, as hex (the pool's blob names).
export async function sha256Hex(buffer) {
  const digest = await crypto.subtle.digest('SHA-256', buffer);
  return [...new Uint8Array(digest)].map((b) => b.toString(16).padStart(2, '0')).join('');
}

// Uploads the files the server does not have yet; returns {path: hash}. Each file is {path, file}
// (picked here) or {path, hash} (already on the server: a project submitted again).
// `progress(done, total)`.
export async function uploadScene(files, progress = () => {}) {
  const entries = [];
  for (const f of files) {
    if (f.hash && !f.file) {
      entries.push({ path: f.path, hash: f.hash, file: null });
      continue;
    }
    // Hashed one at a time; the bytes are read again to upload, so that a large scene is not
    // held in memory whole.
    entries.push({ path: f.path, file: f.file, hash: await sha256Hex(await f.file.arrayBuffer()) });
  }
  const { missing } = await api.post('/api/v1/blobs/missing', { hashes: entries.map((e) => e.hash) });
  const wanted = new Set(missing);
  const gone = entries.find((e) => !e.file && wanted.has(e.hash));
  if (gone) throw new ApiError(409, 'gone', `files: ${gone.path} is no longer on the server; add it again`);
  let done = 0;
  const total = entries.filter((e) => wanted.has(e.hash)).length;
  progress(done, total);
  for (const e of entries) {
    if (!wanted.has(e.hash)) continue;
    wanted.delete(e.hash);
    await api.putBytes(`/api/v1/blobs/${e.hash}`, await e.file.arrayBuffer());
    progress(++done, total);
  }
  return Object.fromEntries(entries.map((e) => [e.path, e.hash]));
}
