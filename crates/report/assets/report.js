(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('data').textContent);
  var R = { frame: 0, playing: false, frames: 0, figures: D.figures || 0, errors: [] };
  window.armctlReport = R;
  var tip = document.getElementById('tip');
  var NS = 'http://www.w3.org/2000/svg';
  function fmt(v) {
    if (v === null || v === undefined) return '-';
    var a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(4);
    return String(Math.round(v * 1e6) / 1e6);
  }

  // Hover read-outs of the charts.
  (D.charts || []).forEach(function (c) {
    var svg = document.getElementById(c.id);
    if (!svg || !c.series.length) return;
    var g = svg.dataset, l = +g.l, t = +g.t, pw = +g.pw, ph = +g.ph;
    var x0 = +g.x0, x1 = +g.x1, y0 = +g.y0, y1 = +g.y1, log = g.log === 'true', logx = g.logx === 'true', xy = g.xy === 'true';
    var cursor = svg.querySelector('.cursor');
    function nearest(xs, x) {
      var lo = 0, hi = xs.length - 1;
      while (hi - lo > 1) { var m = (lo + hi) >> 1; if (xs[m] === null || xs[m] < x) lo = m; else hi = m; }
      return Math.abs(xs[lo] - x) <= Math.abs(xs[hi] - x) ? lo : hi;
    }
    svg.addEventListener('mousemove', function (ev) {
      var r = svg.getBoundingClientRect();
      var sx = (ev.clientX - r.left) * (svg.viewBox.baseVal.width / r.width);
      var sy = (ev.clientY - r.top) * (svg.viewBox.baseVal.height / r.height);
      if (sx < l || sx > l + pw || sy < t || sy > t + ph) { tip.style.display = 'none'; cursor.setAttribute('visibility', 'hidden'); return; }
      var x = x0 + (sx - l) / pw * (x1 - x0);
      if (logx) x = Math.pow(10, x);
      var lines;
      if (xy) {
        var y = y0 + (t + ph - sy) / ph * (y1 - y0);
        lines = [c.xlabel + ' = ' + fmt(x), 'y = ' + fmt(log ? Math.pow(10, y) : y)];
      } else {
        lines = [c.xlabel + ' = ' + fmt(x)];
        c.series.forEach(function (s) { var xs = s.x || c.series[0].x; var i = nearest(xs, x); lines.push(s.label + ': ' + fmt(s.y[i])); });
      }
      cursor.setAttribute('x1', sx); cursor.setAttribute('x2', sx); cursor.setAttribute('visibility', 'visible');
      tip.textContent = lines.join('\n');
      tip.style.left = (ev.clientX + 14) + 'px'; tip.style.top = (ev.clientY + 10) + 'px'; tip.style.display = 'block';
    });
    svg.addEventListener('mouseleave', function () { tip.style.display = 'none'; cursor.setAttribute('visibility', 'hidden'); });
  });

  // Sweep: the re-run command of any run id.
  var runid = document.getElementById('runid'), rerun = document.getElementById('rerun');
  if (runid && rerun) {
    runid.addEventListener('input', function () { rerun.textContent = rerun.dataset.template.replace('{ID}', runid.value); });
  }
  document.querySelectorAll('rect.cell').forEach(function (cell) {
    cell.addEventListener('click', function () {
      if (runid) { runid.value = cell.dataset.run; runid.dispatchEvent(new Event('input')); }
    });
  });

  // The arm.
  var A = D.anim, arm = document.getElementById('arm');
  if (!A || !arm) return;
  var T = A.t, nf = T.length, np = A.parents.length;
  R.frames = nf;
  var slider = document.getElementById('slider'), play = document.getElementById('play');
  var speed = document.getElementById('speed'), timeEl = document.getElementById('time');
  var view = document.getElementById('view');
  slider.max = String(Math.max(nf - 1, 0));
  var W = 560, H = 460, M = 24, proj, sc, ox, oy;
  function project(x, y, z) {
    if (A.planar) return [y, z];
    var v = view ? view.value : 'iso';
    if (v === 'xz') return [x, z];
    if (v === 'yz') return [y, z];
    if (v === 'xy') return [x, y];
    return [(x - y) * 0.8660254, z + (x + y) * 0.25];
  }
  function fit() {
    var u0 = Infinity, u1 = -Infinity, v0 = Infinity, v1 = -Infinity;
    function add(p) { if (p[0] < u0) u0 = p[0]; if (p[0] > u1) u1 = p[0]; if (p[1] < v0) v0 = p[1]; if (p[1] > v1) v1 = p[1]; }
    A.runs.forEach(function (r) {
      for (var f = 0; f < nf; f += Math.max(1, Math.floor(nf / 100))) {
        var P = r.points[f];
        for (var k = 0; k < np; k++) add(project(P[3 * k], P[3 * k + 1], P[3 * k + 2]));
      }
    });
    for (var i = 0; i + 2 < A.desired.length; i += 3) add(project(A.desired[i], A.desired[i + 1], A.desired[i + 2]));
    if (!isFinite(u0)) { u0 = -1; u1 = 1; v0 = -1; v1 = 1; }
    var span = Math.max(u1 - u0, v1 - v0, 1e-9);
    sc = Math.min((W - 2 * M) / span, (H - 2 * M) / span);
    ox = W / 2 - sc * (u0 + u1) / 2; oy = H / 2 + sc * (v0 + v1) / 2;
  }
  function px(p) { return [ox + sc * p[0], oy - sc * p[1]]; }
  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    (parent || arm).appendChild(e);
    return e;
  }
  var desired, base, layers;
  function build() {
    while (arm.firstChild) arm.removeChild(arm.firstChild);
    fit();
    var pts = [];
    for (var i = 0; i + 2 < A.desired.length; i += 3) {
      var q = px(project(A.desired[i], A.desired[i + 1], A.desired[i + 2]));
      if (isFinite(q[0]) && isFinite(q[1])) pts.push(q[0].toFixed(1) + ',' + q[1].toFixed(1));
    }
    desired = el('polyline', { points: pts.join(' '), fill: 'none', stroke: '#999', 'stroke-dasharray': '5 4', 'stroke-width': 1.2, id: 'desired' });
    var b = px(project(0, 0, 0));
    base = el('rect', { x: b[0] - 9, y: b[1] - 3, width: 18, height: 6, fill: '#555' });
    var span = (W - 2 * M) / sc, bar = Math.pow(10, Math.floor(Math.log10(span / 4)));
    if (span / 4 / bar >= 5) bar *= 5; else if (span / 4 / bar >= 2) bar *= 2;
    el('line', { x1: 14, y1: H - 12, x2: 14 + bar * sc, y2: H - 12, stroke: '#333', 'stroke-width': 2, id: 'scalebar' });
    el('text', { x: 14, y: H - 18, 'font-size': 11, fill: '#333' }).textContent = (+bar.toPrecision(3)) + ' m';
    layers = A.runs.map(function (r, ri) {
      var color = A.colors[ri];
      var g = el('g', { 'class': 'arm-run', 'data-label': r.label });
      var trace = el('polyline', { fill: 'none', stroke: color, 'stroke-width': 1.4, 'stroke-opacity': 0.7, 'class': 'trace' }, g);
      var links = [], joints = [];
      for (var k = 0; k < np; k++) {
        if (A.parents[k] !== null) links.push([k, el('line', { stroke: color, 'stroke-width': 5, 'stroke-linecap': 'round', 'class': 'link', 'stroke-opacity': 0.85 }, g)]);
      }
      for (var k2 = 0; k2 < np; k2++) joints.push(el('circle', { r: k2 === np - 1 ? 3.5 : 5, fill: '#fff', stroke: color, 'stroke-width': 2, 'class': 'joint' }, g));
      return { r: r, trace: trace, links: links, joints: joints, tips: [] };
    });
    layers.forEach(function (L) {
      for (var f = 0; f < nf; f++) {
        var P = L.r.points[f], k = np - 1;
        var q = px(project(P[3 * k], P[3 * k + 1], P[3 * k + 2]));
        L.tips.push(q[0].toFixed(1) + ',' + q[1].toFixed(1));
      }
    });
    if (A.runs.length > 1) {
      A.runs.forEach(function (r, ri) {
        el('text', { x: 8, y: 16 + 14 * ri, fill: A.colors[ri], 'font-size': 12 }).textContent = r.label;
      });
    }
    draw(R.frame);
  }
  function draw(f) {
    f = Math.max(0, Math.min(nf - 1, f | 0));
    R.frame = f;
    layers.forEach(function (L) {
      var P = L.r.points[f], q = [];
      for (var k = 0; k < np; k++) q.push(px(project(P[3 * k], P[3 * k + 1], P[3 * k + 2])));
      L.links.forEach(function (lk) {
        var a = q[A.parents[lk[0]]], b = q[lk[0]];
        lk[1].setAttribute('x1', a[0].toFixed(1)); lk[1].setAttribute('y1', a[1].toFixed(1));
        lk[1].setAttribute('x2', b[0].toFixed(1)); lk[1].setAttribute('y2', b[1].toFixed(1));
      });
      L.joints.forEach(function (c, k) { c.setAttribute('cx', q[k][0].toFixed(1)); c.setAttribute('cy', q[k][1].toFixed(1)); });
      L.trace.setAttribute('points', L.tips.slice(0, f + 1).join(' '));
    });
    slider.value = String(f);
    timeEl.textContent = 't = ' + (T[f] || 0).toFixed(3) + ' s';
  }
  R.setFrame = draw;
  var simT = 0, last = null;
  function tick(now) {
    if (!R.playing) { last = null; return; }
    if (last !== null) simT += (now - last) / 1000 * parseFloat(speed.value);
    last = now;
    if (simT > T[nf - 1]) simT = 0;
    var f = R.frame;
    while (f + 1 < nf && T[f + 1] <= simT) f++;
    if (T[f] > simT) { f = 0; while (f + 1 < nf && T[f + 1] <= simT) f++; }
    draw(f);
    requestAnimationFrame(tick);
  }
  function setPlaying(on) {
    R.playing = on;
    play.textContent = on ? 'Pause' : 'Play';
    if (on) { simT = T[R.frame] || 0; if (R.frame >= nf - 1) { simT = 0; } requestAnimationFrame(tick); }
  }
  R.play = function () { setPlaying(true); };
  R.pause = function () { setPlaying(false); };
  play.addEventListener('click', function () { setPlaying(!R.playing); });
  slider.addEventListener('input', function () { draw(parseInt(slider.value, 10)); simT = T[R.frame] || 0; });
  if (view) view.addEventListener('change', build);
  build();
})();
