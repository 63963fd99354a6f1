// A new project: scene files by drag and drop or by the file pickers (a .gltf with its .bin and
// textures, an OBJ with its MTL and textures), and the render settings. The browser checks
// nothing itself (novalidate): the server's errors appear next to the field they name.
import { api, uploadScene } from './api.js';
import { h, field, showError, clearErrors } from './ui.js';

const SCENE = /\.(gltf|glb|obj|ply)$/i;
// Fields of the server's messages that the form shows under another input.
const FIELD_OF = { frame_first: 'frames', frame_last: 'frames', partition: 'workunit', entry: 'files' };
// The numeric settings the form sends as they are (and fills in again for a re-run).
const SETTINGS = ['width', 'height', 'spp', 'light_samples', 'max_depth', 'photons', 'photon_radius', 'overlap', 'priority'];

export async function render(main, [againId]) {
  let files = [];  // {path, file} picked here, or {path, hash} already on the server
  // Submitting a project again: its scene and settings, to change before submitting.
  const again = againId
    ? await Promise.all([api.get(`/api/v1/projects/${againId}`), api.get(`/api/v1/projects/${againId}/scene`)])
    : null;
  const { groups } = await api.get('/api/v1/groups').catch(() => ({ groups: [] }));
  const list = h('ul', { class: 'files', 'data-testid': 'files' });
  const entry = h('select', { id: 'f-entry', name: 'entry', 'aria-describedby': 'err-entry' });
  const showFiles = () => {
    list.replaceChildren(...files.map((f) => h('li', {},
      f.file ? `${f.path} (${(f.file.size / 1024).toFixed(1)} KiB)` : `${f.path} (on the server)`)));
    const scenes = files.filter((f) => SCENE.test(f.path));
    entry.replaceChildren(...scenes.map((f) => h('option', { value: f.path }, f.path)));
    const name = form.querySelector('[name="name"]');
    if (scenes.length && !name.value) name.value = scenes[0].path.replace(/^.*\//, '').replace(SCENE, '');
  };
  const add = (picked, folder = false) => {
    for (const file of picked) {
      // A folder's files keep their paths below it (textures/wood.png), as the scene names them.
      const path = folder && file.webkitRelativePath
        ? file.webkitRelativePath.split('/').slice(1).join('/') : file.name;
      files = files.filter((f) => f.path !== path).concat([{ path, file }]);
    }
    showFiles();
  };
  const picker = h('input', { type: 'file', id: 'f-files', name: 'files', multiple: true,
    'aria-describedby': 'err-files', onchange: (e) => add(e.target.files) });
  const folder = h('input', { type: 'file', id: 'f-folder', webkitdirectory: true, 'aria-label': 'Choose a folder',
    onchange: (e) => add(e.target.files, true) });
  const drop = h('div', { class: 'drop', tabindex: 0, role: 'group', 'aria-label': 'Scene files' },
    h('p', {}, 'Drop the scene and its files here, or ',
      h('label', { for: 'f-files', class: 'button-like' }, 'choose files'), ' / ',
      h('label', { for: 'f-folder', class: 'button-like' }, 'a folder'), '.'),
    picker, folder, list,
    h('p', { class: 'field-error', id: 'err-files', role: 'alert', hidden: true }));
  drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', async (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    // A dropped folder is walked: its files keep their paths below it.
    const entries = [...e.dataTransfer.items].map((i) => i.webkitGetAsEntry && i.webkitGetAsEntry()).filter(Boolean);
    if (!entries.some((en) => en.isDirectory)) return add(e.dataTransfer.files);
    const found = [];
    // `below`: the entry's path under the dropped folder ('' for the folder itself).
    const walk = async (en, below) => {
      if (en.isFile) {
        found.push({ path: below, file: await new Promise((ok, fail) => en.file(ok, fail)) });
        return;
      }
      const reader = en.createReader();
      for (;;) {
        const batch = await new Promise((ok, fail) => reader.readEntries(ok, fail));
        if (!batch.length) break;
        for (const child of batch) await walk(child, below ? `${below}/${child.name}` : child.name);
      }
    };
    for (const en of entries) await walk(en, en.isDirectory ? '' : en.name);
    for (const f of found) files = files.filter((x) => x.path !== f.path).concat([f]);
    showFiles();
  });

  const number = (label, name, value, help) => field(label, name, { type: 'number', value, inputmode: 'numeric' }, help);
  const status = h('p', { class: 'upload-status', role: 'status' });
  const form = h('form', { class: 'card', novalidate: true, 'aria-labelledby': 'new-title' },
    h('h1', { id: 'new-title' }, 'New project'),
    h('p', { class: 'form-error', role: 'alert', hidden: true }),
    drop,
    h('div', { class: 'field' }, h('label', { for: 'f-entry' }, 'Scene file'), entry,
      h('p', { class: 'field-error', id: 'err-entry', role: 'alert', hidden: true })),
    field('Name', 'name', { maxlength: 256 }),
    h('fieldset', {}, h('legend', {}, 'Image'),
      number('Width', 'width', 640), number('Height', 'height', 480),
      number('Samples per pixel', 'spp', 64), number('Light samples', 'light_samples', 1),
      number('Maximum depth', 'max_depth', 8),
      field('Pixel filter', 'pixel_filter', { tag: 'select', value: 'splat', options:
        [['splat', 'splat (less noise)'], ['importance', 'importance sampled']] },
        'Splat: each sample counts in the 3×3 pixels around it; a work unit traces one pixel more around it. Importance sampled: each sample in its own pixel, independent noise.'),
      field('Frames', 'frames', { placeholder: 'e.g. 0-23 (empty: the first)' }, 'An animation: first-last.')),
    h('fieldset', {}, h('legend', {}, 'Caustics'),
      number('Photons per frame', 'photons', 0, 'Light through mirrors and glass from a photon map (0: none; e.g. 200000).'),
      field('Photon radius', 'photon_radius', { type: 'number', value: 0, step: 'any', min: 0, inputmode: 'decimal' },
        'Of the estimate, in scene units (0: automatic).')),
    h('fieldset', {}, h('legend', {}, 'Work units'),
      field('Work unit', 'workunit', { value: '128' }, 'Tile size in pixels, "frame" (whole frames) or "auto" (MAgArRO).'),
      number('Overlap (pixels)', 'overlap', 4),
      field('Optimization', 'optimization', { tag: 'select', value: 'none', options:
        [['none', 'none'], ['very-small', 'very small'], ['small', 'small'], ['normal', 'normal'],
          ['big', 'big'], ['very-big', 'very big']] }, 'Above none, MAgArRO tunes each task (needs work unit auto).'),
      field('Group', 'group', { tag: 'select', value: '', options:
        [['', 'public (any provider)'], ...groups.map((g) => [g.id, g.name])] }),
      number('Priority', 'priority', 0),
      field('Deadline (seconds)', 'deadline_seconds', { type: 'number', min: 0, step: 'any', inputmode: 'decimal' },
        'MAgArRO chooses the level and samples of the best image that finishes this long after submission (empty: none).'),
      field('Quote only', 'quote', { type: 'checkbox', value: 'yes', 'data-testid': 'quote' },
        'MAgArRO analyses the scene and predicts every optimization level’s time; nothing is rendered.')),
    status,
    h('button', { type: 'submit' }, 'Submit'));

  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clearErrors(form);
    const d = new FormData(form);
    const body = { name: d.get('name') || undefined, settings: {} };
    try {
      if (!files.length) throw Object.assign(new Error('Add the scene file (and the files it needs).'), { field: 'files' });
      if (!entry.value) throw Object.assign(new Error('None of these is a scene (.gltf, .glb, .obj or .ply).'), { field: 'files' });
      const s = body.settings;
      for (const k of SETTINGS) {
        const v = d.get(k);
        if (v !== '') s[k] = Number(v);
      }
      const frames = String(d.get('frames') || '').trim();
      if (frames) {
        const m = /^(\d+)\s*-\s*(\d+)$/.exec(frames) || /^(\d+)$/.exec(frames);
        if (!m) throw Object.assign(new Error('frames: expected A-B, such as 0-23'), { field: 'frames' });
        s.frame_first = Number(m[1]);
        s.frame_last = Number(m[2] ?? m[1]);
      }
      const wu = String(d.get('workunit')).trim();
      if (wu === 'auto') s.partition = 'magarro';
      else if (wu === 'frame') s.workunit = 0;
      else if (wu !== '') s.workunit = /^\d+$/.test(wu) ? Number(wu) : wu;
      s.optimization = d.get('optimization');
      s.pixel_filter = d.get('pixel_filter');
      const deadline = String(d.get('deadline_seconds') || '').trim();
      if (deadline) {
        s.deadline_seconds = Number(deadline);
        s.partition = 'magarro';
      }
      if (d.get('quote')) {
        s.quote = true;
        s.partition = 'magarro';
      }
      if (d.get('group')) body.group = d.get('group');
      status.textContent = 'Checking which files the server has…';
      const hashes = await uploadScene(files, (done, total) => {
        status.textContent = total ? `Uploading ${done} of ${total} files…` : 'The server has every file already.';
      });
      body.scene = { entry: entry.value, files: hashes };
      status.textContent = 'The server checks the scene…';
      const p = await api.post('/api/v1/projects', body);
      status.textContent = '';
      // What the importer skipped or assumed: the project's page says it once.
      if (p.warnings?.length) sessionStorage.setItem(`yafrid-warnings:${p.id}`, JSON.stringify(p.warnings));
      location.hash = `#/projects/${p.id}`;
    } catch (err) {
      status.textContent = '';
      if (FIELD_OF[err.field]) err.field = FIELD_OF[err.field];
      showError(form, err);
    }
  });
  if (again) {
    const [p, scene] = again;
    const st = p.settings;
    files = Object.entries(scene.files).map(([path, hash]) => ({ path, hash }));
    form.querySelector('h1').textContent = `New project from ${p.name || p.id}`;
    const set = (name, v) => {
      const el = form.querySelector(`[name="${name}"]`);
      if (el && v !== undefined && v !== null) el.value = String(v);
    };
    set('name', p.name);
    for (const k of SETTINGS) set(k, st[k]);
    if (st.frame_last > st.frame_first || st.frame_first) set('frames', `${st.frame_first}-${st.frame_last}`);
    set('workunit', st.partition === 'magarro' ? 'auto' : st.workunit === 0 ? 'frame' : st.workunit);
    set('optimization', st.optimization);
    set('pixel_filter', st.pixel_filter);
    set('group', p.group);
    showFiles();
    entry.value = scene.entry;
  }
  main.append(form);
  return null;
}
