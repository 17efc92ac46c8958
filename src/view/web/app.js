// owl view: the page. Plain JavaScript, no libraries, nothing fetched from outside the server.
// Views by location hash: #/dir?path=D, #/rec?path=F, #/cmp?gt=F&pred=G, #/fsl?path=D&seq=N, #/run?path=F.
'use strict';

const $ = (sel, el = document) => el.querySelector(sel);
const h = (tag, attrs = {}, ...kids) => {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') el.className = v;
    else if (k.startsWith('on')) el.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) el.setAttribute(k, v);
  }
  for (const kid of kids.flat()) if (kid !== null && kid !== undefined) el.append(kid);
  return el;
};
const enc = encodeURIComponent;

async function api(path) {
  const r = await fetch(path);
  const j = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
  if (!r.ok || j.error) throw new Error(j.error || `HTTP ${r.status}`);
  return j;
}

function fmtBytes(n) {
  if (n === undefined) return '';
  const u = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
  let i = 0;
  while (n >= 1024 && i < u.length - 1) { n /= 1024; i++; }
  return (i ? n.toFixed(1) : n) + ' ' + u[i];
}
function fmtSec(ns) {
  let s = ns / 1e9;
  if (Math.abs(s) < 0.0005) s = 0;  // no "-0.000 s"
  if (Math.abs(s) < 60) return s.toFixed(3) + ' s';
  const m = Math.floor(s / 60);
  return `${m}m${(s - m * 60).toFixed(1).padStart(4, '0')}s`;
}

// ---------------------------------------------------------------- virtual keys
const VK = { 8: 'Back', 9: 'Tab', 13: 'Enter', 16: 'Shift', 17: 'Ctrl', 18: 'Alt', 19: 'Pause', 20: 'Caps', 27: 'Esc',
  32: 'Space', 33: 'PgUp', 34: 'PgDn', 35: 'End', 36: 'Home', 37: '←', 38: '↑', 39: '→', 40: '↓', 45: 'Ins', 46: 'Del',
  91: 'Win', 92: 'RWin', 93: 'Menu', 144: 'NumLk', 145: 'ScrLk', 160: 'LShift', 161: 'RShift', 162: 'LCtrl', 163: 'RCtrl',
  164: 'LAlt', 165: 'RAlt', 186: ';', 187: '=', 188: ',', 189: '-', 190: '.', 191: '/', 192: '`', 219: '[', 220: '\\',
  221: ']', 222: "'", 1: 'LButton', 2: 'RButton', 4: 'MButton', 5: 'X1', 6: 'X2' };
for (let c = 48; c <= 57; c++) VK[c] = String.fromCharCode(c);
for (let c = 65; c <= 90; c++) VK[c] = String.fromCharCode(c);
for (let i = 1; i <= 24; i++) VK[111 + i] = 'F' + i;
for (let i = 0; i <= 9; i++) VK[96 + i] = 'Num' + i;
const vkName = (vk) => VK[vk] || `VK${vk}`;
// Generic modifiers light up both sides.
const VK_ALIAS = { 16: [160, 161], 17: [162, 163], 18: [164, 165] };

const KEY_ROWS = [
  [27, 112, 113, 114, 115, 116, 117, 118, 119, 120, 121, 122, 123],
  [192, 49, 50, 51, 52, 53, 54, 55, 56, 57, 48, 189, 187, 8],
  [9, 81, 87, 69, 82, 84, 89, 85, 73, 79, 80, 219, 221, 220],
  [20, 65, 83, 68, 70, 71, 72, 74, 75, 76, 186, 222, 13],
  [160, 90, 88, 67, 86, 66, 78, 77, 188, 190, 191, 161, 38],
  [162, 91, 164, 32, 165, 163, 37, 40, 39],
];

function keyboardWidget() {
  const el = h('div', { class: 'kbd', id: 'kbd' });
  for (const row of KEY_ROWS) {
    const r = h('div', { class: 'kbd-row' });
    for (const vk of row) r.append(h('span', { class: 'key' + (vk === 32 ? ' space' : ''), 'data-vk': vk }, vkName(vk)));
    el.append(r);
  }
  el.append(h('div', { class: 'kbd-other', id: 'kbd-other' }));
  return el;
}

function showKeys(widget, sets) {
  // sets: [{keys: Set, cls: 'down' | 'pred'}]
  const shown = new Set();
  for (const k of widget.querySelectorAll('.key')) {
    const vk = +k.dataset.vk;
    for (const s of sets) {
      const on = s.keys.has(vk) || Object.entries(VK_ALIAS).some(([g, sides]) => s.keys.has(+g) && sides.includes(vk));
      k.classList.toggle(s.cls, on);
      if (on) shown.add(vk);
    }
  }
  const other = [];
  for (const s of sets) for (const vk of s.keys) if (!shown.has(vk) && !VK_ALIAS[vk]) other.push((s.cls === 'pred' ? 'pred ' : '') + vkName(vk));
  $('.kbd-other', widget).textContent = other.length ? 'also: ' + other.join(', ') : '';
}

// ---------------------------------------------------------------- events of one recording, by window
const WIN_NS = 10e9;

