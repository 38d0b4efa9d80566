//! The routes of the studio server and the shapes of their answers.
//!
//! | route | body | answer |
//! | --- | --- | --- |
//! | `GET /?token=T` | | the page |
//! | `POST /api/run` | `{client, seq, scenario}` | [`run_answer`]: the run's series, metrics, health and the scenario's TOML |
//! | `POST /api/certify` | `{client, seq, scenario}` | `armctl certify --json`'s report, or why none |
//! | `GET /api/progress?client=C` | | `{running, t, t_end}` of the client's current run |
//! | `POST /api/stop` | `{client}` | stops the client's current run |
//! | `POST /api/export` | `{client, scenario}` | runs it and writes `report.html` and `scenario.toml` under the output folder |
//!
//! `scenario` is the scenario file as JSON (tables as objects); `client` names one open page (1-64 letters, digits,
//! `-`, `_`) and `seq` orders its requests: a request older than the newest seen from its page is answered
//! `{"stale": true}` without running, and a newer run stops an older one still running. Errors in the scenario come
//! back as `{"ok": false, "error": <the CLI's message>, "key": <the scenario key, when known>}`.

use crate::{StudioError, StudioOptions, MAX_BODY, MAX_CERTIFY_HORIZON_S, MAX_QUEUE};
use armctl_report::html::Kind;
use armctl_scenario::{BuildCache, RunOutput, Scenario, ScenarioError, Setup};
use armctl_sim::{SimError, Trajectory, Watch};
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Query, State as AxState};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Most points of each series sent to the page (the record grid is thinned evenly beyond).
pub const MAX_POINTS: usize = 2000;

/// Pages tracked at once (older ones are forgotten).
const MAX_CLIENTS: usize = 1024;

/// The server's shared state.
pub(crate) struct State {
    pub(crate) token: String,
    pub(crate) hosts: Vec<String>,
    pub(crate) workers: usize,
    /// The scenario the studio started from (robot files as absolute paths).
    initial: Scenario,
    /// The page, with the initial scenario inside.
    page: String,
    out_dir: PathBuf,
    run_timeout: Duration,
    permits: tokio::sync::Semaphore,
    waiting: AtomicUsize,
    clients: Mutex<HashMap<String, Client>>,
    /// Build caches (each keeps the last loop reference it built, e.g. a Cartesian path's inverse kinematics), one
    /// per simulation at a time: a change of gains does not solve the path again.
    caches: Mutex<Vec<BuildCache>>,
}

#[derive(Default)]
struct Client {
    seq: u64,
    cert_seq: u64,
    watch: Option<Arc<Watch>>,
    t_end: f64,
}

impl State {
    pub(crate) fn new(
        mut initial: Scenario,
        opts: &StudioOptions,
        token: String,
        addr: SocketAddr,
    ) -> Result<Self, StudioError> {
        // Robot files as absolute paths: the page never changes them, and a saved scenario runs from anywhere.
        let base = initial.base_dir.clone().unwrap_or_default();
        for (key, file) in [
            ("robot.urdf", &mut initial.robot.urdf),
            ("robot.dh", &mut initial.robot.dh),
        ] {
            if let Some(f) = file {
                let path = base.join(&*f);
                let abs = std::fs::canonicalize(&path).map_err(|e| ScenarioError::Invalid {
                    key: key.into(),
                    reason: format!("cannot open `{}`: {e}", path.display()),
                })?;
                *f = abs.display().to_string();
            }
        }
        initial.base_dir = None;
        let setup = initial.build()?;
        let page = crate::page::html(&initial, &setup);
        Ok(Self {
            page,
            token,
            hosts: crate::guard::allowed_hosts(addr),
            workers: opts.workers,
            initial,
            out_dir: opts.out_dir.clone(),
            run_timeout: opts.run_timeout,
            permits: tokio::sync::Semaphore::new(opts.workers),
            waiting: AtomicUsize::new(0),
            clients: Mutex::new(HashMap::new()),
            caches: Mutex::new(Vec::new()),
        })
    }

