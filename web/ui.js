// Small DOM helpers shared by the pages: element building (text is always text, never HTML),
// formatting, field errors and notices.
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2), v);
    else if (k === 'class') el.className = v;
    else if (v === true) el.setAttribute(k, '');
    else el.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export function seconds(s) {
  if (!s || s < 0) return '—';
  if (s < 60) return `${s.toFixed(1)} s`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m} min ${Math.round(s - 60 * m)} s`;
  return `${Math.floor(m / 60)} h ${m % 60} min`;
}

export function when(ms) {
  return ms ? new Date(ms).toLocaleString() : '—';
}

export function stateBadge(state) {
  return h('span', { class: `badge state-${state}`, 'data-state': state }, state);
}

export function percent(done, total) {
  return total ? Math.floor((100 * done) / total) : 0;
}

// (Widths are set through the CSSOM: the Content-Security-Policy allows no inline styles.)
export function progressBar(pct, label) {
  const fill = h('div', { class: 'progress-fill' });
  fill.style.width = `${pct}%`;
  return h('div', { class: 'progress', role: 'progressbar', 'aria-valuemin': 0, 'aria-valuemax': 100,
    'aria-valuenow': pct, 'aria-label': label }, fill);
}

// Shows an error next to the form field it names (or at the form's top), and focuses the field.
export function showError(form, err) {
  clearErrors(form);
  const field = err.field && form.querySelector(`[name="${CSS.escape(err.field)}"]`);
  const where = field ? form.querySelector(`#err-${CSS.escape(err.field)}`) : form.querySelector('.form-error');
  const text = err.message || String(err);
  if (where) {
    where.textContent = text;
    where.hidden = false;
  }
  if (field) {
    field.setAttribute('aria-invalid', 'true');
    field.focus();
  }
}

// Submits `form` through `fn(formData)`: the browser's own submission is stopped, old errors go,
// and an error `fn` throws is shown next to the field it names.
export function onSubmit(form, fn) {
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clearErrors(form);
    try {
      await fn(new FormData(form));
    } catch (err) {
      showError(form, err);
    }
  });
}

export function clearErrors(form) {
  for (const e of form.querySelectorAll('.field-error, .form-error')) {
    e.textContent = '';
    e.hidden = true;
  }
  for (const f of form.querySelectorAll('[aria-invalid]')) f.removeAttribute('aria-invalid');
}

// A labelled input with the place its error goes.
export function field(label, name, attrs = {}, help = '') {
  const id = `f-${name}`;
  const input = attrs.tag === 'select'
    ? h('select', { id, name, 'aria-describedby': `err-${name}` }, ...(attrs.options || []).map(([v, t]) =>
      h('option', { value: v, selected: v === attrs.value }, t)))
    : h('input', { id, name, 'aria-describedby': `err-${name}`, ...attrs });
  return h('div', { class: 'field' },
    h('label', { for: id }, label), input,
    help ? h('small', { class: 'help' }, help) : null,
    h('p', { class: 'field-error', id: `err-${name}`, role: 'alert', hidden: true }));
}

let toastTimer;
export function toast(text) {
  const t = document.getElementById('toast');
  t.textContent = text;
  t.classList.add('show');
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => t.classList.remove('show'), 4000);
}

// A line of the last values on a canvas (sizes through the CSSOM: no inline styles).
export function sparkline(canvas, values) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 160, hgt = canvas.clientHeight || 40;
  canvas.width = w * dpr;
  canvas.height = hgt * dpr;
  const c = canvas.getContext('2d');
  c.scale(dpr, dpr);
  c.clearRect(0, 0, w, hgt);
  if (values.length < 2) return;
  const max = Math.max(1, ...values);
  c.strokeStyle = getComputedStyle(canvas).color;
  c.lineWidth = 1.5;
  c.beginPath();
  values.forEach((v, i) => {
    const x = (i / (values.length - 1)) * (w - 2) + 1, y = hgt - 2 - (v / max) * (hgt - 4);
    if (i) c.lineTo(x, y); else c.moveTo(x, y);
  });
  c.stroke();
}