class EventWindows {
  constructor(path) { this.path = path; this.wins = new Map(); this.onload = null; }
  ensure(t) {
    const w = Math.floor(t / WIN_NS);
    for (const i of [w, w + 1, w - 1]) this.load(i);
  }
  load(i) {
    if (this.wins.has(i)) return this.wins.get(i);
    const entry = { state: 'loading', events: [], held_keys: [], held_buttons: [], mouse: null };
    this.wins.set(i, entry);
    api(`/api/events?path=${enc(this.path)}&from=${i * WIN_NS}&to=${(i + 1) * WIN_NS}`).then((j) => {
      Object.assign(entry, j, { state: 'ok' });
      if (this.onload) this.onload(i);
    }).catch((e) => { entry.state = 'error'; entry.error = e.message; });
    // keep memory bounded: forget far windows
    if (this.wins.size > 12) {
      for (const k of [...this.wins.keys()].sort((a, b) => Math.abs(a - i) - Math.abs(b - i)).slice(12)) this.wins.delete(k);
    }
    return entry;
  }
  // Loaded events in [a, b), sorted.
  range(a, b) {
    const out = [];
    for (let i = Math.floor(a / WIN_NS); i * WIN_NS < b; i++) {
      const w = this.wins.get(i);
      if (!w || w.state !== 'ok') continue;
      for (const e of w.events) if (e.t >= a && e.t < b) out.push(e);
    }
    return out;
  }
  loaded(a, b) {
    for (let i = Math.floor(a / WIN_NS); i * WIN_NS < b; i++) {
      const w = this.wins.get(i);
      if (!w || w.state !== 'ok') return false;
    }
    return true;
  }
  // State at t: keys and buttons held, pointer position, recent pointer path, clicks, scrolls.
  state(t) {
    const i = Math.floor(t / WIN_NS);
    const w = this.wins.get(i);
    const st = { keys: new Set(), buttons: new Set(), mouse: null, trail: [], clicks: [], scrolls: [], ready: !!(w && w.state === 'ok') };
    if (!st.ready) return st;
    for (const k of w.held_keys) st.keys.add(k);
    for (const b of w.held_buttons) st.buttons.add(b);
    st.mouse = w.mouse;
    for (const e of w.events) {
      if (e.t > t) break;
      const d = e.d;
      if (e.topic === 'keyboard' || (d && d.event_type && d.vk !== undefined)) {
        if (d.event_type === 'press') st.keys.add(d.vk); else st.keys.delete(d.vk);
      } else if (d && d.event_type && d.x !== undefined) {
        st.mouse = [d.x, d.y];
        if (d.event_type === 'click' && d.button) { if (d.pressed) st.buttons.add(d.button); else st.buttons.delete(d.button); }
      }
    }
    for (const e of this.range(t - 1e9, t + 1)) {
      const d = e.d;
      if (!d || d.x === undefined || !d.event_type) continue;
      st.trail.push([e.t, d.x, d.y]);
      if (d.event_type === 'click' && d.pressed && t - e.t < 5e8) st.clicks.push([e.t, d.x, d.y, d.button]);
      if (d.event_type === 'scroll' && t - e.t < 5e8) st.scrolls.push([e.t, d.x, d.y, d.dx || 0, d.dy || 0]);
    }
    for (const e of this.range(t - 5e8, t + 1)) {
      const d = e.d;
      if (e.topic === 'mouse/raw' && d && d.button_flags & 0xC00) {
        let v = d.button_data > 32767 ? d.button_data - 65536 : d.button_data;
        st.scrolls.push([e.t, null, null, d.button_flags & 0x800 ? v / 120 : 0, d.button_flags & 0x400 ? v / 120 : 0]);
      }
    }
    return st;
  }
}

function summary(e) {
  const d = e.d || {};
  switch (e.topic) {
    case 'keyboard': return `${d.event_type} ${vkName(d.vk)} (${d.vk})`;
    case 'mouse':
      if (d.event_type === 'click') return `${d.button} ${d.pressed ? 'down' : 'up'} at ${d.x},${d.y}`;
      if (d.event_type === 'scroll') return `scroll ${d.dx},${d.dy} at ${d.x},${d.y}`;
      return `${d.event_type} ${d.x},${d.y}`;
    case 'mouse/raw': {
      const f = d.button_flags ? ` flags 0x${d.button_flags.toString(16)}` : '';
      return `Δ ${d.last_x},${d.last_y}${f}${d.button_data ? ' data ' + d.button_data : ''}`;
    }
    case 'screen': return d.media_ref ? `frame ${d.media_ref.uri} @ ${fmtSec(d.media_ref.pts_ns || 0)}` : 'frame';
    case 'window': return `${d.title} [${(d.rect || []).join(',')}]`;
    case 'keyboard/state': return 'held: ' + (d.buttons || []).map(vkName).join(' ');
    case 'mouse/state': return `${d.x},${d.y} ${(d.buttons || []).join(' ')}`;
    default: return JSON.stringify(d).slice(0, 120);
  }
}