    fn take_cache(&self) -> BuildCache {
        self.caches
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop()
            .unwrap_or_default()
    }

    fn put_cache(&self, cache: BuildCache) {
        let mut caches = self.caches.lock().unwrap_or_else(|p| p.into_inner());
        if caches.len() < self.workers {
            caches.push(cache);
        }
    }

    fn clients(&self) -> std::sync::MutexGuard<'_, HashMap<String, Client>> {
        // A panic while holding the lock leaves the map usable: it holds plain data.
        self.clients.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The routes behind the guard.
pub(crate) fn router(state: Arc<State>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/run", post(run))
        .route("/api/certify", post(certify))
        .route("/api/progress", get(progress))
        .route("/api/stop", post(stop))
        .route("/api/export", post(export))
        .layer(DefaultBodyLimit::max(MAX_BODY))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            crate::guard::check,
        ))
        .with_state(state)
}

fn answer(status: StatusCode, v: &Value) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        v.to_string(),
    )
        .into_response()
}

fn bad_request(why: String) -> Response {
    answer(StatusCode::BAD_REQUEST, &json!({"ok": false, "error": why}))
}

async fn page(AxState(state): AxState<Arc<State>>) -> Response {
    (
        [
            (header::CACHE_CONTROL, "no-store"),
            (header::X_FRAME_OPTIONS, "DENY"),
            (
                header::CONTENT_SECURITY_POLICY,
                "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
                 img-src data:; connect-src 'self'; base-uri 'none'; form-action 'none'",
            ),
        ],
        Html(state.page.clone()),
    )
        .into_response()
}

/// A request body: `{client, seq, scenario}`.
struct Ask {
    client: String,
    seq: u64,
    scenario: Option<Value>,
}

fn parse_ask(body: &[u8]) -> Result<Ask, String> {
    let v: Value =
        serde_json::from_slice(body).map_err(|e| format!("the request body is not JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("the request body must be a JSON object")?;
    let client = obj
        .get("client")
        .and_then(Value::as_str)
        .ok_or("`client` (a string) is missing")?;
    if client.is_empty()
        || client.len() > 64
        || !client
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err("`client` must be 1-64 letters, digits, `-` or `_`".into());
    }
    let seq = match obj.get("seq") {
        None => 0,
        Some(s) => s.as_u64().ok_or("`seq` must be a whole number")?,
    };
    Ok(Ask {
        client: client.into(),
        seq,
        scenario: obj.get("scenario").cloned(),
    })
}

/// Removes `null` members (the page deletes a key by setting it to null; TOML has no null).
fn strip_nulls(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|_, x| !x.is_null());
            m.values_mut().for_each(strip_nulls);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_nulls),
        _ => {}
    }
}

/// A scenario error as the page shows it: the message and, when known, the key it is about.
fn scenario_error(e: &ScenarioError, toml: Option<&str>) -> Value {
    let key = match e {
        ScenarioError::Invalid { key, .. } => Some(key.clone()),
        ScenarioError::Sim(SimError::InvalidConfig { key, .. })
        | ScenarioError::Sim(SimError::CoulombChatter { key, .. }) => Some(key.clone()),
        ScenarioError::Robot(_) => Some("robot".to_string()),
        _ => None,
    };
    json!({"ok": false, "error": e.to_string(), "key": key, "toml": toml})
}

