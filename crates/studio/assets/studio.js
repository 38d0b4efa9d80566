(function () {
  'use strict';
  var INIT = JSON.parse(document.getElementById('init').textContent);
  var TOKEN = new URLSearchParams(location.search).get('token') || '';
  var CLIENT = 'p' + Math.random().toString(36).slice(2, 12) + Date.now().toString(36);
  var N = INIT.dof;
  // The report's line colours (armctl_report::plots::series_color), one per joint, from the server.
  var seriesColor = function (i) { return INIT.colors[i % INIT.colors.length]; };
  var API = {
    ready: false, runs: 0, certs: 0, latencies: [], timings: [], errors: [], lastRun: null, lastCert: null,
    pins: [], seq: 0
  };
  window.studio = API;
  window.addEventListener('error', function (e) { API.errors.push(String(e.message || e)); });

  // ---------------------------------------------------------------- state, history, URL
  function clone(x) { return JSON.parse(JSON.stringify(x)); }
  function fromHash() {
    var m = /[#&]s=([^&]*)/.exec(location.hash);
    if (!m) return null;
    try {
      var b = atob(m[1].replace(/-/g, '+').replace(/_/g, '/'));
      return JSON.parse(decodeURIComponent(escape(b)));
    } catch (e) { return null; }
  }
  function toHash(s) {
    var b = btoa(unescape(encodeURIComponent(JSON.stringify(s))));
    return '#s=' + b.replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
  }
  var S = fromHash() || clone(INIT.scenario);
  var undoStack = [], redoStack = [], committed = JSON.stringify(S);
  function commit() {
    var now = JSON.stringify(S);
    if (now === committed) return;
    undoStack.push(committed);
    if (undoStack.length > 200) undoStack.shift();
    redoStack = [];
    committed = now;
    history.replaceState(null, '', location.pathname + location.search + toHash(S));
    updateButtons();
  }
  function restore(text) {
    S = JSON.parse(text);
    committed = text;
    history.replaceState(null, '', location.pathname + location.search + toHash(S));
    buildControls();
    updateButtons();
    schedule(null);
  }
  function undo() { if (!undoStack.length) return; redoStack.push(committed); restore(undoStack.pop()); }
  function redo() { if (!redoStack.length) return; undoStack.push(committed); restore(redoStack.pop()); }
  API.state = function () { return clone(S); };
  API.undo = undo; API.redo = redo;

  function get(path) {
    var o = S;
    for (var i = 0; i < path.length; i++) { if (o === undefined || o === null) return undefined; o = o[path[i]]; }
    return o;
  }
  // Sets (value undefined: deletes) and removes tables left empty on the way up.
  function put(path, value) {
    var o = S, stack = [];
    for (var i = 0; i < path.length - 1; i++) {
      if (o[path[i]] === undefined || o[path[i]] === null || typeof o[path[i]] !== 'object') {
        if (value === undefined) return;
        o[path[i]] = typeof path[i + 1] === 'number' ? [] : {};
      }
      stack.push([o, path[i]]);
      o = o[path[i]];
    }
    var last = path[path.length - 1];
    if (value === undefined) {
      if (Array.isArray(o)) o[last] = null; else delete o[last];
      for (var k = stack.length - 1; k >= 0; k--) {
        var parent = stack[k][0], key = stack[k][1], child = parent[key];
        if (!Array.isArray(child) && typeof child === 'object' && Object.keys(child).length === 0 && k > 0) delete parent[key];
        else break;
      }
    } else o[last] = value;
  }

  // ---------------------------------------------------------------- server
  function post(route, body, signal) {
    return fetch(route, {
      method: 'POST', signal: signal,
      headers: { 'Content-Type': 'application/json', 'X-Armctl-Token': TOKEN },
      body: JSON.stringify(body)
    }).then(function (r) { return r.json(); });
  }
  var inflight = null, certInflight = null, certTimer = null, progressTimer = null, started = 0;
  var statusEl = document.getElementById('status');
  function status(text, bad) { statusEl.textContent = text; statusEl.className = bad ? 'error' : ''; }

  // A change: run now (the previous request is cancelled), certify once the runs settle.
  function schedule(t0) {
    var seq = ++API.seq;
    if (inflight) inflight.abort();
    var ctl = new AbortController();
    inflight = ctl;
    started = performance.now();
    clearTimeout(progressTimer);
    progressTimer = setTimeout(pollProgress, 300);
    var body = { client: CLIENT, seq: seq, scenario: S };
    var sent = performance.now();
    post('api/run', body, ctl.signal).then(function (r) {
      if (r.stale || seq !== API.seq) return;
      inflight = null;
      hideProgress();
      var got = performance.now();
      showRun(r);
      var shown = performance.now();
      requestAnimationFrame(function () {
        var painted = performance.now();
        if (t0 !== null && t0 !== undefined) {
          API.latencies.push(painted - t0);
          // Where the time went: before the request, server + transfer + JSON, drawing, waiting for the frame.
          API.timings.push({ before: sent - t0, answer: got - sent, draw: shown - got, frame: painted - shown });
        }
        API.runs++;
      });
      if (r.ok) scheduleCertify(seq);
      else showCert({ ok: false, seq: seq, error: 'not certified: the run failed' });
    }).catch(function (e) {
      if (e.name === 'AbortError') return;
      hideProgress();
      status('the server did not answer: ' + e, true);
    });
  }
  function scheduleCertify(seq) {
    clearTimeout(certTimer);
    if (certInflight) certInflight.abort();
    document.getElementById('cert').classList.add('pending');
    certTimer = setTimeout(function () {
      var ctl = new AbortController();
      certInflight = ctl;
      post('api/certify', { client: CLIENT, seq: seq, scenario: S }, ctl.signal).then(function (r) {
        if (r.stale || seq !== API.seq) return;
        certInflight = null;
        showCert(r);
        API.certs++;
      }).catch(function (e) { if (e.name !== 'AbortError') showCert({ ok: false, error: String(e) }); });
    }, 150);
  }
  function pollProgress() {
    if (!inflight) return;
    fetch('api/progress?client=' + CLIENT, { headers: { 'X-Armctl-Token': TOKEN } }).then(function (r) { return r.json(); }).then(function (p) {
      if (!inflight) return;
      if (p.running) {
        document.getElementById('progress').hidden = false;
        var bar = document.getElementById('progress-bar');
        bar.value = p.t_end > 0 ? Math.min(1, p.t / p.t_end) : 0;
        status('running... t = ' + p.t.toFixed(3) + ' of ' + p.t_end + ' s (' + ((performance.now() - started) / 1000).toFixed(1) + ' s)');
      }
      progressTimer = setTimeout(pollProgress, 250);
    }).catch(function () {});
  }
  function hideProgress() { clearTimeout(progressTimer); document.getElementById('progress').hidden = true; }
  document.getElementById('stop').addEventListener('click', function () { post('api/stop', { client: CLIENT }); });

  // ---------------------------------------------------------------- controls
  var controls = document.getElementById('controls');
  var rows = [];
  function fmt(v) {
    if (v === null || v === undefined || v === '') return '';
    var a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e6)) return v.toExponential(4);
    return String(+v.toPrecision(8));
  }
  function el(tag, attrs, parent, text) {
    var e = document.createElement(tag);
    for (var k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function fieldset(title) { var f = el('fieldset', {}, controls); el('legend', {}, f, title); return f; }
  function row(parent, label, key, plain) {
    var r = el('div', { 'class': plain ? 'row plain' : 'row', 'data-key': key }, parent);
    el('label', { title: key }, r, label);
    var msg = el('div', { 'class': 'msg', hidden: '' }, parent);
    rows.push({ el: r, key: key, msg: msg });
    return r;
  }
  function parseNum(text) {
    text = String(text).trim();
    if (text === '') return undefined;
    if (/^(inf|infinity)$/i.test(text)) return Infinity;
    var v = Number(text);
    return isFinite(v) ? v : NaN;
  }
  // A number field bound to `path`; `opt`: empty deletes the key.
  function numberField(parent, label, path, key, o) {
    o = o || {};
    var r = row(parent, label, key, !o.slider);
    var input;
    if (o.slider) {
      var v0 = Math.abs(get(path)) || 1;
      var lo = o.lo !== undefined ? o.lo : Math.log10(v0) - 2, hi = o.hi !== undefined ? o.hi : Math.log10(v0) + 2;
      var slider = el('input', { type: 'range', min: lo, max: hi, step: (hi - lo) / 1000, 'data-path': path.join('.') }, r);
      input = el('input', { type: 'text', inputmode: 'decimal', 'data-path': path.join('.') }, r);
      var sync = function () { var v = get(path); input.value = fmt(v); if (v > 0) slider.value = Math.log10(v); };
      slider.addEventListener('input', function (ev) {
        var v = +Math.pow(10, +slider.value).toPrecision(3);
        put(path, v); input.value = fmt(v); schedule(ev.timeStamp || performance.now());
      });
      slider.addEventListener('change', commit);
      sync();
    } else {
      input = el('input', { type: 'text', inputmode: 'decimal', 'data-path': path.join('.') }, r);
      input.value = fmt(get(path));
    }
    input.addEventListener('change', function (ev) {
      var v = parseNum(input.value);
      if (v === undefined && !o.optional) { input.value = fmt(get(path)); return; }
      if (o.integer && v !== undefined) v = Math.round(v);
      put(path, v === undefined ? undefined : (isNaN(v) ? input.value : v));
      if (o.onchange) o.onchange();
      commit();
      schedule(ev.timeStamp || performance.now());
    });
    return input;
  }
  function selectField(parent, label, key, options, value, onchange) {
    var r = row(parent, label, key, true);
    var s = el('select', { 'data-key': key }, r);
    options.forEach(function (o) { var op = el('option', { value: o[0] }, s, o[1]); if (o[0] === value) op.selected = true; });
    s.addEventListener('change', function (ev) { onchange(s.value); commit(); schedule(ev.timeStamp || performance.now()); });
    return s;
  }
  function perJoint(v, j) { return Array.isArray(v) ? v[j] : v; }
  function jointName(j) { return 'joint ' + (j + 1); }

  function gainsSection() {
    var f = fieldset('Controller and gains');
    var laws = INIT.laws.map(function (l) { return [l.name, l.name]; });
    selectField(f, 'law', 'controller.type', laws, S.controller.type, function (v) { S.controller.type = v; });
    var formula = el('div', { 'class': 'hint' }, f);
    INIT.laws.forEach(function (l) { if (l.name === S.controller.type) formula.textContent = l.formula; });
    ['kp', 'kd'].forEach(function (g) {
      var full = Array.isArray(S.controller[g][0]);
      for (var j = 0; j < N; j++) {
        var path = full ? ['controller', g, j, j] : ['controller', g, j];
        numberField(f, (g === 'kp' ? 'Kp' : 'Kd') + ' ' + (j + 1), path, 'controller.' + g, { slider: true, lo: -1, hi: g === 'kp' ? 5 : 4 });
      }
      if (full) {
        var m = el('div', { 'class': 'matrix', style: 'grid-template-columns: repeat(' + N + ', 1fr)' }, f);
        for (var a = 0; a < N; a++) for (var b = 0; b < N; b++) (function (a, b) {
          var inp = el('input', { type: 'text', value: fmt(S.controller[g][a][b]), title: g + '[' + (a + 1) + '][' + (b + 1) + ']', 'data-path': 'controller.' + g + '.' + a + '.' + b }, m);
          inp.addEventListener('change', function (ev) {
            var v = parseNum(inp.value);
            if (v === undefined || isNaN(v)) { inp.value = fmt(S.controller[g][a][b]); return; }
            S.controller[g][a][b] = v; commit(); buildControls(); schedule(ev.timeStamp);
          });
        })(a, b);
      }
    });
    var r = el('span', {}, row(f, 'matrices', 'controller', true));
    var full = Array.isArray(S.controller.kp[0]);
    var box = el('input', { type: 'checkbox', id: 'full-gains' }, r);
    box.checked = full;
    el('label', { 'for': 'full-gains' }, r, ' full Kp, Kd (else diagonal)');
    box.addEventListener('change', function (ev) {
      ['kp', 'kd'].forEach(function (g) {
        var k = S.controller[g];
        if (box.checked && !Array.isArray(k[0])) {
          S.controller[g] = k.map(function (d, a) { return k.map(function (_, b) { return a === b ? d : 0; }); });
        } else if (!box.checked && Array.isArray(k[0])) {
          S.controller[g] = k.map(function (rowv, a) { return rowv[a]; });
        }
      });
      commit(); buildControls(); schedule(ev.timeStamp);
    });
  }

  function robotSection() {
    var f = fieldset('Arm');
    if (INIT.planar2) {
      var names = [['l1', 'l1 (m)'], ['l2', 'l2 (m)'], ['lc1', 'lc1 (m)'], ['lc2', 'lc2 (m)'], ['m1', 'm1 (kg)'], ['m2', 'm2 (kg)'],
        ['i1', 'I1 (kg m^2)'], ['i2', 'I2 (kg m^2)'], ['g', 'g (m/s^2)']];
      var defaults = { l1: 0.25, l2: 0.16, lc1: 0.2, lc2: 0.14, m1: 9.5, m2: 5.0, i1: 4.3e-3, i2: 6.1e-3, g: 9.8 };
      names.forEach(function (n) {
        if (get(['robot', n[0]]) === undefined) S.robot[n[0]] = defaults[n[0]];
        numberField(f, n[1], ['robot', n[0]], 'robot.' + n[0]);
      });
    } else {
      el('div', { 'class': 'hint' }, f, INIT.robot + ' from ' + (S.robot.urdf || S.robot.dh) + ' (fixed for this session)');
    }
  }

  var REF_DEFAULTS = {
    'circle': function () { return { type: 'circle', center: [0.2, 0.2], radius: 0.075, frequency_hz: 2.0, phase: 0, branch: 'elbow-down' }; },
    'set-point': function () { return { type: 'set-point', q: zeros().map(function () { return 0.5; }) }; },
    'sinusoid': function () { return { type: 'sinusoid', offset: zeros(), amplitude: zeros().map(function () { return 0.3; }), frequency_hz: zeros().map(function () { return 0.5; }) }; },
    'quintic': function () { return { type: 'quintic', goal: zeros().map(function () { return 0.5; }), duration: 1.0 }; }
  };
  var initialRef = clone(INIT.scenario.reference);
  function zeros() { var z = []; for (var j = 0; j < N; j++) z.push(0); return z; }
  function referenceSection() {
    var f = fieldset('Reference');
    var types = INIT.planar2 ? ['circle', 'set-point', 'sinusoid', 'quintic'] : ['set-point', 'sinusoid', 'quintic'];
    if (types.indexOf(initialRef.type) < 0) types.unshift(initialRef.type);
    selectField(f, 'type', 'reference.type', types.map(function (t) { return [t, t]; }), S.reference.type, function (t) {
      S.reference = t === initialRef.type ? clone(initialRef) : REF_DEFAULTS[t]();
      buildControls();
    });
    var r = S.reference, t = r.type;
    if (t === 'circle' || t === 'cartesian-circle') {
      var axes = t === 'circle' ? ['y', 'z'] : ['x', 'y', 'z'];
      axes.forEach(function (a, i) { numberField(f, 'centre ' + a + ' (m)', ['reference', 'center', i], 'reference.center'); });
      numberField(f, 'radius (m)', ['reference', 'radius'], 'reference.radius');
      numberField(f, 'frequency (Hz)', ['reference', 'frequency_hz'], 'reference.frequency_hz');
      numberField(f, 'phase (rad)', ['reference', 'phase'], 'reference.phase', { optional: true });
      if (t === 'circle') {
        selectField(f, 'branch', 'reference.branch', [['elbow-down', 'elbow-down'], ['elbow-up', 'elbow-up']], r.branch || 'elbow-down',
          function (v) { S.reference.branch = v; });
      } else {
        alsoCircles(f, r);
      }
    } else if (t === 'set-point') {
      for (var j = 0; j < N; j++) numberField(f, 'q_d ' + (j + 1), ['reference', 'q', j], 'reference.q');
    } else if (t === 'sinusoid') {
      for (var k = 0; k < N; k++) {
        numberField(f, 'offset ' + (k + 1), ['reference', 'offset', k], 'reference.offset');
        numberField(f, 'amplitude ' + (k + 1), ['reference', 'amplitude', k], 'reference.amplitude');
        numberField(f, 'freq ' + (k + 1) + ' (Hz)', ['reference', 'frequency_hz', k], 'reference.frequency_hz');
      }
    } else if (t === 'quintic') {
      for (var i = 0; i < N; i++) numberField(f, 'goal ' + (i + 1), ['reference', 'goal', i], 'reference.goal');
      numberField(f, 'start time (s)', ['reference', 't_start'], 'reference.t_start', { optional: true });
      numberField(f, 'duration (s)', ['reference', 'duration'], 'reference.duration');
    }
  }

  // The frames of `[[reference.also]]` (the other hand of a dual-arm robot): each with its own circle, edited like
  // the first one; the frame names stay as the scenario gives them.
  function alsoCircles(f, r) {
    var more = (r.also || []).length;
    el('div', { 'class': 'hint' }, f, (more ? '1: ' : '') + 'frame ' + (r.frame || S.robot.tip || 'the default tip') +
      (more ? ' (the rows above); ' + more + ' more on circles of their own ([[reference.also]]):' : ''));
    (r.also || []).forEach(function (c, i) {
      var key = 'reference.also[' + i + ']', at = ['reference', 'also', i];
      // The frame heads its rows (a frame name is too long for a label); the labels' titles give the keys.
      el('div', { 'class': 'hint', 'data-key': key + '.frame' }, f, (i + 2) + ': frame ' + c.frame);
      ['x', 'y', 'z'].forEach(function (a, k) {
        numberField(f, 'centre ' + a + ' (m)', at.concat(['center', k]), key + '.center');
      });
      numberField(f, 'radius (m)', at.concat(['radius']), key + '.radius');
      numberField(f, 'frequency (Hz)', at.concat(['frequency_hz']), key + '.frequency_hz');
      numberField(f, 'phase (rad)', at.concat(['phase']), key + '.phase', { optional: true });
    });
  }

  function initialSection() {
    var f = fieldset('Initial state');
    var r = row(f, 'on reference', 'initial.on_reference', true);
    var box = el('input', { type: 'checkbox', id: 'on-ref' }, r);
    box.checked = !!(S.initial && S.initial.on_reference);
    box.addEventListener('change', function (ev) {
      if (!S.initial) S.initial = {};
      if (box.checked) { S.initial = { on_reference: true }; } else { S.initial = { q: zeros(), v: zeros() }; }
      commit(); buildControls(); schedule(ev.timeStamp);
    });
    if (box.checked) return;
    if (!S.initial) S.initial = {};
    if (!S.initial.q) S.initial.q = zeros();
    if (!S.initial.v) S.initial.v = zeros();
    for (var j = 0; j < N; j++) numberField(f, 'q0 ' + (j + 1) + ' (' + INIT.units[j] + ')', ['initial', 'q', j], 'initial.q');
    for (var k = 0; k < N; k++) numberField(f, "q0' " + (k + 1), ['initial', 'v', k], 'initial.v');
  }

  function simulationSection() {
    var f = fieldset('Simulation');
    if (!S.simulation) S.simulation = {};
    numberField(f, 'horizon (s)', ['simulation', 't_end'], 'simulation.t_end');
    selectField(f, 'integrator', 'simulation.integrator', [['auto', 'auto (Dormand-Prince, Radau when stiff)'], ['dopri5', 'Dormand-Prince 5(4)'], ['radau', 'Radau IIA 5 (implicit, stiff)'], ['bdf', 'BDF/NDF (implicit, stiff)'], ['rk4', 'RK4 (fixed step)']],
      S.simulation.integrator || 'auto', function (v) { S.simulation.integrator = v; });
    numberField(f, 'control rate (Hz)', ['simulation', 'control_rate_hz'], 'simulation.control_rate_hz', { optional: true });
    el('div', { 'class': 'hint' }, f, 'control rate empty: continuous control; a rate: zero-order hold');
  }

  var NO_LIMIT = 1e12;
  function effectsSection() {
    var f = fieldset('Effects (empty = off)');
    var E = ['effects'];
    var limit = get(E.concat(['saturation', 'torque_limit']));
    for (var j = 0; j < N; j++) (function (j) {
      var r = row(f, '|tau| limit ' + (j + 1), 'effects.saturation.torque_limit', true);
      var shown = perJoint(limit, j);
      var inp = el('input', { type: 'text', value: shown >= NO_LIMIT ? '' : fmt(shown), 'data-path': 'effects.saturation.torque_limit.' + j }, r);
      inp.addEventListener('change', function (ev) {
        var v = parseNum(inp.value), cur = get(E.concat(['saturation', 'torque_limit']));
        var list = [];
        for (var k = 0; k < N; k++) list.push(perJoint(cur, k));
        list[j] = v === undefined ? null : v;
        var any = list.some(function (x) { return x !== null && x !== undefined; });
        if (!any) put(E.concat(['saturation', 'torque_limit']), undefined);
        // JSON has no infinity: a joint left empty beside limited ones gets NO_LIMIT (shown empty).
        else put(E.concat(['saturation', 'torque_limit']), list.map(function (x) { return x === null || x === undefined || x === Infinity ? NO_LIMIT : x; }));
        commit(); schedule(ev.timeStamp);
      });
    })(j);
    var all = function (label, path, key, integer) {
      numberField(f, label, E.concat(path), key, { optional: true, integer: integer });
    };
    all('torque rate limit', ['saturation', 'rate_limit'], 'effects.saturation.rate_limit');
    all('q noise std', ['sensors', 'q_noise_std'], 'effects.sensors.q_noise_std');
    all("q' noise std", ['sensors', 'v_noise_std'], 'effects.sensors.v_noise_std');
    all('counts / rev', ['sensors', 'counts_per_rev'], 'effects.sensors.counts_per_rev');
    all('delay (samples)', ['sensors', 'delay_samples'], 'effects.sensors.delay_samples', true);
    var vel = get(E.concat(['sensors', 'velocity'])) || 'measured';
    selectField(f, 'velocity', 'effects.sensors.velocity', [['measured', 'measured'], ['dirty-derivative', 'dirty derivative']], vel,
      function (v) { put(E.concat(['sensors', 'velocity']), v === 'measured' ? undefined : v); });
    all('derivative cutoff (Hz)', ['sensors', 'derivative_cutoff_hz'], 'effects.sensors.derivative_cutoff_hz');
    all('model mass error', ['model_error', 'mass'], 'effects.model_error.mass');
    all('model payload (kg)', ['model_error', 'payload_kg'], 'effects.model_error.payload_kg');
    all('viscous friction', ['friction', 'viscous'], 'effects.friction.viscous');
    all('Coulomb friction', ['friction', 'coulomb'], 'effects.friction.coulomb');
    el('div', { 'class': 'hint' }, f, 'noise, delay, rate limits and quantisation need a control rate');
  }

  function buildControls() {
    controls.textContent = '';
    rows = [];
    gainsSection();
    referenceSection();
    initialSection();
    simulationSection();
    effectsSection();
    robotSection();
    markError(lastErrorKey, lastError);
  }

  // ---------------------------------------------------------------- errors next to controls
  var lastErrorKey = null, lastError = null;
  function markError(key, message) {
    lastErrorKey = key; lastError = message;
    rows.forEach(function (r) { r.el.classList.remove('bad'); r.msg.hidden = true; r.msg.textContent = ''; });
    if (!key) return;
    var best = null;
    rows.forEach(function (r) {
      var hit = r.key === key || key.indexOf(r.key + '.') === 0 || r.key.indexOf(key + '.') === 0;
      if (hit) { r.el.classList.add('bad'); if (!best || r.key.length > best.key.length) best = r; }
    });
    if (best) { best.msg.hidden = false; best.msg.textContent = message; }
  }

  // ---------------------------------------------------------------- charts
  function niceTicks(lo, hi, count) {
    var span = hi - lo;
    if (!(span > 0)) return [lo];
    var step = Math.pow(10, Math.floor(Math.log10(span / count)));
    var err = span / count / step;
    if (err >= 7.5) step *= 10; else if (err >= 3.5) step *= 5; else if (err >= 1.5) step *= 2;
    var out = [];
    for (var v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    return out;
  }
  function tickText(v) { var a = Math.abs(v); return a !== 0 && (a < 1e-3 || a >= 1e4) ? v.toExponential(0) : String(+v.toPrecision(4)); }
  function setupCanvas(c) {
    var dpr = window.devicePixelRatio || 1, w = +c.getAttribute('width'), h = +c.getAttribute('height');
    if (!c.dataset.w) { c.dataset.w = w; c.dataset.h = h; c.style.width = w + 'px'; c.style.height = h + 'px'; }
    w = +c.dataset.w; h = +c.dataset.h;
    if (c.width !== w * dpr) { c.width = w * dpr; c.height = h * dpr; }
    var g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    return { g: g, w: w, h: h };
  }
  // spec: {series: [{x, y, color, width, alpha, dash}], log, equal, hlines: [{y, color, label}], xlabel, ylabel}
  function chart(id, spec) {
    var c = document.getElementById(id), s = setupCanvas(c), g = s.g;
    var L = 56, R = 10, T = 8, B = 30, pw = s.w - L - R, ph = s.h - T - B;
    var x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    var ty = function (v) { return spec.log ? (v > 0 ? Math.log10(v) : NaN) : v; };
    spec.series.forEach(function (sr) {
      for (var i = 0; i < sr.y.length; i++) {
        var x = sr.x[i], y = ty(sr.y[i]);
        if (x === null || sr.y[i] === null || !isFinite(y)) continue;
        if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
      }
    });
    (spec.hlines || []).forEach(function (h) { var y = ty(h.y); if (isFinite(y)) { if (y < y0) y0 = y; if (y > y1) y1 = y; } });
    if (!isFinite(x0)) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
    if (spec.log && y0 < y1 - 12) y0 = y1 - 12;
    if (y1 - y0 < 1e-12) { y0 -= 0.5; y1 += 0.5; }
    var pad = (y1 - y0) * 0.04; y0 -= pad; y1 += pad;
    if (x1 - x0 < 1e-12) { x0 -= 0.5; x1 += 0.5; }
    if (spec.equal) {
      var sx = pw / (x1 - x0), sy = ph / (y1 - y0), k = Math.min(sx, sy);
      var cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
      x0 = cx - pw / k / 2; x1 = cx + pw / k / 2; y0 = cy - ph / k / 2; y1 = cy + ph / k / 2;
    }
    var X = function (x) { return L + (x - x0) / (x1 - x0) * pw; };
    var Y = function (y) { return T + ph - (y - y0) / (y1 - y0) * ph; };
    g.strokeStyle = '#bbb'; g.lineWidth = 1; g.strokeRect(L, T, pw, ph);
    g.fillStyle = '#444'; g.font = '11px system-ui, sans-serif'; g.textAlign = 'center';
    niceTicks(x0, x1, 6).forEach(function (v) {
      var px = X(v); g.strokeStyle = '#eee'; g.beginPath(); g.moveTo(px, T); g.lineTo(px, T + ph); g.stroke();
      g.fillText(tickText(v), px, T + ph + 13);
    });
    g.textAlign = 'right';
    var yt = spec.log ? (function () { var o = []; for (var d = Math.ceil(y0); d <= y1; d += Math.max(1, Math.ceil((y1 - y0) / 6))) o.push(d); return o; })() : niceTicks(y0, y1, 5);
    yt.forEach(function (v) {
      var py = Y(v); g.strokeStyle = '#eee'; g.beginPath(); g.moveTo(L, py); g.lineTo(L + pw, py); g.stroke();
      g.fillText(spec.log ? '1e' + v : tickText(v), L - 4, py + 4);
    });
    g.textAlign = 'center'; g.fillText(spec.xlabel || '', L + pw / 2, s.h - 4);
    g.save(); g.translate(11, T + ph / 2); g.rotate(-Math.PI / 2); g.fillText(spec.ylabel || '', 0, 0); g.restore();
    g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
    spec.series.forEach(function (sr) {
      g.strokeStyle = sr.color; g.lineWidth = sr.width || 1.3; g.globalAlpha = sr.alpha || 1; g.setLineDash(sr.dash || []);
      g.beginPath();
      var pen = false;
      for (var i = 0; i < sr.y.length; i++) {
        var y = ty(sr.y[i]);
        if (sr.x[i] === null || sr.y[i] === null || !isFinite(y)) { pen = false; continue; }
        var px = X(sr.x[i]), py = Y(y);
        if (pen) g.lineTo(px, py); else g.moveTo(px, py);
        pen = true;
      }
      g.stroke();
    });
    g.globalAlpha = 1;
    (spec.hlines || []).forEach(function (h) {
      var y = ty(h.y); if (!isFinite(y)) return;
      g.strokeStyle = h.color; g.setLineDash([6, 4]); g.lineWidth = 1.2;
      g.beginPath(); g.moveTo(L, Y(y)); g.lineTo(L + pw, Y(y)); g.stroke();
      g.setLineDash([]); g.fillStyle = h.color; g.textAlign = 'right';
      g.fillText(h.label, L + pw - 4, Y(y) - 4 < T + 10 ? Y(y) + 13 : Y(y) - 4);
    });
    g.restore(); g.setLineDash([]);
    var lx = L + 6, ly = T + 12;
    g.textAlign = 'left';
    (spec.legend || []).forEach(function (it) {
      g.fillStyle = it.color; g.fillRect(lx, ly - 7, 12, 3); g.fillStyle = '#333'; g.fillText(it.label, lx + 16, ly - 2); ly += 13;
    });
    c.dataset.drawn = String((+c.dataset.drawn || 0) + 1);
  }

  // ---------------------------------------------------------------- the arm (the report's drawing, on a canvas)
  var A = null, frame = 0, playing = false, simT = 0, lastTick = null;
  var view = document.getElementById('view'), frameSlider = document.getElementById('frame');
  function project(x, y, z) {
    if (A && A.planar) return [y, z];
    var v = view.value;
    if (v === 'xz') return [x, z];
    if (v === 'yz') return [y, z];
    if (v === 'xy') return [x, y];
    return [(x - y) * 0.8660254, z + (x + y) * 0.25];
  }
  function drawArm() {
    var c = document.getElementById('arm'), s = setupCanvas(c), g = s.g;
    if (!A || !A.t.length) return;
    var np = A.parents.length, nf = A.t.length, M = 24;
    var u0 = Infinity, u1 = -Infinity, v0 = Infinity, v1 = -Infinity;
    var add = function (p) { if (p[0] < u0) u0 = p[0]; if (p[0] > u1) u1 = p[0]; if (p[1] < v0) v0 = p[1]; if (p[1] > v1) v1 = p[1]; };
    for (var f = 0; f < nf; f += Math.max(1, Math.floor(nf / 100))) {
      var P = A.points[f];
      for (var k = 0; k < np; k++) add(project(P[3 * k], P[3 * k + 1], P[3 * k + 2]));
    }
    var D = A.desired;
    for (var i = 0; i + 2 < D.length; i += 3) if (D[i] !== null) add(project(D[i], D[i + 1], D[i + 2]));
    var span = Math.max(u1 - u0, v1 - v0, 1e-9), sc = Math.min((s.w - 2 * M) / span, (s.h - 2 * M) / span);
    var ox = s.w / 2 - sc * (u0 + u1) / 2, oy = s.h / 2 + sc * (v0 + v1) / 2;
    var px = function (p) { return [ox + sc * p[0], oy - sc * p[1]]; };
    g.strokeStyle = '#999'; g.setLineDash([5, 4]); g.lineWidth = 1.2; g.beginPath();
    for (var d = 0; d + 2 < D.length; d += 3) {
      if (D[d] === null) continue;
      var q = px(project(D[d], D[d + 1], D[d + 2]));
      if (d === 0) g.moveTo(q[0], q[1]); else g.lineTo(q[0], q[1]);
    }
    g.stroke(); g.setLineDash([]);
    var b = px(project(0, 0, 0)); g.fillStyle = '#555'; g.fillRect(b[0] - 9, b[1] - 3, 18, 6);
    var bar = Math.pow(10, Math.floor(Math.log10(span / 4)));
    if (span / 4 / bar >= 5) bar *= 5; else if (span / 4 / bar >= 2) bar *= 2;
    g.strokeStyle = '#333'; g.lineWidth = 2; g.beginPath(); g.moveTo(14, s.h - 12); g.lineTo(14 + bar * sc, s.h - 12); g.stroke();
    g.fillStyle = '#333'; g.font = '11px system-ui, sans-serif'; g.textAlign = 'left'; g.fillText((+bar.toPrecision(3)) + ' m', 14, s.h - 18);
    frame = Math.max(0, Math.min(nf - 1, frame | 0));
    var color = seriesColor(0);
    g.strokeStyle = color; g.globalAlpha = 0.7; g.lineWidth = 1.4; g.beginPath();
    for (var t = 0; t <= frame; t++) {
      var Pt = A.points[t], e = px(project(Pt[3 * (np - 1)], Pt[3 * (np - 1) + 1], Pt[3 * (np - 1) + 2]));
      if (t === 0) g.moveTo(e[0], e[1]); else g.lineTo(e[0], e[1]);
    }
    g.stroke(); g.globalAlpha = 1;
    var Pf = A.points[frame], pts = [];
    for (var j = 0; j < np; j++) pts.push(px(project(Pf[3 * j], Pf[3 * j + 1], Pf[3 * j + 2])));
    g.strokeStyle = color; g.globalAlpha = 0.85; g.lineWidth = 5; g.lineCap = 'round';
    for (var l = 0; l < np; l++) {
      var par = A.parents[l];
      if (par === null) continue;
      g.beginPath(); g.moveTo(pts[par][0], pts[par][1]); g.lineTo(pts[l][0], pts[l][1]); g.stroke();
    }
    g.globalAlpha = 1; g.lineWidth = 2;
    for (var m = 0; m < np; m++) {
      g.beginPath(); g.arc(pts[m][0], pts[m][1], m === np - 1 ? 3.5 : 5, 0, 2 * Math.PI); g.fillStyle = '#fff'; g.fill(); g.stroke();
    }
    frameSlider.max = String(nf - 1); frameSlider.value = String(frame);
    document.getElementById('time').textContent = 't = ' + A.t[frame].toFixed(3) + ' s';
  }
  function tick(now) {
    if (!playing || !A) { lastTick = null; return; }
    if (lastTick !== null) simT += (now - lastTick) / 1000;
    lastTick = now;
    if (simT > A.t[A.t.length - 1]) simT = 0;
    var f = 0;
    while (f + 1 < A.t.length && A.t[f + 1] <= simT) f++;
    frame = f; drawArm();
    requestAnimationFrame(tick);
  }
  document.getElementById('play').addEventListener('click', function () {
    playing = !playing; this.textContent = playing ? 'Pause' : 'Play';
    if (playing) { simT = A ? A.t[frame] : 0; requestAnimationFrame(tick); }
  });
  frameSlider.addEventListener('input', function () { frame = +frameSlider.value; simT = A ? A.t[frame] : 0; drawArm(); });
  view.addEventListener('change', drawArm);
  view.parentNode.hidden = false;

  // ---------------------------------------------------------------- a run and a certificate on the page
  var last = null, lastCertR1 = null;
  function runSeries(r, faint) {
    var sr = r.series, out = { enorm: [], e: [], tau: [], tip: [], v: [] };
    var alpha = faint ? 0.28 : 1, width = faint ? 1 : 1.3;
    var colorOf = function (j) { return faint ? '#777' : seriesColor(j); };
    out.enorm.push({ x: sr.t, y: sr.e_norm, color: faint ? '#777' : '#222', alpha: alpha, width: width });
    for (var j = 0; j < sr.e.length; j++) {
      out.e.push({ x: sr.t, y: sr.e[j], color: colorOf(j), alpha: alpha, width: width });
      out.tau.push({ x: sr.t, y: sr.tau[j], color: colorOf(j), alpha: alpha, width: width });
    }
    var planar = r.anim && r.anim.planar, tx = [], ty = [], rx = [], ry = [];
    for (var i = 0; i + 2 < sr.tip.length; i += 3) {
      var p = project(sr.tip[i], sr.tip[i + 1], sr.tip[i + 2]), q = project(sr.tip_ref[i], sr.tip_ref[i + 1], sr.tip_ref[i + 2]);
      tx.push(p[0]); ty.push(p[1]); rx.push(q[0]); ry.push(q[1]);
    }
    if (!faint) out.tip.push({ x: rx, y: ry, color: '#999', dash: [5, 4] });
    out.tip.push({ x: tx, y: ty, color: faint ? '#777' : seriesColor(0), alpha: alpha, width: width });
    out.v.push({ x: sr.t, y: sr.lyapunov, color: faint ? '#777' : '#6a3d9a', alpha: alpha, width: width });
    out.planar = planar;
    return out;
  }
  function redraw() {
    if (!last) return;
    var cur = runSeries(last, false);
    var pins = API.pins.map(function (p) { return runSeries(p.run, true); });
    var merge = function (k) { var s = []; pins.forEach(function (p) { s = s.concat(p[k]); }); return s.concat(cur[k]); };
    var hl = lastCertR1 !== null ? [{ y: lastCertR1, color: '#1b7a33', label: 'certified r1* = ' + fmt(lastCertR1) + ' rad' }] : [];
    var unit = INIT.units.every(function (u) { return u === 'rad'; }) ? ' (rad)' : '';
    var legend = function (what) { var l = []; for (var j = 0; j < N; j++) l.push({ color: seriesColor(j), label: what + (j + 1) }); return l; };
    chart('c-enorm', { series: merge('enorm'), log: true, hlines: hl, xlabel: 't (s)', ylabel: '|e|' + unit });
    chart('c-e', { series: merge('e'), xlabel: 't (s)', ylabel: 'e_j' + unit, legend: N <= 7 ? legend('e') : [] });
    chart('c-tau', { series: merge('tau'), xlabel: 't (s)', ylabel: 'tau_j', legend: N <= 7 ? legend('tau') : [] });
    var planar = cur.planar;
    chart('c-tip', { series: merge('tip'), equal: true, xlabel: planar ? 'y (m)' : 'projected (m)', ylabel: planar ? 'z (m)' : '' });
    chart('c-v', { series: merge('v'), log: true, xlabel: 't (s)', ylabel: 'V' });
  }
  function metricsTable(r) {
    var m = r.metrics, box = document.getElementById('metrics');
    box.textContent = '';
    if (!m) return;
    var t = el('table', {}, box);
    var add = function (k, v) { var tr = el('tr', {}, t); el('td', {}, tr, k); el('td', {}, tr, v); };
    var ts = function (v) { return v === null || v === undefined ? 'never' : v.toFixed(3) + ' s'; };
    Object.keys(m.settling_time_s).forEach(function (h) { add('below ' + h + ' for good (held ' + fmt(m.settling_hold_s) + ' s)', ts(m.settling_time_s[h])); });
    add('steady band max |e|', fmt(m.steady.max_error_norm_rad) + ' rad');
    add('final |e|', fmt(m.final_error_norm_rad) + ' rad');
    add('peak |tau_j|', m.max_abs_torque_nm.map(fmt).join(', '));
    if (m.time_saturated_s && m.time_saturated_s.some(function (x) { return x > 0; })) add('time saturated', m.time_saturated_s.map(fmt).join(', ') + ' s');
    (r.health || []).forEach(function (h) { add('warning', h); });
  }
  function showRun(r) {
    API.lastRun = r;
    if (r.series) {
      last = r;
      A = r.anim;
      A.desired = r.series.tip_ref;
      if (A.t.length) frame = Math.min(frame, A.t.length - 1);
      drawArm();
      redraw();
    }
    if (!r.ok) {
      var what = r.diverged ? 'DIVERGED at t = ' + r.diverged.t.toFixed(4) + ' s: ' : (r.stopped ? (r.stopped.deadline ? 'STOPPED (time budget) at t = ' : 'STOPPED at t = ') + r.stopped.t.toFixed(3) + ' s: ' : '');
      status(what + (r.error || 'the run failed'), true);
      markError(r.key || null, r.error || '');
      if (!r.series) API.lastError = r;
      if (r.toml) API.lastToml = r.toml;
      metricsTable({});
      return;
    }
    API.lastToml = r.toml;
    markError(null, null);
    var sv = r.solver;
    status('ran in ' + r.wall_ms.toFixed(1) + ' ms: ' + sv.steps + ' steps (' + sv.rejected + ' rejected), ' + sv.samples + ' samples' + (sv.auto ? ' (' + sv.auto + ')' : '') + '; ' + r.info.controller + ', ' + r.info.control + (r.info.effects.length ? '; ' + r.info.effects.join('; ') : ''));
    metricsTable(r);
  }
  function showCert(r) {
    var box = document.getElementById('cert');
    box.classList.remove('pending');
    box.textContent = '';
    API.lastCert = r;
    if (!r.ok) { lastCertR1 = null; redraw(); el('div', {}, box, r.error || 'no certificate'); return; }
    var rep = r.report, st = r.status;
    var cls = st === 'CERTIFIED' ? 's-CERTIFIED' : st.indexOf('CERTIFIED (') === 0 ? 's-CERTIFIED-numerical' : st === 'NOT CERTIFIED' ? 's-NOT-CERTIFIED' : st === 'NOT APPLICABLE' ? 's-NOT-APPLICABLE' : 's-CONTRADICTED';
    var head = el('div', {}, box);
    el('span', { 'class': 'status ' + cls, id: 'cert-status' }, head, st);
    el('span', {}, head, rep.result + ' (' + r.wall_ms.toFixed(0) + ' ms)');
    var t = el('table', {}, box);
    var add = function (k, v) { var tr = el('tr', {}, t); el('td', {}, tr, k); el('td', {}, tr, v); };
    var c = rep.certificate;
    lastCertR1 = c ? c.r1 : null;
    if (c) {
      add('r1* (limsup |e|)', fmt(c.r1) + ' rad');
      add("r2* (limsup |e'|)", fmt(c.r2) + ' rad/s');
      add('rate', fmt(c.rate) + ' 1/s');
    }
    (rep.binding || []).forEach(function (name) {
      var c = (rep.conditions || []).filter(function (x) { return x.name === name; })[0];
      add('binding condition', name + (c ? ': ' + c.requirement + ' (margin ' + fmt(c.margin) + ' at these gains)' : ''));
    });
    (rep.conditions || []).filter(function (c) { return c.margin <= 0; }).forEach(function (c) {
      add('fails', c.name + ': ' + c.requirement + ' (margin ' + fmt(c.margin) + ')');
    });
    if (rep.min_scale !== null && rep.min_scale !== undefined) add('smallest certified gain scale', fmt(rep.min_scale));
    if (rep.set_point) add('set point', JSON.stringify(rep.set_point).slice(0, 200));
    (rep.reasons || []).forEach(function (x) { add('why', x); });
    redraw();
  }

  // ---------------------------------------------------------------- toolbar
  function updateButtons() {
    document.getElementById('undo').disabled = !undoStack.length;
    document.getElementById('redo').disabled = !redoStack.length;
    document.getElementById('unpin').disabled = !API.pins.length;
  }
  document.getElementById('undo').addEventListener('click', undo);
  document.getElementById('redo').addEventListener('click', redo);
  document.addEventListener('keydown', function (e) {
    if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === 'z' && e.target.tagName !== 'INPUT') { e.preventDefault(); if (e.shiftKey) redo(); else undo(); }
  });
  document.getElementById('pin').addEventListener('click', function () {
    if (!last || !last.series) return;
    API.pins.push({ run: last, state: JSON.stringify(S) });
    if (API.pins.length > 8) API.pins.shift();
    updateButtons(); redraw();
    status('pinned: ' + API.pins.length + ' run(s) shown faint behind the current one');
  });
  document.getElementById('unpin').addEventListener('click', function () { API.pins = []; updateButtons(); redraw(); });
  document.getElementById('link').addEventListener('click', function () {
    var url = location.href;
    var done = function () { status('link copied: ' + url.length + ' characters (it holds the whole state)'); };
    if (navigator.clipboard && navigator.clipboard.writeText) navigator.clipboard.writeText(url).then(done, function () { prompt('Copy this link', url); });
    else prompt('Copy this link', url);
  });
  document.getElementById('save').addEventListener('click', function () {
    if (!API.lastToml) { status('no scenario to save yet', true); return; }
    var a = el('a', { href: URL.createObjectURL(new Blob([API.lastToml], { type: 'application/toml' })), download: (S.name || 'scenario') + '.toml' }, document.body);
    a.click();
    setTimeout(function () { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
    status('saved ' + (S.name || 'scenario') + '.toml: `armctl run ' + (S.name || 'scenario') + '.toml` reproduces this run');
  });
  document.getElementById('export').addEventListener('click', function () {
    status('exporting...');
    post('api/export', { client: CLIENT, scenario: S }).then(function (r) {
      API.lastExport = r;
      if (r.ok) status('wrote ' + r.files.join(', ')); else status('export failed: ' + r.error, true);
    });
  });

  document.getElementById('scenario-name').textContent = S.name + ' (' + INIT.robot + ', ' + N + ' joints)';
  document.getElementById('footer').textContent = 'armctl ' + INIT.version + ' studio: every run is computed by the server on this machine; nothing leaves it.';
  buildControls();
  updateButtons();
  schedule(null);
  API.ready = true;
})();