// ---------------------------------------------------------------- timeline
// The recording's span [t0, t1] on the pts axis; labels are times since t0 (the clock's), and the
// window shown never leaves the span: it opens on the whole recording, and a zoomed-in window
// follows the playhead without running past either end.
class Timeline {
  constructor(canvas, rows, t0, t1, onseek) {
    t1 = Math.max(t1, t0 + 1e9);
    Object.assign(this, { canvas, rows, t0, t1, onseek, a: t0, b: t1, now: t0, ticks: [] });
    this.labelW = 130;
    canvas.addEventListener('wheel', (ev) => {
      ev.preventDefault();
      const t = this.tAt(ev.offsetX);
      const f = ev.deltaY > 0 ? 1.25 : 0.8;
      const span = Math.max(2e8, Math.min(this.t1 - this.t0, (this.b - this.a) * f));
      this.a = t - (t - this.a) * span / (this.b - this.a);
      this.b = this.a + span;
      this.clamp();
      this.draw();
    }, { passive: false });
    let drag = null;
    canvas.addEventListener('mousedown', (ev) => { drag = { x: ev.offsetX, a: this.a, b: this.b, moved: false }; });
    canvas.addEventListener('mousemove', (ev) => {
      if (!drag) return;
      const dx = ev.offsetX - drag.x;
      if (Math.abs(dx) > 3) drag.moved = true;
      const dt = dx / (this.canvas.clientWidth - this.labelW) * (drag.b - drag.a);
      this.a = drag.a - dt; this.b = drag.b - dt; this.clamp(); this.draw();
    });
    canvas.addEventListener('mouseup', (ev) => {
      if (drag && !drag.moved && ev.offsetX > this.labelW) this.onseek(this.tAt(ev.offsetX));
      drag = null;
    });
    canvas.addEventListener('dblclick', () => { this.a = this.t0; this.b = this.t1; this.draw(); });
  }
  // The window [a, b) moved back inside [t0, t1], its span kept (at most the whole recording).
  clamp() {
    const span = Math.min(this.b - this.a, this.t1 - this.t0);
    this.a = Math.max(this.t0, Math.min(this.a, this.t1 - span));
    this.b = this.a + span;
  }
  tAt(x) { return this.a + (x - this.labelW) / (this.canvas.clientWidth - this.labelW) * (this.b - this.a); }
  xAt(t) { return this.labelW + (t - this.a) / (this.b - this.a) * (this.canvas.clientWidth - this.labelW); }
  setNow(t) {
    this.now = t;
    if (t < this.a || t > this.b) { const s = this.b - this.a; this.a = t - s * 0.1; this.b = this.a + s; this.clamp(); }
    this.draw();
  }
  draw() {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const rowH = 18, W = c.clientWidth, H = rowH * this.rows.length + 16;
    if (c.width !== W * dpr || c.height !== H * dpr) { c.width = W * dpr; c.height = H * dpr; c.style.height = H + 'px'; }
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    g.font = '11px sans-serif';
    this.rows.forEach((row, r) => {
      const y = r * rowH;
      g.fillStyle = r % 2 ? '#f4f4f4' : '#fafafa';
      g.fillRect(0, y, W, rowH);
      g.fillStyle = row.color || '#333';
      g.fillText(row.label, 4, y + 13);
      const span = this.b - this.a;
      const evs = row.events && span < 60e9 && row.events.loaded(this.a, this.b) ? row.events.range(this.a, this.b).filter((e) => e.topic === row.topic) : null;
      g.fillStyle = row.color || '#3366cc';
      if (evs) {
        for (const e of evs) g.fillRect(this.xAt(e.t), y + 3, 1.5, rowH - 6);
      } else if (row.bins) {
        const max = Math.max(1, ...row.bins);
        row.bins.forEach((n, i) => {
          if (!n) return;
          const ta = row.bin_t0 + i * row.bin_ns, x0 = this.xAt(ta), x1 = Math.max(x0 + 1, this.xAt(ta + row.bin_ns));
          if (x1 < this.labelW || x0 > W) return;
          const hh = 2 + (rowH - 6) * Math.sqrt(n / max);
          g.fillRect(Math.max(this.labelW, x0), y + rowH - 3 - hh, x1 - Math.max(this.labelW, x0), hh);
        });
      }
    });
    // time axis
    const y = rowH * this.rows.length;
    g.fillStyle = '#555';
    const span = this.b - this.a, step = [1e8, 5e8, 1e9, 5e9, 1e10, 3e10, 6e10, 3e11, 6e11, 3e12].find((s) => span / s < 12) || 6e12;
    this.ticks = [];
    for (let t = this.t0 + Math.ceil((this.a - this.t0) / step) * step; t < this.b; t += step) {
      const x = this.xAt(t);
      if (x < this.labelW) continue;
      g.fillRect(x, y, 1, 4);
      const label = fmtSec(t - this.t0);
      g.fillText(label, x + 2, y + 13);
      this.ticks.push({ t, label });
    }
    const x = this.xAt(this.now);
    g.fillStyle = '#d22';
    g.fillRect(x - 0.5, 0, 2, H);
  }
}