/// The scenario of a request, read the way `armctl run` reads a file: JSON -> TOML text -> [`Scenario::from_toml`].
/// The studio's own rules: the robot file stays the one it started with, and `simulation.budget_scale` is at most 1.
fn scenario_of(state: &State, v: Option<Value>) -> Result<(Scenario, String), Value> {
    let mut v = v.ok_or_else(|| json!({"ok": false, "error": "`scenario` is missing"}))?;
    strip_nulls(&mut v);
    let text = toml::Value::try_from(&v)
        .map_err(|e| e.to_string())
        .and_then(|t| {
            if t.is_table() {
                toml::to_string(&t).map_err(|e| e.to_string())
            } else {
                Err("the scenario must be an object".into())
            }
        })
        .map_err(|e| json!({"ok": false, "error": format!("scenario: {e}")}))?;
    let sc = Scenario::from_toml(&text, "scenario").map_err(|e| scenario_error(&e, Some(&text)))?;
    let studio_rule = |key: &str, reason: &str| {
        scenario_error(
            &ScenarioError::Invalid {
                key: key.into(),
                reason: reason.into(),
            },
            Some(&text),
        )
    };
    if sc.robot.urdf != state.initial.robot.urdf {
        return Err(studio_rule(
            "robot.urdf",
            "the studio runs the robot file it was started with (start `armctl studio` on another scenario to \
             change it)",
        ));
    }
    if sc.robot.dh != state.initial.robot.dh {
        return Err(studio_rule(
            "robot.dh",
            "the studio runs the DH table it was started with",
        ));
    }
    if !(sc.simulation.budget_scale <= 1.0) {
        return Err(studio_rule(
            "simulation.budget_scale",
            "the studio keeps the default budgets (at most 1); raise them with `armctl run --budget-scale`",
        ));
    }
    Ok((sc, text))
}

/// Waits for a simulation worker (or refuses when [`MAX_QUEUE`] requests already wait).
async fn worker(state: &State) -> Result<tokio::sync::SemaphorePermit<'_>, Response> {
    if state.waiting.fetch_add(1, Ordering::SeqCst) >= MAX_QUEUE {
        state.waiting.fetch_sub(1, Ordering::SeqCst);
        return Err(answer(
            StatusCode::SERVICE_UNAVAILABLE,
            &json!({"ok": false, "error": "the studio is busy: too many requests are waiting"}),
        ));
    }
    let permit = state.permits.acquire().await;
    state.waiting.fetch_sub(1, Ordering::SeqCst);
    permit.map_err(|_| {
        answer(
            StatusCode::SERVICE_UNAVAILABLE,
            &json!({"ok": false, "error": "the studio is shutting down"}),
        )
    })
}

/// Registers request `seq` of `client`: `false` when a newer one was seen. A newer run stops the older one.
fn register(state: &State, client: &str, seq: u64, cert: bool) -> bool {
    let mut clients = state.clients();
    if !clients.contains_key(client) && clients.len() >= MAX_CLIENTS {
        clients.clear();
    }
    let c = clients.entry(client.to_string()).or_default();
    let latest = if cert { &mut c.cert_seq } else { &mut c.seq };
    if seq < *latest {
        return false;
    }
    *latest = seq;
    if !cert {
        if let Some(w) = c.watch.take() {
            w.stop();
        }
    }
    true
}

fn is_latest(state: &State, client: &str, seq: u64, cert: bool) -> bool {
    state
        .clients()
        .get(client)
        .is_some_and(|c| (if cert { c.cert_seq } else { c.seq }) == seq)
}

fn stale(seq: u64) -> Response {
    answer(
        StatusCode::OK,
        &json!({"ok": false, "stale": true, "seq": seq}),
    )
}

/// Admits request `seq` of `client` to a simulation worker: refused as stale when a newer request of the page was
/// seen before it arrived or while it waited, as busy when too many wait.
async fn admit<'s>(
    state: &'s State,
    client: &str,
    seq: u64,
    cert: bool,
) -> Result<tokio::sync::SemaphorePermit<'s>, Response> {
    if !register(state, client, seq, cert) {
        return Err(stale(seq));
    }
    let permit = worker(state).await?;
    if !is_latest(state, client, seq, cert) {
        return Err(stale(seq));
    }
    Ok(permit)
}

/// The answer of a job run on the blocking pool, with the request's `seq`.
fn finish(result: Result<Value, tokio::task::JoinError>, seq: u64, what: &str) -> Response {
    match result {
        Ok(mut v) => {
            v["seq"] = json!(seq);
            answer(StatusCode::OK, &v)
        }
        Err(e) => answer(
            StatusCode::INTERNAL_SERVER_ERROR,
            &json!({"ok": false, "seq": seq, "error": format!("{what} failed inside the server: {e}")}),
        ),
    }
}

