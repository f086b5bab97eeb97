#include "view/viewer_page.h"

namespace omla::view {

namespace {

const char* kStyle = R"CSS(
:root { --bg:#f4f5f7; --card:#fff; --ink:#1d2330; --muted:#6b7385; --line:#e3e6ec; --accent:#2f6fde; --ok:#1e9e5a; --bad:#d2452f; }
* { box-sizing: border-box; }
body { margin:0; font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color:var(--ink); background:var(--bg); }
header { display:flex; align-items:baseline; gap:18px; padding:14px 22px; background:#1d2330; color:#fff; }
header h1 { font-size:18px; margin:0; font-weight:600; }
header .stats { color:#b9c1d3; font-size:13px; }
.layout { display:grid; grid-template-columns: 400px 1fr; gap:16px; padding:16px; align-items:start; }
.card { background:var(--card); border:1px solid var(--line); border-radius:10px; box-shadow:0 1px 2px rgba(20,30,50,.05); }
aside.card { position:sticky; top:12px; max-height:calc(100vh - 24px); display:flex; flex-direction:column; }
.filters { padding:12px; border-bottom:1px solid var(--line); display:flex; flex-direction:column; gap:8px; }
.filters select, .filters input { width:100%; padding:6px 8px; border:1px solid var(--line); border-radius:6px; font:inherit; background:#fff; }
.count { color:var(--muted); font-size:12px; }
.list { overflow:auto; }
table { border-collapse:collapse; width:100%; }
th, td { text-align:left; padding:6px 10px; border-bottom:1px solid var(--line); white-space:nowrap; }
th { position:sticky; top:0; background:#fafbfc; font-weight:600; color:var(--muted); font-size:12px; }
td.task { white-space:normal; max-width:150px; }
td.src { max-width:96px; overflow:hidden; text-overflow:ellipsis; }
tbody tr { cursor:pointer; }
tbody tr:hover { background:#f2f6ff; }
tbody tr.sel { background:#e3ecff; }
.num { text-align:right; font-variant-numeric: tabular-nums; }
.badge { display:inline-block; padding:1px 7px; border-radius:9px; font-size:11px; font-weight:600; }
.badge.ok { background:#ddf3e6; color:var(--ok); } .badge.bad { background:#fbe3df; color:var(--bad); } .badge.unk { background:#eceef2; color:var(--muted); }
main { display:flex; flex-direction:column; gap:16px; min-width:0; }
.head { padding:14px 18px; }
.head h2 { margin:0 0 4px; font-size:17px; }
.head .meta { color:var(--muted); }
.streams { display:grid; grid-template-columns: repeat(auto-fill, minmax(230px, 1fr)); gap:12px; padding:0 18px 12px; }
figure { margin:0; }
figure video, figure img.frame { width:100%; aspect-ratio: var(--ar, 1); background:#111; border-radius:8px; display:block; image-rendering: pixelated; object-fit:contain; }
figcaption { color:var(--muted); font-size:12px; margin-top:4px; }
.controls { display:flex; align-items:center; gap:12px; padding:10px 18px 16px; }
.controls input[type=range] { flex:1; accent-color: var(--accent); }
button { font:inherit; padding:5px 14px; border-radius:6px; border:1px solid var(--accent); background:var(--accent); color:#fff; cursor:pointer; }
.framelabel { font-variant-numeric: tabular-nums; color:var(--muted); min-width:150px; text-align:right; }
section.card h3 { margin:0; padding:12px 18px 0; font-size:14px; }
.plots { display:grid; grid-template-columns: repeat(auto-fill, minmax(420px, 1fr)); gap:6px 18px; padding:6px 18px 14px; }
.plot { cursor:crosshair; } .plot svg { width:100%; height:auto; display:block; }
.plot .title { font-size:12px; color:var(--muted); margin:6px 0 0; }
.legend { display:flex; flex-wrap:wrap; gap:2px 10px; font-size:11px; color:var(--muted); }
.legend i { display:inline-block; width:10px; height:3px; margin-right:4px; vertical-align:middle; }
.anchor { display:grid; grid-template-columns: 1fr 1fr 1.2fr; gap:14px; padding:10px 18px 16px; align-items:start; }
.anchor select { padding:4px 6px; border-radius:6px; border:1px solid var(--line); font:inherit; }
.muted { color:var(--muted); } .empty { padding:40px; text-align:center; color:var(--muted); }
.notes { padding:8px 18px 12px; color:var(--muted); font-size:12px; }
)CSS";

const char* kScript = R"JS(
(function () {
  const D = OMLA_INDEX, fps = D.fps || 10;
  const palette = ['#2f6fde', '#e4572e', '#17a398', '#f3a712', '#8e44ad', '#6c8ead', '#c0392b', '#27ae60', '#d35400', '#34495e'];
  const loaded = {}, waiting = {};
  let cur = null, frame = 0, playing = false, videos = [];
  const $ = (id) => document.getElementById(id);
  const el = (tag, attrs, html) => { const e = document.createElement(tag); for (const k in attrs || {}) e.setAttribute(k, attrs[k]); if (html !== undefined) e.innerHTML = html; return e; };
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
  const pad = (n) => String(n).padStart(5, '0');
  const taskName = (t) => D.tasks[t] || ('task ' + t);
  const badge = (s) => s === true ? '<span class="badge ok">success</span>' : s === false ? '<span class="badge bad">failed</span>' : '<span class="badge unk">unknown</span>';

  window.omlaView = { episodeLoaded(ep) { loaded[ep.episode] = ep; (waiting[ep.episode] || []).forEach((f) => f(ep)); delete waiting[ep.episode]; } };
  function load(e, then) {
    if (loaded[e]) return then(loaded[e]);
    (waiting[e] = waiting[e] || []).push(then);
    if (waiting[e].length === 1) document.body.appendChild(el('script', { src: 'episodes/e' + pad(e) + '.js' }));
  }

  // --- the index ---
  const taskSel = $('task'), search = $('search');
  D.tasks.forEach((t, i) => { if (D.episodes.some((e) => e.task === i)) taskSel.appendChild(el('option', { value: i }, esc(i + ': ' + t))); });
  function renderList() {
    const t = taskSel.value, q = search.value.trim().toLowerCase();
    const rows = D.episodes.filter((e) => (t === '' || e.task === +t) && (!q || taskName(e.task).toLowerCase().includes(q) || String(e.episode) === q || e.source.toLowerCase().includes(q)));
    const body = $('rows'); body.innerHTML = '';
    rows.forEach((e) => {
      const tr = el('tr', { 'data-e': e.episode }, '<td class="num">' + e.episode + '</td><td class="task">' + esc(taskName(e.task)) + '</td><td class="num">' + e.length +
        '</td><td class="src" title="' + esc(e.source) + '">' + esc(e.source) + '</td><td>' + badge(e.success) + '</td>');
      if (cur && cur.episode === e.episode) tr.className = 'sel';
      tr.onclick = () => select(e.episode);
      body.appendChild(tr);
    });
    $('count').textContent = rows.length + ' of ' + D.episodes.length + ' episodes' + (D.episodes.length < D.episodes_total ? ' (the store has ' + D.episodes_total + ')' : '');
  }
  taskSel.onchange = renderList; search.oninput = renderList;

  // --- one episode ---
  function mediaOf(e, s) { // paths of episode e's stream s by the writer's naming
    const stem = 'media/e' + pad(e) + '_' + s.key.split('.').pop() + (s.key.includes('.depth.') ? '_depth' : '');
    return D.video === 'frames' ? { frames: stem + '/' } : { src: stem + (D.video === 'mp4' ? '.mp4' : '.webm') };
  }
  function streamView(s, media, poster) {
    const fig = el('figure');
    fig.style.setProperty('--ar', s.width / s.height);
    let view;
    if (media.frames) { view = el('img', { class: 'frame', src: media.frames + pad(0) + '.jpg', alt: s.name }); view.frames = media.frames; }
    else { view = el('video', { muted: '', playsinline: '', preload: 'auto', src: media.src }); if (poster) view.poster = poster; view.muted = true; }
    fig.appendChild(view);
    return { fig, view };
  }
  function show(view, f) {
    if (view.frames) view.src = view.frames + pad(f) + '.jpg';
    else if (Math.abs(view.currentTime * fps - (f + 0.5)) > 0.5) view.currentTime = (f + 0.5) / fps;
  }

  function niceTicks(lo, hi, n, integer) {
    const span = hi - lo || 1, raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    let step = [1, 2, 5, 10].map((m) => m * mag).find((s) => span / s <= n) || 10 * mag;
    if (integer) step = Math.max(1, Math.round(step));
    const out = []; for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9; v += step) out.push(+v.toFixed(10));
    return out;
  }
  function plot(series, T) {
    const W = 600, H = 170, L = 46, R = 8, Tp = 8, B = 22;
    let lo = Infinity, hi = -Infinity;
    series.values.forEach((line) => line.forEach((v) => { if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }));
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
    const m = (hi - lo) * 0.06; lo -= m; hi += m;
    const x = (t) => L + (W - L - R) * (T > 1 ? t / (T - 1) : 0.5), y = (v) => Tp + (H - Tp - B) * (1 - (v - lo) / (hi - lo));
    let svg = '<svg viewBox="0 0 ' + W + ' ' + H + '" xmlns="http://www.w3.org/2000/svg"><rect x="' + L + '" y="' + Tp + '" width="' + (W - L - R) + '" height="' + (H - Tp - B) + '" fill="#fbfcfd" stroke="#e3e6ec"/>';
    niceTicks(lo, hi, 4, false).forEach((v) => { svg += '<line x1="' + L + '" x2="' + (W - R) + '" y1="' + y(v) + '" y2="' + y(v) + '" stroke="#eef0f4"/><text x="' + (L - 5) + '" y="' + (y(v) + 4) + '" font-size="10" text-anchor="end" fill="#6b7385">' + (+v.toPrecision(3)) + '</text>'; });
    niceTicks(0, T - 1, 8, true).forEach((t) => { svg += '<text x="' + x(t) + '" y="' + (H - 6) + '" font-size="10" text-anchor="middle" fill="#6b7385">' + t + '</text>'; });
    series.values.forEach((line, d) => {
      let p = ''; line.forEach((v, t) => { if (v !== null) p += (p ? 'L' : 'M') + x(t).toFixed(1) + ',' + y(v).toFixed(1); });
      svg += '<path d="' + p + '" fill="none" stroke="' + palette[d % palette.length] + '" stroke-width="1.6"/>';
    });
    svg += '<line class="cursor" x1="' + x(0) + '" x2="' + x(0) + '" y1="' + Tp + '" y2="' + (H - B) + '" stroke="#1d2330" stroke-width="1.2" stroke-dasharray="3 2"/></svg>';
    const div = el('div', { class: 'plot' }, '<div class="title">' + esc(series.key) + '</div>' + svg + '<div class="legend">' +
      series.names.map((n, d) => '<span><i style="background:' + palette[d % palette.length] + '"></i>' + esc(n.startsWith(series.key + '[') ? n.slice(series.key.length) : n) + '</span>').join('') + '</div>');
    div.cursorX = x;
    div.querySelector('svg').onclick = (ev) => { const r = ev.currentTarget.getBoundingClientRect(); const t = Math.round(((ev.clientX - r.left) / r.width * W - L) / (W - L - R) * (T - 1)); pause(); setFrame(t); };
    return div;
  }
  function plotGroup(title, list, T) {
    if (!list.length) return null;
    const sec = el('section', { class: 'card' }, '<h3>' + title + '</h3>');
    const grid = el('div', { class: 'plots' }); list.forEach((s) => grid.appendChild(plot(s, T))); sec.appendChild(grid);
    return sec;
  }

  let anchorPartner = null, anchorQuery = null, anchorView = null, anchorPlot = null;
  function anchorSection(ep) {
    const sec = el('section', { class: 'card' }, '<h3>Anchors: the frame the OMLA sampler pairs this one with</h3>');
    if (!ep.anchors.length) { sec.appendChild(el('div', { class: 'notes' }, D.anchors_from ? 'no other episode of this task has a page' : 'no feature cache in this store: run <code>omla features</code> to see anchors')); return sec; }
    const s = ep.streams.find((x) => !x.key.includes('.depth.')) || ep.streams[0];
    const box = el('div', { class: 'anchor' });
    const left = streamView(s, mediaOf(ep.episode, s), s.poster), right = streamView(s, mediaOf(ep.anchors[0].partner, s), null);
    left.fig.appendChild(el('figcaption', { id: 'aq' })); right.fig.appendChild(el('figcaption', { id: 'ap' }));
    const side = el('div');
    const sel = el('select', { id: 'partner' });
    ep.anchors.forEach((a, k) => sel.appendChild(el('option', { value: k }, 'episode ' + a.partner + ' (' + a.steps.length + ' query frames)')));
    side.appendChild(el('div', { class: 'muted' }, 'candidate episode (same task)'));
    side.appendChild(sel);
    const T = ep.length, curve = el('div', { class: 'plot' });
    side.appendChild(curve);
    side.appendChild(el('div', { class: 'notes' }, 'anchor step m against query step n (nearest f_ve frame, exact search' + (D.anchors_from ? ', cache ' + esc(D.anchors_from.slice(0, 12)) : '') + ')'));
    const drawCurve = () => { const a = ep.anchors[+sel.value]; anchorPartner = a; curve.innerHTML = ''; anchorPlot = plot({ key: 'anchor step in episode ' + a.partner, names: ['anchor step'], values: [a.steps] }, T); curve.appendChild(anchorPlot);
      const p = mediaOf(a.partner, s); if (p.frames) right.view.frames = p.frames; else right.view.src = p.src; setFrame(frame); };
    sel.onchange = drawCurve;
    box.appendChild(left.fig); box.appendChild(right.fig); box.appendChild(side); sec.appendChild(box);
    anchorQuery = left.view; anchorView = right.view;
    setTimeout(drawCurve, 0);
    return sec;
  }

  function setFrame(f, fromVideo) {
    if (!cur) return;
    frame = Math.max(0, Math.min(cur.length - 1, f | 0));
    $('slider').value = frame;
    $('framelabel').textContent = 'frame ' + frame + ' / ' + (cur.length - 1) + ' · ' + (frame / fps).toFixed(2) + ' s';
    if (!fromVideo) videos.forEach((v) => show(v, frame));
    document.querySelectorAll('#episode .plot').forEach((p) => { const c = p.querySelector('.cursor'); if (c && p.cursorX) { const X = p.cursorX(p === anchorPlot ? frame : frame); c.setAttribute('x1', X); c.setAttribute('x2', X); } });
    if (anchorPartner) {
      const m = anchorPartner.steps[frame];
      show(anchorQuery, frame); show(anchorView, m);
      $('aq').textContent = 'episode ' + cur.episode + ', step ' + frame + ' (query)';
      $('ap').textContent = 'episode ' + anchorPartner.partner + ', step ' + m + ' (anchor)';
    }
  }
  function pause() { playing = false; videos.forEach((v) => v.pause && v.pause()); if ($('play')) $('play').textContent = 'Play'; }
  function play() {
    if (!cur) return;
    if (frame >= cur.length - 1) setFrame(0);
    playing = true; $('play').textContent = 'Pause';
    const real = videos.filter((v) => v.play);
    real.forEach((v) => v.play().catch(() => {}));
    const t0 = performance.now(), f0 = frame;
    const tick = () => {
      if (!playing) return;
      const f = real.length ? Math.floor(real[0].currentTime * fps) : f0 + Math.floor((performance.now() - t0) / 1000 * fps);
      if (f >= cur.length - 1 || (real.length && real[0].ended)) { setFrame(cur.length - 1); pause(); return; }
      setFrame(f, real.length > 0); if (!real.length) videos.forEach((v) => show(v, frame));
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  function render(ep) {
    pause();
    cur = ep; frame = 0; anchorPartner = null;
    const info = D.episodes.find((e) => e.episode === ep.episode) || {};
    const box = $('episode'); box.innerHTML = '';
    const head = el('section', { class: 'card' });
    head.appendChild(el('div', { class: 'head' }, '<h2>Episode ' + ep.episode + ' · ' + esc(taskName(ep.task)) + '</h2><div class="meta">' + ep.length + ' steps (' + (ep.length / fps).toFixed(1) +
      ' s at ' + fps + ' Hz) · source ' + esc(info.source || '-') + ' · ' + badge(info.success) + '</div>'));
    const grid = el('div', { class: 'streams' });
    videos = [];
    ep.streams.forEach((s) => { const v = streamView(s, s.src ? { src: s.src } : { frames: s.frames }, s.poster); v.fig.appendChild(el('figcaption', {}, esc(s.name) + ' · ' + s.width + '×' + s.height)); grid.appendChild(v.fig); videos.push(v.view); });
    if (!ep.streams.length) grid.appendChild(el('div', { class: 'muted' }, 'no camera columns'));
    head.appendChild(grid);
    const ctl = el('div', { class: 'controls' }, '<button id="play">Play</button><input id="slider" type="range" min="0" value="0"><span id="framelabel" class="framelabel"></span>');
    head.appendChild(ctl);
    box.appendChild(head);
    $('slider').max = ep.length - 1;
    $('slider').oninput = (e) => { pause(); setFrame(+e.target.value); };
    $('play').onclick = () => (playing ? pause() : play());
    [['Actions', ep.actions], ['Proprio', ep.proprio], ['Other low-dim columns', ep.other]].forEach(([t, l]) => { const g = plotGroup(t, l, ep.length); if (g) box.appendChild(g); });
    box.appendChild(anchorSection(ep));
    setFrame(0);
    document.querySelectorAll('#rows tr').forEach((tr) => tr.classList.toggle('sel', +tr.dataset.e === ep.episode));
  }
  function select(e) { history.replaceState(null, '', '#e=' + e); load(e, render); }

  document.addEventListener('keydown', (ev) => {
    if (!cur || ev.target.tagName === 'INPUT') return;
    if (ev.key === 'ArrowRight') { pause(); setFrame(frame + 1); } else if (ev.key === 'ArrowLeft') { pause(); setFrame(frame - 1); } else if (ev.key === ' ') { ev.preventDefault(); playing ? pause() : play(); }
  });
  renderList();
  const m = /e=(\d+)/.exec(location.hash), first = m ? +m[1] : (D.episodes[0] || {}).episode;
  if (first !== undefined) select(first);
})();
)JS";

// JSON inside a <script> element: "</" would end it, and "<!--" then "<script" would keep the page's own
// "</script>" from ending it, so no '<' is left (it can stand only inside JSON strings, where \u003c means it)
std::string script_safe(const std::string& json) {
  std::string out;
  out.reserve(json.size());
  for (char c : json) {
    if (c == '<') out += "\\u003c";
    else out += c;
  }
  return out;
}

std::string html_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '"') out += "&quot;";
    else out += c;
  }
  return out;
}

}  // namespace

std::string viewer_page_html(const nlohmann::json& index) {
  const std::string store = index.value("store", std::string("store"));
  std::string stats = std::to_string(index.value("episodes_total", 0)) + " episodes · " +
                      std::to_string(index.value("steps_total", 0)) + " steps · " +
                      std::to_string(index["tasks"].size()) + " tasks · " + index["fps"].dump() + " Hz";
  if (index.value("foreign", false)) stats += " · read in place (diffusion_policy layout)";
  std::string notes;
  for (auto& n : index.value("notes", nlohmann::json::array()))
    notes += "<div>" + html_escape(n.get<std::string>()) + "</div>";
  std::string html;
  html +=
      "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" "
      "content=\"width=device-width, initial-scale=1\">";
  html +=
      "<title>" + html_escape(store) + " · omla view</title><style>" + std::string(kStyle) + "</style></head><body>\n";
  html +=
      "<header><h1>" + html_escape(store) + "</h1><span class=\"stats\">" + html_escape(stats) + "</span></header>\n";
  html +=
      "<div class=\"layout\"><aside class=\"card\"><div class=\"filters\"><select id=\"task\"><option value=\"\">all "
      "tasks</option></select>";
  html +=
      "<input id=\"search\" type=\"search\" placeholder=\"filter: task words, episode or source\"><span id=\"count\" "
      "class=\"count\"></span></div>";
  html +=
      "<div class=\"list\"><table><thead><tr><th class=\"num\">#</th><th>task</th><th "
      "class=\"num\">steps</th><th>source</th><th>success</th></tr></thead>";
  html += "<tbody id=\"rows\"></tbody></table></div>" +
          (notes.empty() ? "" : "<div class=\"notes\">" + notes + "</div>") + "</aside>\n";
  html += "<main id=\"episode\"><div class=\"card empty\">select an episode</div></main></div>\n";
  html += "<script>const OMLA_INDEX = " + script_safe(index.dump()) + ";</script>\n<script>" + std::string(kScript) +
          "</script>\n</body></html>\n";
  return html;
}

}  // namespace omla::view