// ---------------------------------------------------------------- recording (and comparison) view
async function recordingView(main, path, predPath) {
  const rec = await api(`/api/recording?path=${enc(path)}`);
  const pred = predPath ? await api(`/api/recording?path=${enc(predPath)}`) : null;
  const evs = new EventWindows(path);
  const pevs = pred ? new EventWindows(predPath) : null;

  const video = h('video', { id: 'video', controls: true, muted: true, playsinline: true, preload: 'auto' });
  video.muted = true;
  const overlay = h('canvas', { id: 'overlay', class: 'overlay' });
  const stage = h('div', { class: 'stage' }, video, overlay);
  const kbd = keyboardWidget();
  const mouseBox = h('div', { class: 'mousebox', id: 'mousebox' });
  const clock = h('span', { id: 'clock', class: 'clock' }, '');
  const predKeys = h('div', { id: 'pred-keys', class: 'pred pred-keys' }, '');
  const tl = h('canvas', { id: 'timeline', class: 'timeline' });
  const list = h('div', { class: 'evlist', id: 'evlist' });
  const filters = h('div', { class: 'filters' });
  const hidden = new Set(['screen']);
  const topics = rec.topics.map((t) => t.topic);
  for (const t of topics) {
    const cb = h('input', { type: 'checkbox', 'data-topic': t });
    cb.checked = !hidden.has(t);
    cb.addEventListener('change', () => { if (cb.checked) hidden.delete(t); else hidden.add(t); lastListKey = ''; refresh(true); });
    filters.append(h('label', {}, cb, t));
  }
  const info = h('pre', { class: 'info', id: 'info' }, rec.info);
  const status = h('div', { class: 'status', id: 'status' });
  const metrics = h('div', { class: 'metrics', id: 'metrics' });
  const title = pred ? h('h2', {}, 'compare ', h('span', { class: 'gt' }, path), ' vs ', h('span', { class: 'pred' }, predPath)) : h('h2', {}, path);
  // "compare with…": any other .mcap under PATH as the pseudo-labels (listed on first use)
  const cmpSel = h('select', { id: 'compare-with' }, h('option', { value: '' }, 'compare with…'));
  const cmpBox = h('div', { class: 'compare-with' }, cmpSel, ' ',
    h('button', { id: 'compare-go', onclick: () => { if (cmpSel.value) location.hash = `#/cmp?gt=${enc(path)}&pred=${enc(cmpSel.value)}`; } }, 'compare'));
  api(`/api/labels?path=${enc(path)}`).then((l) => {
    for (const f of l.files) cmpSel.append(h('option', { value: f, selected: f === predPath ? 'selected' : null }, f));
    if (!l.files.length) cmpSel.options[0].textContent = 'compare with… (no other .mcap under the served folder)';
  }).catch(() => {});
  cmpSel.addEventListener('change', () => { if (cmpSel.value) location.hash = `#/cmp?gt=${enc(path)}&pred=${enc(cmpSel.value)}`; });
  // A pseudo-label file without actions (owl idm baseline noop, a model that predicted none) or
  // with its actions outside the recording's span: say so instead of showing empty rows.
  let predNote = null;
  if (pred) {
    const actionTopics = ['keyboard', 'mouse', 'mouse/raw'];
    const actions = pred.topics.filter((t) => actionTopics.includes(t.topic)).reduce((n, t) => n + t.count, 0);
    let why = '';
    if (!actions) why = `${predPath} holds no keyboard or mouse events (topics: ${pred.topics.map((t) => t.topic).join(', ') || 'none'}), so there are no predictions to show: the labeler predicted no actions (owl idm baseline noop writes such a file; an undertrained model may too). The metrics below score it as predicting nothing.`;
    else if (pred.t_end < rec.t_begin || pred.t_begin > rec.t_end) why = `${predPath}'s events (${fmtSec(pred.t_begin)}…${fmtSec(pred.t_end)} on the video's clock) lie outside ${path}'s (${fmtSec(rec.t_begin)}…${fmtSec(rec.t_end)}): is it the pseudo-labels of another recording?`;
    if (why) predNote = h('p', { class: 'pred-note', id: 'pred-note' }, why);
  }
  main.replaceChildren(...[title, cmpBox, predNote].filter(Boolean),
    h('div', { class: 'rec' },
      h('div', { class: 'left' }, stage, h('div', { class: 'hud' }, kbd, h('div', {}, mouseBox, clock, pred ? predKeys : null)), tl, status),
      h('div', { class: 'right' }, metrics, filters, list, h('details', {}, h('summary', {}, 'owl mcap info'), info))));

  // time: pts of the video (ns); without a video a clock of our own
  let vstart = 0, haveVideo = false, virtualT = rec.t_begin, playing = false, lastTick = 0;
  const now = () => (haveVideo ? Math.round(video.currentTime * 1e9) + vstart : virtualT);
  const seek = (t) => {
    t = Math.max(rec.t_begin, Math.min(t, rec.t_end));
    if (haveVideo) video.currentTime = Math.max(0, (t - vstart) / 1e9); else virtualT = t;
    refresh(true);
  };

  const rows = rec.topics.map((t) => ({ label: t.topic, topic: t.topic, bins: t.bins, bin_t0: rec.bin_t0, bin_ns: rec.bin_ns, events: evs }));
  if (pred) for (const t of pred.topics) if (t.topic !== 'screen') rows.push({ label: 'pred ' + t.topic, topic: t.topic, bins: t.bins, bin_t0: pred.bin_t0, bin_ns: pred.bin_ns, events: pevs, color: '#d07000' });
  const timeline = new Timeline(tl, rows, rec.t_begin, rec.t_end, seek);
  window.owlView = { seek, now, video, rec, evs, rows, timeline };  // for the browser tests and the console

  if (rec.video) {
    status.textContent = 'preparing the video…';
    api(`/api/video_info?path=${enc(path)}`).then((vi) => {
      vstart = vi.start_ns;
      haveVideo = true;
      video.src = vi.url;
      status.textContent = `video ${vi.video}: ${vi.codec} ${vi.width}×${vi.height}, ${vi.transcoded ? 'transcoded to H.264' : 'remuxed'} (${fmtBytes(vi.size)})`;
    }).catch((e) => { status.textContent = 'video unavailable: ' + e.message; });
  } else {
    status.textContent = rec.video_error ? 'video unavailable: ' + rec.video_error : 'no video: space plays the timeline';
    stage.classList.add('novideo');
  }
  if (pred) {
    api(`/api/compare?gt=${enc(path)}&pred=${enc(predPath)}`).then((m) => {
      metrics.replaceChildren(h('h3', {}, 'owl idm eval'), metricsTable(m.metrics));
    }).catch((e) => { metrics.textContent = 'metrics unavailable: ' + e.message; });
  }
  document.onkeydown = (ev) => {
    if (ev.target.tagName === 'INPUT') return;
    if (ev.key === ' ' && !haveVideo) { playing = !playing; lastTick = performance.now(); ev.preventDefault(); }
  };

  evs.onload = () => refresh(true);
  if (pevs) pevs.onload = () => refresh(true);

  let lastListKey = '', lastDraw = 0;
  function refresh(force) {
    const t = now();
    evs.ensure(t);
    if (pevs) pevs.ensure(t);
    const st = evs.state(t);
    const sets = [{ keys: st.keys, cls: 'down' }];
    let pst = null;
    if (pevs) { pst = pevs.state(t); sets.push({ keys: pst.keys, cls: 'pred' }); }
    showKeys(kbd, sets);
    mouseBox.replaceChildren(...['left', 'middle', 'right'].map((b) => h('span', { class: 'mbtn' + (st.buttons.has(b) ? ' down' : ''), 'data-button': b }, b)),
      h('span', { class: 'scroll' + (st.scrolls.length ? ' active' : '') }, st.scrolls.length ? `scroll ${st.scrolls.map((s) => s[4] || s[3]).join(' ')}` : ''));
    clock.textContent = `${fmtSec(Math.max(0, t - rec.t_begin))} (pts ${fmtSec(t)})`;
    drawOverlay(st, pst);
    timeline.setNow(t);
    // event list: rows around now, re-rendered when the current event changes
    const all = evs.range(t - 5e9, t + 10e9).filter((e) => !hidden.has(e.topic));
    let cur = -1;
    for (let i = 0; i < all.length; i++) if (all[i].t <= t) cur = i;
    const lo = Math.max(0, cur - 40), hi = Math.min(all.length, lo + 160);
    const key = `${all.length ? all[lo].lt : ''}|${cur >= 0 ? all[cur].lt + all[cur].topic : ''}|${hi}`;
    if (force || key !== lastListKey) {
      lastListKey = key;
      list.replaceChildren(...all.slice(lo, hi).map((e, k) => h('div', {
        class: 'ev' + (lo + k === cur ? ' current' : ''), 'data-t': e.t, 'data-topic': e.topic,
        onclick: () => seek(e.t),
      }, h('span', { class: 'evt' }, fmtSec(e.t - rec.t_begin)), h('span', { class: 'evtopic' }, e.topic), h('span', { class: 'evsum' }, summary(e)))));
      if (!all.length) list.append(h('div', { class: 'ev empty' }, evs.loaded(t - 5e9, t + 10e9) ? 'no events here' : 'loading…'));
      const c = $('.ev.current', list);
      if (c) list.scrollTop = c.offsetTop - list.offsetTop - 60;
    }
  }
  // The overlay canvas covers the video element exactly (style.css), and its pixels are its CSS
  // size times the device pixel ratio: the picture box is computed in the same box it is drawn in.
  function drawOverlay(st, pst) {
    const W = overlay.clientWidth, H = overlay.clientHeight, dpr = window.devicePixelRatio || 1;
    if (overlay.width !== W * dpr || overlay.height !== H * dpr) { overlay.width = W * dpr; overlay.height = H * dpr; }
    const g = overlay.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    // screen coordinates -> the picture's box inside the element
    const vw = video.videoWidth || rec.screen[0] || rec.source[0] || 1920, vh = video.videoHeight || rec.screen[1] || rec.source[1] || 1080;
    const s = Math.min(W / vw, H / vh), ox = (W - vw * s) / 2, oy = (H - vh * s) / 2;
    const src = rec.source[0] ? rec.source : [vw, vh];
    const win = rec.window;  // a window capture: its rect is the picture when the sizes agree
    const inWin = win[2] > 0 && Math.abs(win[2] - src[0]) <= 16 && Math.abs(win[3] - src[1]) <= 16;
    const map = (x, y) => [ox + (x - (inWin ? win[0] : 0)) * vw / src[0] * s, oy + (y - (inWin ? win[1] : 0)) * vh / src[1] * s];
    const t = now();
    if (st.trail.length > 1) {
      g.lineWidth = 2;
      for (let i = 1; i < st.trail.length; i++) {
        const a = map(st.trail[i - 1][1], st.trail[i - 1][2]), b = map(st.trail[i][1], st.trail[i][2]);
        g.strokeStyle = `rgba(0,200,255,${0.2 + 0.8 * (1 - (t - st.trail[i][0]) / 1e9)})`;
        g.beginPath(); g.moveTo(...a); g.lineTo(...b); g.stroke();
      }
    }
    if (st.mouse) {
      const [x, y] = map(st.mouse[0], st.mouse[1]);
      g.fillStyle = st.buttons.size ? '#ff3030' : '#00c8ff';
      g.beginPath(); g.arc(x, y, 5, 0, 7); g.fill();
    }
    for (const [ct, cx, cy, b] of st.clicks) {
      const [x, y] = map(cx, cy), k = (t - ct) / 5e8;
      g.strokeStyle = b === 'right' ? `rgba(255,160,0,${1 - k})` : `rgba(255,40,40,${1 - k})`;
      g.lineWidth = 3; g.beginPath(); g.arc(x, y, 8 + 20 * k, 0, 7); g.stroke();
    }
    for (const sc of st.scrolls) {
      const [x, y] = sc[1] === null ? [W - 30, H / 2] : map(sc[1], sc[2]);
      g.fillStyle = 'rgba(40,220,40,0.9)';
      const dir = -(sc[4] || 0) || sc[3] || 0;
      g.beginPath(); g.moveTo(x, y + (dir < 0 ? -18 : 18)); g.lineTo(x - 8, y); g.lineTo(x + 8, y); g.fill();
    }
    // The predicted keys are listed beside the clock, not on the picture (where the video's
    // controls are).
    if (pst) predKeys.textContent = pst.ready ? 'pred keys: ' + ([...pst.keys].map(vkName).join(' ') || '(none)') : '';
  }
  const tick = () => {
    if (!document.body.contains(video)) return;  // the view was left
    const p = performance.now();
    if (playing && !haveVideo) { virtualT = Math.min(rec.t_end, virtualT + (p - lastTick) * 1e6); lastTick = p; }
    if (p - lastDraw > 50) { lastDraw = p; refresh(false); }
    requestAnimationFrame(tick);
  };
  video.addEventListener('seeked', () => refresh(true));
  window.addEventListener('resize', () => refresh(true));
  refresh(true);
  requestAnimationFrame(tick);
}