/// A page's ordered request read whole: the request (its scenario taken out), the scenario and its TOML text, or
/// the answer refusing it (a bad body, or the scenario's error with the request's `seq`).
fn read_ordered(state: &State, body: &[u8]) -> Result<(Ask, Scenario, String), Response> {
    let mut ask = parse_ask(body).map_err(bad_request)?;
    match scenario_of(state, ask.scenario.take()) {
        Ok((sc, text)) => Ok((ask, sc, text)),
        Err(mut v) => {
            v["seq"] = json!(ask.seq);
            Err(answer(StatusCode::OK, &v))
        }
    }
}

async fn run(AxState(state): AxState<Arc<State>>, body: Bytes) -> Response {
    let (ask, sc, text) = match read_ordered(&state, &body) {
        Ok(x) => x,
        Err(r) => return r,
    };
    let permit = match admit(&state, &ask.client, ask.seq, false).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let watch = Arc::new(Watch::new(Some(Instant::now() + state.run_timeout)));
    {
        let mut clients = state.clients();
        let c = clients.entry(ask.client.clone()).or_default();
        c.watch = Some(watch.clone());
        c.t_end = sc.simulation.t_end;
    }
    let w = watch.clone();
    let mut cache = state.take_cache();
    let (result, cache) = match tokio::task::spawn_blocking(move || {
        let v = run_answer(&sc, &text, Some(w), Some(&mut cache));
        (v, cache)
    })
    .await
    {
        Ok((v, c)) => (Ok(v), Some(c)),
        Err(e) => (Err(e), None),
    };
    if let Some(c) = cache {
        state.put_cache(c);
    }
    drop(permit);
    {
        let mut clients = state.clients();
        if let Some(c) = clients.get_mut(&ask.client) {
            if c.watch.as_ref().is_some_and(|x| Arc::ptr_eq(x, &watch)) {
                c.watch = None;
            }
        }
    }
    finish(result, ask.seq, "the run")
}

/// A number for drawing: single precision (7 significant digits, half the bytes of a full `f64`), non-finite
/// values and those beyond `f32` as `null`. Metrics are sent in full precision.
fn pixel(x: f64) -> Value {
    let y = x as f32;
    if y.is_finite() {
        json!(y)
    } else {
        Value::Null
    }
}

/// The recorded series the page draws (single precision), thinned to [`MAX_POINTS`]: time, errors and torques per joint, `|e|`,
/// `max_j |e_j|`, `V`, the tip and the desired tip.
fn series(traj: &Trajectory) -> Value {
    let idx = armctl_report::html::frame_indices(traj.len(), MAX_POINTS);
    let n = traj.n;
    let col =
        |f: &dyn Fn(usize) -> f64| -> Vec<Value> { idx.iter().map(|&i| pixel(f(i))).collect() };
    let per_joint = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<Value>> {
        (0..n)
            .map(|j| idx.iter().map(|&i| pixel(f(i, j))).collect())
            .collect()
    };
    let points = |p: &[[f64; 3]]| -> Vec<Value> {
        idx.iter()
            .flat_map(|&i| p[i].iter().map(|x| pixel(*x)).collect::<Vec<_>>())
            .collect()
    };
    json!({
        "t": col(&|i| traj.t[i]),
        "e": per_joint(&|i, j| traj.error(i, j)),
        "tau": per_joint(&|i, j| traj.tau_at(i)[j]),
        "e_norm": col(&|i| traj.error_norm(i)),
        "e_max": col(&|i| traj.max_abs_error(i)),
        "lyapunov": col(&|i| traj.lyapunov[i]),
        "tip": points(&traj.tip),
        "tip_ref": points(&traj.tip_ref),
    })
}

