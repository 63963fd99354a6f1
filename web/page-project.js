// One project: the frame filling in tile by tile as results arrive (hover a tile for who rendered
// it, with what and how long), the MAgArRO importance map with its partition, predicted against
// actual time, downloads, cancel and delete; animations get a frame strip and a player. Kept
// current by the project's event stream, which reconnects by itself.
import { api } from './api.js';
import { liveStream } from './live.js';
import { h, seconds, when, stateBadge, percent, progressBar, toast } from './ui.js';

const FINAL = new Set(['done', 'failed', 'cancelled', 'quoted']);

function hue(text) {
  let x = 0;
  for (const c of text) x = (x * 31 + c.charCodeAt(0)) >>> 0;
  return x % 360;
}

export async function render(main, [id]) {
  let project = await api.get(`/api/v1/projects/${id}`);
  const units = new Map();
  // The units come in pages (10,000 at most each).
  for (const u of await api.all(`/api/v1/projects/${id}/units`, 'units')) units.set(u.id, u);
  const s = project.settings;
  const first = s.frame_first ?? 0, last = s.frame_last ?? first;
  let frame = first, drawnFinal = null, player = null;
  const drawn = new Set();  // unit ids whose pixels are on the canvas

  // The frame: tiles below, outlines of the tiles being rendered above.
  const canvas = h('canvas', { class: 'frame', width: s.width, height: s.height, 'data-testid': 'frame',
    role: 'img', 'aria-label': `The frame, ${s.width} by ${s.height}` });
  const overlay = h('canvas', { class: 'overlay', width: s.width, height: s.height, 'aria-hidden': 'true' });
  const tip = h('div', { class: 'tip', role: 'tooltip', hidden: true });
  const stage = h('div', { class: 'stage' }, canvas, overlay, tip);
  const ctx = canvas.getContext('2d');
  const octx = overlay.getContext('2d');
  ctx.fillStyle = '#202225';
  ctx.fillRect(0, 0, s.width, s.height);

  const head = h('div', { class: 'page-head' });
  const figures = h('dl', { class: 'figures' });
  const actions = h('div', { class: 'actions' });
  const liveLabel = h('span', { class: 'live-status', 'data-testid': 'live-status' }, 'connecting');
  const livePct = h('output', { id: 'live-progress', 'data-testid': 'live-progress' }, '0 %');
  const analysis = h('figure', { class: 'analysis', hidden: true },
    h('img', { alt: 'The importance map measured by the analysis unit, with the partition into tasks drawn on it' }),
    h('figcaption', {}, 'MAgArRO: the importance map and its partition (the paper’s Figure 5).'));
  // The paper's Figure 7 f: an optimized render against the same render at level none.
  const difference = h('figure', { class: 'analysis', 'data-testid': 'difference', hidden: true },
    h('img', { alt: 'Where this render differs from the same render at optimization level none', hidden: true }),
    h('figcaption', {}));
  let differenceFrame = null;  // the frame the figure shows
  const strip = h('div', { class: 'strip', role: 'toolbar', 'aria-label': 'Frames' });
  const auctions = h('section', { class: 'auctions', 'aria-labelledby': 'auction-title', hidden: true },
    h('h2', { id: 'auction-title' }, 'Auctions'), h('div', { 'data-testid': 'auctions' }));
  const table = h('tbody');
  // What the importer skipped or assumed, said once after the project was submitted here.
  const warnings = JSON.parse(sessionStorage.getItem(`yafrid-warnings:${id}`) || '[]');
  sessionStorage.removeItem(`yafrid-warnings:${id}`);
  const notice = warnings.length
    ? h('section', { class: 'warnings', role: 'status', 'data-testid': 'warnings' },
      h('p', {}, 'The server took the scene with these warnings:'),
      h('ul', {}, ...warnings.map((w) => h('li', {}, w))))
    : null;
  main.append(head, ...(notice ? [notice] : []), h('div', { class: 'project-grid' },
    h('section', { 'aria-label': 'Image' }, stage,
      h('p', { class: 'live-line' }, 'Live image: ', livePct, ' · updates ', liveLabel), strip),
    h('section', { 'aria-label': 'Figures' }, figures, actions, analysis, difference, auctions)),
  h('details', { class: 'units' }, h('summary', {}, 'Work units'),
    h('div', { class: 'scroll' }, h('table', {},
      h('thead', {}, h('tr', {}, ...['Unit', 'Frame', 'Kind', 'State', 'Provider', 'Render time', 'Light samples', 'Depth']
        .map((t) => h('th', { scope: 'col' }, t)))), table))));

  const renderUnits = () => [...units.values()].filter((u) => u.kind === 'render' && u.frame === frame);

  function drawOverlay() {
    octx.clearRect(0, 0, s.width, s.height);
    octx.lineWidth = Math.max(1, s.width / 400);
    for (const u of renderUnits()) {
      if (u.state !== 'leased') continue;
      const [x0, y0, x1, y1] = u.core;
      octx.strokeStyle = `hsl(${hue(u.provider_id)} 90% 60%)`;
      octx.setLineDash([4, 3]);
      octx.strokeRect(x0 + 0.5, y0 + 0.5, x1 - x0 - 1, y1 - y0 - 1);
    }
  }

  function updateLivePct() {
    let area = 0;
    for (const u of renderUnits()) {
      if (!drawn.has(u.id)) continue;
      const [x0, y0, x1, y1] = u.core;
      area += (x1 - x0) * (y1 - y0);
    }
    const pct = drawnFinal === frame ? 100 : Math.min(100, Math.floor((100 * area) / (s.width * s.height)));
    livePct.textContent = `${pct} %`;
    livePct.dataset.value = pct;
  }

  async function drawTile(u) {
    if (drawn.has(u.id)) return;
    drawn.add(u.id);
    try {
      const bmp = await createImageBitmap(await api.blob(`/api/v1/projects/${id}/units/${u.id}/image`));
      if (u.frame !== frame || drawnFinal === frame) return;
      const [rx, ry] = u.region;
      const [x0, y0, x1, y1] = u.core;
      ctx.drawImage(bmp, x0 - rx, y0 - ry, x1 - x0, y1 - y0, x0, y0, x1 - x0, y1 - y0);
    } catch {
      drawn.delete(u.id);  // fetched again with the next event
    }
    updateLivePct();
  }

  async function drawFinal() {
    const f = frame;
    if (project.state !== 'done' || drawnFinal === f) return;
    try {
      const bmp = await createImageBitmap(await api.blob(`/api/v1/projects/${id}/result?format=png&frame=${f}`));
      if (f !== frame) return;  // another frame was chosen meanwhile
      ctx.drawImage(bmp, 0, 0);
      drawnFinal = f;
    } catch { /* the next event tries again */ }
    updateLivePct();
  }

  function showFrame(f) {
    frame = f;
    drawn.clear();
    drawnFinal = null;
    ctx.fillStyle = '#202225';
    ctx.fillRect(0, 0, s.width, s.height);
    for (const b of strip.querySelectorAll('button[data-frame]')) b.setAttribute('aria-pressed', String(Number(b.dataset.frame) === f));
    drawHead();  // the downloads are of the frame shown
    refreshImage();
  }

  function refreshImage() {
    if (project.state === 'done') drawFinal();
    else for (const u of renderUnits()) if (u.state === 'done') drawTile(u);
    drawOverlay();
    updateLivePct();
  }

  function drawHead() {
    const p = project;
    const final = FINAL.has(p.state);
    head.replaceChildren(h('h1', {}, p.name || p.id), stateBadge(p.state),
      progressBar(percent(p.units_done, p.units_total), 'Units done'));
    // The Analyst's predictions arrive in the settings once it has planned (MAgArRO).
    const ps = p.settings || s;
    const rows = [
      ['Units', `${p.units_done} of ${p.units_total} done, ${p.units_leased} rendering`],
      ['Phase', p.phase],
      ['Elapsed', seconds(p.wall_seconds)],
      ['Predicted', ps.predicted_wall_seconds
        ? `${seconds(ps.predicted_wall_seconds)} on ${ps.predicted_providers} providers` : '—'],
      ['CPU time', seconds(p.cpu_seconds)],
      ['Predicted CPU', ps.predicted_cpu_seconds ? seconds(ps.predicted_cpu_seconds) : '—'],
      ['Speed-up', p.speedup ? `${p.speedup.toFixed(2)}×` : '—'],
      ['Settings', `${s.width}×${s.height}, ${s.spp} spp, ${s.light_samples} light samples, depth ${s.max_depth}, ` +
        `${s.partition === 'magarro' ? `MAgArRO (${s.optimization})` : `tiles of ${s.workunit || 'a frame'}`}` +
        (s.photons ? `, ${s.photons} photons per frame` : '') +
        (s.pixel_filter === 'importance' ? ', pixel filter importance-sampled' : '')],
      ['Created', when(p.created_ms)],
    ];
    // The deadline mode: what the Analyst chose for the time given, and its re-plans.
    if (ps.deadline_seconds) {
      rows.push(['Deadline', ps.requested_spp
        ? `${seconds(ps.deadline_seconds)}: ${ps.optimization} at ${ps.spp} spp (asked: ${ps.requested_optimization}, ` +
          `${ps.requested_spp} spp); predicted finish ${seconds((ps.replans ? ps.replan_finish_seconds : ps.plan_seconds + ps.predicted_wall_seconds))}` +
          (ps.replans ? `, re-planned ${ps.replans}×` : '')
        : `${seconds(ps.deadline_seconds)}, not planned yet`]);
    }
    // A quote (MAgArRO, nothing rendered): every level's prediction; "Re-run with changes"
    // renders at the level chosen there.
    for (const q of ps.quotes || []) {
      rows.push([`Quote: ${q.level}`, `${seconds(q.predicted_cpu_seconds)} CPU` +
        (q.predicted_wall_seconds ? `, finish in ${seconds(q.predicted_wall_seconds)}` : '') +
        `, ${q.tasks} tasks per frame`]);
    }
    if (p.analysis_seconds) {
      // The analysis unit's CPU beside the render's (MAgArRO aims at 3 % at most).
      const share = p.analysis_cpu_seconds && p.cpu_seconds && p.state === 'done'
        ? `, ${seconds(p.analysis_cpu_seconds)} CPU (${(100 * p.analysis_cpu_seconds / p.cpu_seconds).toFixed(1)} % of the render)` : '';
      rows.push(['Analysis', seconds(p.analysis_seconds) + share]);
    }
    if (p.photon_seconds) rows.push(['Photon maps', seconds(p.photon_seconds)]);
    if (p.error) rows.push(['Error', p.error]);
    figures.replaceChildren(...rows.flatMap(([k, v]) => [h('dt', {}, k), h('dd', { 'data-figure': k }, v)]));
    const q = `/api/v1/projects/${id}/result?frame=${frame}`;
    actions.replaceChildren(...[
      p.state === 'done' ? h('a', { class: 'button', href: `${q}&format=png`, download: `${p.name || id}.png`, 'data-testid': 'download-png' }, 'Download PNG') : null,
      p.state === 'done' ? h('a', { class: 'button', href: `${q}&format=exr`, download: `${p.name || id}.exr` }, 'Download EXR') : null,
      !final ? h('button', { type: 'button', onclick: cancel }, 'Cancel') : null,
      h('a', { class: 'button', href: `#/new/${id}`, 'data-testid': 'rerun' }, 'Re-run with changes'),
      h('button', { type: 'button', class: 'danger', onclick: remove }, 'Delete')].filter(Boolean));
    const a = [...units.values()].find((u) => u.kind === 'analysis');
    if (a && a.state === 'done' && analysis.hidden) {
      analysis.hidden = false;
      analysis.querySelector('img').src = `/api/v1/projects/${id}/analysis`;
    }
    if (p.state === 'done' && s.optimization && s.optimization !== 'none' && differenceFrame !== frame)
      showDifference(frame);
    if (last > first && !strip.childElementCount) {
      for (let f = first; f <= last; ++f)
        strip.append(h('button', { type: 'button', class: 'small', 'data-frame': f, 'aria-pressed': String(f === frame),
          onclick: () => showFrame(f) }, String(f)));
      strip.append(h('button', { type: 'button', class: 'small', onclick: togglePlay }, 'Play'));
    }
  }

  async function showDifference(f) {
    differenceFrame = f;
    const img = difference.querySelector('img');
    const caption = difference.querySelector('figcaption');
    difference.hidden = false;
    try {
      const d = await api.get(`/api/v1/projects/${id}/difference?frame=${f}`);
      if (differenceFrame !== f) return;
      img.src = `/api/v1/projects/${id}/difference?frame=${f}&format=png`;
      img.hidden = false;
      caption.replaceChildren(`Difference ×${d.scale} against `,
        h('a', { href: `#/projects/${d.reference}` }, d.reference),
        ` at level none (the paper’s Figure 7 f): PSNR ${d.psnr_db === null ? '∞' : d.psnr_db.toFixed(1)} dB, ` +
        `relMSE ${d.rel_mse.toPrecision(3)}, largest difference ${(100 * d.max_abs).toFixed(1)} %.`);
    } catch (err) {
      if (differenceFrame !== f) return;
      img.hidden = true;
      caption.replaceChildren(err.status === 404
        ? h('span', {}, 'No render of this scene with the same settings at level none to compare with: ',
          h('a', { href: `#/new/${id}` }, 're-run it at level none'), '.')
        : `The difference image is not available: ${err.message}`);
    }
  }

  function togglePlay(e) {
    if (player) {
      clearInterval(player);
      player = null;
      e.target.textContent = 'Play';
      return;
    }
    if (project.state !== 'done') return toast('The animation plays once every frame is done.');
    e.target.textContent = 'Stop';
    player = setInterval(() => showFrame(frame >= last ? first : frame + 1), 1000 / (s.fps || 12));
  }

  function drawTable() {
    table.replaceChildren(...[...units.values()].sort((a, b) => a.id - b.id).map((u) => h('tr', {},
      h('td', {}, u.id), h('td', {}, u.frame), h('td', {}, u.kind), h('td', {}, stateBadge(u.state)),
      h('td', {}, u.provider_id || '—'), h('td', {}, seconds(u.render_seconds)),
      h('td', {}, u.used ? u.used.light_samples : '—'), h('td', {}, u.used ? u.used.max_depth : '—'))));
  }

  async function cancel() {
    try {
      await api.post(`/api/v1/projects/${id}/cancel`);
    } catch (e) { toast(e.message); }
  }
  async function remove() {
    if (!confirm(`Delete ${project.name || id} and its results?`)) return;
    try {
      await api.del(`/api/v1/projects/${id}`);
      location.hash = '#/projects';
    } catch (e) { toast(e.message); }
  }

  // Hovering (or touching) a tile: who rendered it, with what, how long.
  const showTip = (ev) => {
    const r = canvas.getBoundingClientRect();
    const x = ((ev.clientX - r.left) / r.width) * s.width, y = ((ev.clientY - r.top) / r.height) * s.height;
    const u = renderUnits().find((t) => x >= t.core[0] && x < t.core[2] && y >= t.core[1] && y < t.core[3]);
    if (!u) { tip.hidden = true; return; }
    tip.hidden = false;
    tip.replaceChildren(h('strong', {}, `Unit ${u.id}`), ` · ${u.state}`, h('br'),
      u.provider_id ? `Provider ${u.provider_id}` : 'Not taken yet', h('br'),
      u.used ? `${u.used.light_samples} light samples, depth ${u.used.max_depth}` : '',
      u.render_seconds ? ` · ${seconds(u.render_seconds)}` : '');
    tip.style.left = `${ev.clientX - r.left + 12}px`;
    tip.style.top = `${ev.clientY - r.top + 12}px`;
  };
  stage.addEventListener('pointermove', showTip);
  stage.addEventListener('pointerleave', () => { tip.hidden = true; });

  // MAgArRO's blackboard while the project renders: this project's tasks in the open round and
  // waiting for one, and which agent won which.
  async function pollAuctions() {
    if (s.partition !== 'magarro') return;
    if (FINAL.has(project.state)) {
      auctions.hidden = true;
      return;
    }
    let b;
    try { b = await api.get('/api/v1/blackboard'); } catch { return; }
    const mine = (ids) => ids.filter((u) => units.has(u));
    const round = b.round ? mine(b.round.units) : [];
    const waiting = mine(b.open);
    const won = b.agents.map((a) => [a.id, mine(a.awards)]).filter(([, us]) => us.length);
    auctions.hidden = !round.length && !waiting.length && !won.length;
    auctions.lastChild.replaceChildren(...[
      h('p', {}, round.length ? `Round ${b.round.id}: tasks ${round.join(', ')} are auctioned` : 'No round open for this project.'),
      waiting.length ? h('p', {}, `Waiting for a round: ${waiting.join(', ')}`) : null,
      ...won.map(([agent, us]) => h('p', {}, `${agent} won ${us.join(', ')}`))].filter(Boolean));
  }
  const auctionTimer = setInterval(pollAuctions, 1000);

  drawHead();
  drawTable();
  refreshImage();
  const live = liveStream(`/api/v1/projects/${id}/events`, {
    project: (p) => {
      project = p;
      drawHead();
      if (p.state === 'done') drawFinal();
    },
    units: ({ units: changed }) => {
      for (const u of changed) {
        const before = units.get(u.id);
        units.set(u.id, u);
        if (before && before.state === 'done' && u.state !== 'done') drawn.delete(u.id);
        if (u.kind === 'render' && u.frame === frame && u.state === 'done' && project.state !== 'done') drawTile(u);
      }
      drawOverlay();
      drawTable();
      drawHead();
    },
    gone: () => {
      toast('This project was deleted.');
      location.hash = '#/projects';
    },
  }, (st) => { liveLabel.textContent = st; liveLabel.dataset.state = st; });
  return () => {
    live.close();
    clearInterval(auctionTimer);
    if (player) clearInterval(player);
  };
}