function metricsTable(m) {
  const rows = [];
  const walk = (o, pre) => {
    for (const [k, v] of Object.entries(o)) {
      if (v && typeof v === 'object') walk(v, pre + k + '.');
      else rows.push(h('tr', {}, h('td', {}, pre + k), h('td', { class: 'num' }, typeof v === 'number' ? (Number.isInteger(v) ? String(v) : v.toFixed(4)) : String(v))));
    }
  };
  walk(m, '');
  return h('table', { class: 'metrics-table' }, ...rows);
}

// ---------------------------------------------------------------- directory view
async function dirView(main, path) {
  const d = await api(`/api/list?path=${enc(path || '')}`);
  const recs = d.entries.filter((e) => e.kind === 'recording' && !e.error);
  const rows = d.entries.map((e) => {
    let link;
    if (e.kind === 'dir') link = `#/dir?path=${enc(e.path)}`;
    else if (e.kind === 'recording') link = `#/rec?path=${enc(e.path)}`;
    else if (e.kind === 'fsl') link = `#/fsl?path=${enc(e.path)}`;
    else if (e.kind === 'events') link = `#/events?path=${enc(e.path)}`;
    else if (e.kind === 'run') link = `#/run?path=${enc(e.path)}`;
    else link = `/files/${e.path.split('/').map(enc).join('/')}`;
    const thumb = e.kind === 'recording' && !e.error ? h('img', { class: 'thumb', loading: 'lazy', src: `/api/frame?path=${enc(e.path)}&width=160`, alt: '', onerror: (ev) => ev.target.remove() }) : '';
    return h('tr', { class: 'entry', 'data-kind': e.kind },
      h('td', {}, thumb), h('td', {}, h('a', { href: link }, e.name + (e.kind === 'dir' ? '/' : ''))), h('td', {}, e.kind),
      h('td', { class: 'num' }, fmtBytes(e.size)), h('td', { class: 'num' }, e.duration_ns !== undefined ? fmtSec(e.duration_ns) : ''),
      h('td', {}, e.error ? h('span', { class: 'error' }, e.error) : (e.topics || []).join(', ')));
  });
  const cmp = h('div', { class: 'compare-form' });
  if (recs.length >= 2) {
    const sel = (id) => h('select', { id }, ...recs.map((r) => h('option', { value: r.path }, r.name)));
    const gt = sel('cmp-gt'), pr = sel('cmp-pred');
    pr.selectedIndex = 1;
    cmp.append('Compare ground truth ', gt, ' with pseudo-labels ', pr, ' ',
      h('button', { onclick: () => { location.hash = `#/cmp?gt=${enc(gt.value)}&pred=${enc(pr.value)}`; } }, 'compare'));
  }
  main.replaceChildren(h('h2', {}, '/' + d.path),
    h('table', { class: 'dir' }, h('tr', {}, ...['', 'name', 'kind', 'size', 'duration', 'topics'].map((x) => h('th', {}, x))), ...rows),
    cmp);
}