/// The arm's animation frames, in the shape of the report's (`armctl_report::html`).
fn animation(setup: &Setup, traj: &Trajectory) -> Value {
    let frames = armctl_report::run_folder::frames_of(setup, traj);
    let points: Vec<Vec<Value>> = frames
        .points
        .iter()
        .map(|f| f.iter().flat_map(|p| p.iter().map(|x| pixel(*x))).collect())
        .collect();
    let parents: Vec<Value> = frames
        .parents
        .iter()
        .map(|p| p.map_or(Value::Null, Value::from))
        .collect();
    json!({
        "planar": setup.planar2().is_some(),
        "t": frames.t.iter().map(|x| pixel(*x)).collect::<Vec<_>>(),
        "parents": parents,
        "points": points,
    })
}

/// Builds (through `cache`, when given: the loop reference is reused when only other keys changed) and runs a
/// scenario (with `watch`, when given) and gives what the page shows: `ok`, the `toml` text,
/// `series`, `anim`, and on success `metrics` (as in metrics.json), `info`, `health`, `solver`; a run that diverged
/// or was stopped keeps the samples recorded until then and says `diverged` / `stopped` with the time.
pub fn run_answer(
    sc: &Scenario,
    toml: &str,
    watch: Option<Arc<Watch>>,
    cache: Option<&mut BuildCache>,
) -> Value {
    let build_started = Instant::now();
    let built = match cache {
        Some(c) => sc.build_with(c),
        None => sc.build(),
    };
    let mut setup = match built {
        Ok(s) => s,
        Err(e) => return scenario_error(&e, Some(toml)),
    };
    if let Some(w) = watch {
        setup.set_watch(w);
    }
    // A lone run: it records on a second core where one is free (the same numbers to the bit).
    setup.set_parallel_recording(true);
    let mut traj = Trajectory::default();
    let started = Instant::now();
    let build_ms = (started - build_started).as_secs_f64() * 1e3;
    let result = setup.simulate_into(&mut traj);
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let info = setup.info();
    let mut v = json!({
        "ok": result.is_ok(),
        "toml": toml,
        "info": info,
        "dof": setup.dof(),
        "wall_ms": wall_ms,
        "build_ms": build_ms,
        "series": series(&traj),
        "anim": animation(&setup, &traj),
        "warnings": setup.model_warnings(),
    });
    match result {
        Ok(stats) => {
            let Some(metrics) = setup.metrics_of(&traj) else {
                v["ok"] = json!(false);
                v["error"] = json!("the run recorded no sample");
                return v;
            };
            let out = RunOutput {
                trajectory: traj,
                metrics,
                stats,
                info,
            };
            v["health"] = json!(armctl_report::run_folder::run_health(&setup, &out));
            v["metrics"] = json!(out.metrics);
            v["solver"] = json!({
                "steps": stats.ode.accepted,
                "rejected": stats.ode.rejected,
                "rhs_evals": stats.ode.rhs_evals,
                "samples": stats.samples,
                "auto": stats.auto.map(|a| a.describe()),
            });
        }
        Err(SimError::Diverged { t, ref reason, .. }) => {
            v["diverged"] = json!({"t": t, "reason": reason});
            v["error"] = json!(result.unwrap_err().to_string());
        }
        Err(SimError::Stopped { t, reason }) => {
            v["stopped"] =
                json!({"t": t, "deadline": reason == armctl_sim::watch::StopReason::Deadline});
            v["error"] = json!(result.unwrap_err().to_string());
        }
        Err(SimError::InvalidConfig { ref key, .. })
        | Err(SimError::CoulombChatter { ref key, .. }) => {
            v["key"] = json!(key);
            v["error"] = json!(result.unwrap_err().to_string());
        }
        Err(e) => v["error"] = json!(e.to_string()),
    }
    v["answer_ms"] = json!(build_started.elapsed().as_secs_f64() * 1e3);
    v
}

async fn certify(AxState(state): AxState<Arc<State>>, body: Bytes) -> Response {
    let (ask, sc, _) = match read_ordered(&state, &body) {
        Ok(x) => x,
        Err(r) => return r,
    };
    if sc.simulation.t_end > MAX_CERTIFY_HORIZON_S {
        return answer(
            StatusCode::OK,
            &json!({"ok": false, "seq": ask.seq, "error": format!(
                "not certified here: the horizon is over {MAX_CERTIFY_HORIZON_S} s (run `armctl certify` on the saved scenario)"
            )}),
        );
    }
    let permit = match admit(&state, &ask.client, ask.seq, true).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let result = tokio::task::spawn_blocking(move || certify_answer(&sc)).await;
    drop(permit);
    finish(result, ask.seq, "certify")
}