// ---------------------------------------------------------------- FSL dataset view
async function fslView(main, path, seq) {
  const ds = await api(`/api/fsl?path=${enc(path)}`);
  seq = Math.max(0, Math.min(seq, ds.num_sequences - 1));
  const s = await api(`/api/fsl/sequence?path=${enc(path)}&index=${seq}`);
  const go = (n) => { location.hash = `#/fsl?path=${enc(path)}&seq=${n}`; };
  const num = h('input', { type: 'number', min: 0, max: ds.num_sequences - 1, value: seq, onchange: (ev) => go(+ev.target.value) });
  const eps = h('select', { onchange: (ev) => go(+ev.target.value) },
    ...ds.episodes.map((e) => h('option', { value: e.first_sequence, selected: s.episode === e.index ? 'selected' : null }, `episode ${e.index}: ${e.path} (${e.num_sequences} seq.)`)));
  const text = h('div', { class: 'tokens', id: 'tokens' });
  let frame = 0, inImage = false;
  for (const [id, tok] of s.tokens) {
    if (tok === '<img>') { inImage = true; continue; }
    if (inImage) {
      if (tok === '</img>') {
        const f = s.frames[frame++];
        text.append(f && f.video ? h('img', { class: 'frame', title: `${f.uri} @ ${fmtSec(f.pts_ns)}`, src: `/api/frame?path=${enc(f.video)}&pts_ns=${f.pts_ns}&width=160`, loading: 'lazy' })
          : h('span', { class: 'tok img', title: f ? `${f.uri}: ${f.error || 'not served'}` : 'no frame' }, '[frame]'));
        inImage = false;
      }
      continue;
    }
    text.append(h('span', { class: 'tok' + (tok.startsWith('<EVENT_START>') ? ' start' : ''), title: `id ${id}` }, tok || `#${id}`));
  }
  main.replaceChildren(h('h2', {}, 'FSL dataset ' + path),
    h('div', { class: 'fslnav' }, h('button', { onclick: () => go(seq - 1) }, '◀'), ' sequence ', num, ` of ${ds.num_sequences} `, h('button', { onclick: () => go(seq + 1) }, '▶'), ' ', eps),
    h('p', {}, `episode ${s.episode}, ${s.num_tokens} tokens, ${s.num_events} events, ${s.frames.length} frames (seq_len ${ds.seq_len})`),
    text);
  const missing = s.frames.filter((f) => !f.video);
  if (missing.length) main.insertBefore(h('p', { class: 'error', id: 'fsl-missing' }, `${missing.length} of ${s.frames.length} frames have no thumbnail: ${missing[0].uri}: ${missing[0].error || 'not served'}`), text);
}

// ---------------------------------------------------------------- event dataset view
async function eventsView(main, path) {
  const d = await api(`/api/event_dataset?path=${enc(path)}`);
  const m = d.meta || {};
  const splits = Object.entries(m.splits || {}).map(([k, v]) => `${k} ${v}`).join(', ');
  const rows = d.episodes.map((e) => h('tr', { class: 'episode' },
    h('td', {}, e.recording ? h('a', { href: `#/rec?path=${enc(e.recording)}` }, e.path) : h('span', { title: 'the recording is not under the served folder' }, e.path)),
    h('td', {}, e.split || ''), h('td', { class: 'num' }, e.kept_ns !== undefined ? fmtSec(e.kept_ns) : ''),
    h('td', {}, Object.entries(e.events || {}).map(([k, v]) => `${k} ${v}`).join(', ')),
    h('td', {}, e.error ? h('span', { class: 'error' }, e.error) : Object.entries(e.bad || {}).filter(([, v]) => v).map(([k, v]) => `${k} ${v}`).join(', '))));
  const files = ['meta.json', 'episodes.jsonl', 'train/events.jsonl', 'test/events.jsonl'].map((f) => h('a', { href: `/files/${(path + '/' + f).split('/').map(enc).join('/')}` }, f));
  main.replaceChildren(h('h2', {}, 'event dataset ' + path),
    h('p', {}, `${m.format || ''}: ${m.num_episodes ?? d.episodes.length} episodes (${splits}), recordings from ${m.mcap_root_directory || '?'}`),
    h('p', {}, 'files: ', ...files.flatMap((a) => [a, ' '])),
    h('table', { class: 'dir', id: 'episodes' }, h('tr', {}, ...['episode', 'split', 'kept', 'events', 'bad'].map((x) => h('th', {}, x))), ...rows),
    d.truncated ? h('p', {}, 'only the first episodes are listed') : '',
    h('details', {}, h('summary', {}, 'meta.json'), h('pre', { class: 'info' }, JSON.stringify(m, null, 1))));
}

// ---------------------------------------------------------------- training run view
// A metrics.jsonl record with its nested numbers as top-level keys: accuracy_by_role.key,
// motion_pearson[0], misaligned_frames.loss_by_role.delta, ...
function flattenMetrics(r) {
  const out = {};
  const walk = (v, k) => {
    if (Array.isArray(v)) v.forEach((x, i) => walk(x, `${k}[${i}]`));
    else if (v && typeof v === 'object') for (const [kk, x] of Object.entries(v)) walk(x, k ? `${k}.${kk}` : kk);
    else out[k] = v;
  };
  walk(r, '');
  return out;
}