/// `armctl certify --json`'s report of `sc` (default options) as `report`, with `ok`.
pub fn certify_answer(sc: &Scenario) -> Value {
    let started = Instant::now();
    match armctl_analysis::certify::certify_scenario(
        sc,
        &armctl_analysis::certify::CertifyOptions::default(),
    ) {
        Ok(r) => json!({
            "ok": true,
            "status": r.status.name(),
            "wall_ms": started.elapsed().as_secs_f64() * 1e3,
            "report": r,
        }),
        Err(e) => scenario_error(&e, None),
    }
}

#[derive(serde::Deserialize)]
struct ProgressQuery {
    client: String,
}

async fn progress(AxState(state): AxState<Arc<State>>, Query(q): Query<ProgressQuery>) -> Response {
    let clients = state.clients();
    let v = match clients
        .get(&q.client)
        .and_then(|c| c.watch.as_ref().map(|w| (w, c.t_end)))
    {
        Some((w, t_end)) => json!({"running": true, "t": w.reached(), "t_end": t_end}),
        None => json!({"running": false}),
    };
    answer(StatusCode::OK, &v)
}

async fn stop(AxState(state): AxState<Arc<State>>, body: Bytes) -> Response {
    let ask = match parse_ask(&body) {
        Ok(a) => a,
        Err(e) => return bad_request(e),
    };
    let stopped = match state.clients().get_mut(&ask.client) {
        Some(c) => c.watch.take().map(|w| w.stop()).is_some(),
        None => false,
    };
    answer(StatusCode::OK, &json!({"ok": true, "stopped": stopped}))
}

async fn export(AxState(state): AxState<Arc<State>>, body: Bytes) -> Response {
    let ask = match parse_ask(&body) {
        Ok(a) => a,
        Err(e) => return bad_request(e),
    };
    let (sc, text) = match scenario_of(&state, ask.scenario) {
        Ok(x) => x,
        Err(v) => return answer(StatusCode::OK, &v),
    };
    let permit = match worker(&state).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let dir = state.out_dir.join(&sc.name);
    let deadline = Instant::now() + state.run_timeout;
    let result = tokio::task::spawn_blocking(move || export_run(&sc, &text, &dir, deadline)).await;
    drop(permit);
    match result {
        Ok(Ok(files)) => answer(
            StatusCode::OK,
            &json!({"ok": true, "files": files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>()}),
        ),
        Ok(Err(e)) => answer(StatusCode::OK, &json!({"ok": false, "error": e})),
        Err(e) => answer(
            StatusCode::INTERNAL_SERVER_ERROR,
            &json!({"ok": false, "error": format!("the export failed inside the server: {e}")}),
        ),
    }
}

/// Runs `sc` and writes `report.html` and `scenario.toml` (the text `armctl run` reproduces) into `dir`, which the
/// command's folder lock guards.
fn export_run(
    sc: &Scenario,
    toml: &str,
    dir: &std::path::Path,
    deadline: Instant,
) -> Result<Vec<PathBuf>, String> {
    let mut setup = sc.build().map_err(|e| e.to_string())?;
    setup.set_watch(Arc::new(Watch::new(Some(deadline))));
    setup.set_parallel_recording(true);
    let out = setup.run().map_err(|e| e.to_string())?;
    let _lock = armctl_report::run_folder::lock_folder(dir).map_err(|e| e.to_string())?;
    let scenario = dir.join("scenario.toml");
    armctl_report::files::write_atomic(&scenario, toml.as_bytes()).map_err(|e| e.to_string())?;
    let report = armctl_report::run_folder::write_report(
        Kind::Run,
        &[(out.info.controller.as_str(), &setup, &out)],
        None,
        dir,
    )
    .map_err(|e| e.to_string())?;
    Ok(vec![report, scenario])
}