async function runView(main, path) {
  const canvas = h('canvas', { class: 'chart', id: 'chart' });
  const keySel = h('select', { id: 'metric' });
  const status = h('div', { class: 'status', id: 'run-status' });
  main.replaceChildren(h('h2', {}, 'run ' + path), h('div', {}, 'metric ', keySel, ' (live: new lines appear as they are written)'), canvas, status);
  const recs = [];
  let offset = 0;
  const keys = new Set();
  const draw = () => {
    const key = keySel.value || 'loss';
    const W = canvas.clientWidth, H = 360, dpr = window.devicePixelRatio || 1;
    canvas.width = W * dpr; canvas.height = H * dpr; canvas.style.height = H + 'px';
    const g = canvas.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    const series = {};
    for (const r of recs) if (typeof r[key] === 'number' && typeof r.step === 'number') (series[r.split || 'train'] ||= []).push([r.step, r[key]]);
    const pts = Object.values(series).flat();
    canvas.dataset.points = pts.length;
    canvas.dataset.series = Object.keys(series).join(' ');
    if (!pts.length) { g.fillText('no values of ' + key, 20, 20); return; }
    const x0 = Math.min(...pts.map((p) => p[0])), x1 = Math.max(...pts.map((p) => p[0])) || 1;
    const y0 = Math.min(...pts.map((p) => p[1])), y1 = Math.max(...pts.map((p) => p[1]));
    const X = (x) => 50 + (x - x0) / ((x1 - x0) || 1) * (W - 70), Y = (y) => H - 30 - (y - y0) / ((y1 - y0) || 1) * (H - 50);
    g.strokeStyle = '#999'; g.strokeRect(50, 20, W - 70, H - 50);
    g.fillStyle = '#333'; g.font = '11px sans-serif';
    g.fillText(y1.toPrecision(4), 2, 24); g.fillText(y0.toPrecision(4), 2, H - 30); g.fillText('step ' + x0, 50, H - 12); g.fillText('step ' + x1, W - 80, H - 12);
    const colors = { train: '#3366cc', val: '#d07000' };
    let k = 0;
    for (const [name, s] of Object.entries(series)) {
      g.strokeStyle = colors[name] || ['#2a2', '#a2a', '#2aa'][k++ % 3];
      g.lineWidth = 1.5; g.beginPath();
      s.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y))));
      g.stroke();
      g.fillStyle = g.strokeStyle; g.fillText(name, W - 60, 34 + 14 * Object.keys(series).indexOf(name));
    }
  };
  keySel.addEventListener('change', draw);
  const poll = async () => {
    if (!document.body.contains(canvas)) return;
    try {
      const j = await api(`/api/run?path=${enc(path)}&offset=${offset}`);
      if (j.offset < offset) recs.length = 0;
      offset = j.offset;
      for (const raw of j.records) {
        const r = flattenMetrics(raw);
        recs.push(r);
        for (const [k, v] of Object.entries(r)) if (typeof v === 'number' && k !== 'step' && !keys.has(k)) { keys.add(k); keySel.append(h('option', { value: k, selected: k === 'loss' ? 'selected' : null }, k)); }
      }
      status.textContent = `${recs.length} records, ${fmtBytes(j.size)}`;
      draw();
    } catch (e) { status.textContent = e.message; }
    setTimeout(poll, 2000);
  };
  poll();
}

// ---------------------------------------------------------------- routing
async function route() {
  const main = $('#main');
  delete main.dataset.ready;  // set again once this view has rendered
  const [view, q] = (location.hash.slice(2) || '').split('?');
  const p = new URLSearchParams(q || '');
  const crumbs = $('#crumbs');
  crumbs.replaceChildren();
  const parts = (p.get('path') || p.get('gt') || '').split('/').filter(Boolean);
  parts.forEach((part, i) => {
    const sub = parts.slice(0, i + 1).join('/');
    crumbs.append(' / ', i < parts.length - 1 ? h('a', { href: `#/dir?path=${enc(sub)}` }, part) : part);
  });
  document.title = 'owl view ' + (p.get('path') || '');
  try {
    if (view === 'rec') await recordingView(main, p.get('path'));
    else if (view === 'cmp') await recordingView(main, p.get('gt'), p.get('pred'));
    else if (view === 'fsl') await fslView(main, p.get('path'), +(p.get('seq') || 0));
    else if (view === 'events') await eventsView(main, p.get('path'));
    else if (view === 'run') await runView(main, p.get('path'));
    else if (view === 'dir') await dirView(main, p.get('path') || '');
    else {
      const cfg = await api('/api/config');
      if (cfg.default) { location.replace(`#/rec?path=${enc(cfg.default)}`); return; }
      await dirView(main, '');
    }
    main.dataset.ready = view || 'dir';
  } catch (e) {
    main.replaceChildren(h('p', { class: 'error', id: 'error' }, e.message));
    main.dataset.ready = 'error';
  }
}
window.addEventListener('hashchange', route);
route();
