//! The studio server over real sockets: the guard refuses what it must, bad bodies are refused, a hundred
//! concurrent requests are answered, a runaway run is stopped by its budget and a newer request stops an older one,
//! and a run on the server equals the same scenario run by the library.

use armctl_scenario::Scenario;
use armctl_studio::{Running, Studio, StudioOptions};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

const TOKEN: &str = "0123456789abcdef0123456789abcdef";

fn start(sc: Scenario, timeout_s: f64, out: &std::path::Path) -> Running {
    Studio::bind(
        sc,
        StudioOptions {
            token: Some(TOKEN.into()),
            run_timeout: Duration::from_secs_f64(timeout_s),
            out_dir: out.to_path_buf(),
            workers: 2,
            ..Default::default()
        },
    )
    .expect("the studio binds")
    .spawn()
}

/// One HTTP/1.1 exchange: `(status, body)`.
fn request(
    s: &Running,
    method: &str,
    path: &str,
    headers: &[(&str, String)],
    body: &[u8],
) -> (u16, String) {
    let mut stream = TcpStream::connect(s.addr()).expect("connect");
    stream
        .set_read_timeout(Some(Duration::from_secs(120)))
        .unwrap();
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).unwrap();
    // A server may answer (and close) before reading a refused body whole.
    let _ = stream.write_all(body);
    let mut raw = Vec::new();
    let _ = stream.read_to_end(&mut raw);
    let text = String::from_utf8_lossy(&raw).to_string();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no HTTP status in {text:?}"));
    let body = text
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

fn host(s: &Running) -> (&'static str, String) {
    ("Host", format!("127.0.0.1:{}", s.addr().port()))
}

fn auth() -> (&'static str, String) {
    ("X-Armctl-Token", TOKEN.to_string())
}

fn api(s: &Running, route: &str, body: &Value) -> Value {
    let (status, text) = request(
        s,
        "POST",
        route,
        &[host(s), auth()],
        body.to_string().as_bytes(),
    );
    assert_eq!(status, 200, "{route}: {text}");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{route}: not JSON ({e}): {text}"))
}

fn thesis_json() -> Value {
    serde_json::to_value(Scenario::thesis()).unwrap()
}

/// `route` with the thesis scenario as request `seq` of page `client`.
fn thesis_request(s: &Running, route: &str, client: &str, seq: u64) -> Value {
    api(
        s,
        route,
        &json!({"client": client, "seq": seq, "scenario": thesis_json()}),
    )
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("armctl-studio-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_guard_refuses_requests_without_the_token_the_host_or_the_origin() {
    let s = start(Scenario::thesis(), 30.0, &tmp("guard"));
    let port = s.addr().port();
    let page = format!("/?token={TOKEN}");
    assert_eq!(request(&s, "GET", &page, &[host(&s)], b"").0, 200);
    assert_eq!(request(&s, "GET", "/", &[host(&s)], b"").0, 401, "no token");
    assert_eq!(
        request(
            &s,
            "GET",
            "/?token=00000000000000000000000000000000",
            &[host(&s)],
            b""
        )
        .0,
        401
    );
    assert_eq!(
        request(
            &s,
            "GET",
            &format!("/?token={}", &TOKEN[..31]),
            &[host(&s)],
            b""
        )
        .0,
        401,
        "a prefix"
    );
    // DNS rebinding: a page of another name resolving to 127.0.0.1.
    assert_eq!(
        request(
            &s,
            "GET",
            &page,
            &[("Host", format!("evil.example:{port}"))],
            b""
        )
        .0,
        403
    );
    assert_eq!(request(&s, "GET", &page, &[], b"").0, 403, "no Host header");
    assert_eq!(
        request(
            &s,
            "GET",
            &page,
            &[("Host", format!("localhost:{port}"))],
            b""
        )
        .0,
        200
    );
    // Cross-site requests carry a foreign Origin.
    let body = json!({"client": "a", "seq": 1, "scenario": thesis_json()}).to_string();
    let foreign = ("Origin", "http://evil.example".to_string());
    assert_eq!(
        request(
            &s,
            "POST",
            "/api/run",
            &[host(&s), auth(), foreign],
            body.as_bytes()
        )
        .0,
        403
    );
    let own = ("Origin", format!("http://127.0.0.1:{port}"));
    assert_eq!(
        request(
            &s,
            "POST",
            "/api/run",
            &[host(&s), auth(), own],
            body.as_bytes()
        )
        .0,
        200
    );
    // The token is also refused on the API routes.
    assert_eq!(
        request(&s, "POST", "/api/run", &[host(&s)], body.as_bytes()).0,
        401
    );
    s.stop().unwrap();
}

#[test]
fn oversized_and_malformed_bodies_are_refused() {
    let s = start(Scenario::thesis(), 30.0, &tmp("bodies"));
    let big = vec![b' '; armctl_studio::MAX_BODY + 1];
    assert_eq!(
        request(&s, "POST", "/api/run", &[host(&s), auth()], &big).0,
        413
    );
    let (status, text) = request(&s, "POST", "/api/run", &[host(&s), auth()], b"{not json");
    assert_eq!(status, 400);
    assert!(text.contains("not JSON"), "{text}");
    for body in [
        json!([1, 2]),
        json!({"seq": 1}),
        json!({"client": "../x", "scenario": {}}),
    ] {
        let (status, text) = request(
            &s,
            "POST",
            "/api/run",
            &[host(&s), auth()],
            body.to_string().as_bytes(),
        );
        assert_eq!(status, 400, "{body}: {text}");
    }
    // A scenario that is not one is the CLI's error, naming the key.
    let v = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 1, "scenario": {"name": "x"}}),
    );
    assert_eq!(v["ok"], false);
    assert!(
        v["error"].as_str().unwrap().contains("missing field"),
        "{v}"
    );
    let mut sc = thesis_json();
    sc["simulation"]["t_end"] = json!(-1.0);
    let v = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 2, "scenario": sc}),
    );
    assert_eq!(v["key"], "simulation.t_end", "{v}");
    // The studio's own rules: the budgets stay at most the default, the robot file stays the one it started with.
    let mut sc = thesis_json();
    sc["simulation"]["budget_scale"] = json!(100.0);
    let v = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 3, "scenario": sc}),
    );
    assert_eq!(v["key"], "simulation.budget_scale", "{v}");
    let mut sc = thesis_json();
    sc["robot"]["urdf"] = json!("/etc/passwd");
    let v = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 4, "scenario": sc}),
    );
    assert_eq!(v["key"], "robot.urdf", "{v}");
    // A name that would leave the output folder does not parse.
    let mut sc = thesis_json();
    sc["name"] = json!("../../escape");
    let v = api(&s, "/api/export", &json!({"client": "a", "scenario": sc}));
    assert_eq!(v["ok"], false, "{v}");
    s.stop().unwrap();
}

#[test]
fn a_hundred_concurrent_requests_are_answered() {
    let s = std::sync::Arc::new(start(Scenario::thesis(), 30.0, &tmp("concurrent")));
    let handles: Vec<_> = (0..100)
        .map(|i| {
            let s = s.clone();
            std::thread::spawn(move || {
                let mut sc = thesis_json();
                sc["controller"]["kp"] = json!([400.0 + i as f64, 600.0]);
                sc["simulation"]["t_end"] = json!(1.0);
                let body = json!({"client": format!("c{i}"), "seq": 1, "scenario": sc});
                let (status, text) = request(
                    &s,
                    "POST",
                    "/api/run",
                    &[host(&s), auth()],
                    body.to_string().as_bytes(),
                );
                (status, text)
            })
        })
        .collect();
    let mut ok = 0;
    for h in handles {
        let (status, text) = h.join().expect("no client thread panics");
        assert_eq!(status, 200, "{text}");
        let v: Value = serde_json::from_str(&text).unwrap();
        ok += usize::from(v["ok"] == true);
    }
    assert_eq!(ok, 100, "every run (each its own page) completes");
    // Still serving.
    let v = thesis_request(&s, "/api/run", "after", 1);
    assert_eq!(v["ok"], true);
}

#[test]
fn a_runaway_run_is_stopped_by_its_budget_and_a_newer_request_stops_an_older_one() {
    let s = std::sync::Arc::new(start(Scenario::thesis(), 0.5, &tmp("runaway")));
    // 5e7 fixed steps: within the step budget, far beyond the half-second wall-clock budget.
    let mut slow = thesis_json();
    slow["simulation"]["integrator"] = json!("rk4");
    slow["simulation"]["dt"] = json!(1e-7);
    let started = Instant::now();
    let v = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 1, "scenario": slow}),
    );
    let took = started.elapsed().as_secs_f64();
    assert_eq!(v["ok"], false);
    assert_eq!(v["stopped"]["deadline"], true, "{}", v["error"]);
    let t = v["stopped"]["t"].as_f64().unwrap();
    assert!(t > 0.0 && t < 5.0, "stopped at t = {t}");
    assert!(took < 5.0, "answered after {took} s");
    assert!(
        v["series"]["t"].as_array().unwrap().len() > 1,
        "the samples until the stop are kept"
    );

    // The same page asks again before the slow run ends: the slow one stops at once, the new one runs.
    let s2 = s.clone();
    let slow2 = slow.clone();
    let first = std::thread::spawn(move || {
        api(
            &s2,
            "/api/run",
            &json!({"client": "b", "seq": 1, "scenario": slow2}),
        )
    });
    std::thread::sleep(Duration::from_millis(150));
    let newer = thesis_request(&s, "/api/run", "b", 2);
    let older = first.join().unwrap();
    assert_eq!(newer["ok"], true);
    assert!(
        older["stale"] == true || older["stopped"]["deadline"] == false,
        "the older request is stopped or skipped: {}",
        older["error"]
    );
    // An older request arriving late is not run.
    let late = thesis_request(&s, "/api/run", "b", 1);
    assert_eq!(late["stale"], true);
}

#[test]
fn a_studio_run_equals_the_library_run_and_certify_answers_as_the_cli() {
    let dir = tmp("equal");
    let s = start(Scenario::thesis(), 30.0, &dir);
    let v = thesis_request(&s, "/api/run", "a", 1);
    assert_eq!(v["ok"], true, "{v}");
    // The TOML the page saves is read back as the same scenario.
    let sc = Scenario::from_toml(v["toml"].as_str().unwrap(), "saved").unwrap();
    assert_eq!(sc, Scenario::thesis());
    let lib = Scenario::thesis().build().unwrap().run().unwrap();
    assert_eq!(v["metrics"], serde_json::to_value(&lib.metrics).unwrap());
    // Later runs reuse the built reference (a cache hit): other gains, then the thesis again, still the library's.
    let mut other = thesis_json();
    other["controller"]["kp"] = json!([1600.0, 600.0]);
    let o = api(
        &s,
        "/api/run",
        &json!({"client": "a", "seq": 2, "scenario": other}),
    );
    assert_ne!(o["metrics"], v["metrics"]);
    let again = thesis_request(&s, "/api/run", "a", 3);
    assert_eq!(
        again["metrics"],
        serde_json::to_value(&lib.metrics).unwrap()
    );
    assert_eq!(
        v["series"]["t"].as_array().unwrap().len(),
        armctl_studio::api::MAX_POINTS
    );
    let c = thesis_request(&s, "/api/certify", "a", 1);
    assert_eq!(c["status"], "CERTIFIED");
    assert_eq!(c["report"]["binding"], json!(["C2"]));
    assert!((c["report"]["certificate"]["r1"].as_f64().unwrap() - 1.5427).abs() < 1e-3);
    // Progress of a page with nothing running, and a stop with nothing to stop.
    let (status, text) = request(
        &s,
        "GET",
        "/api/progress?client=a",
        &[host(&s), auth()],
        b"",
    );
    assert_eq!((status, text.as_str()), (200, r#"{"running":false}"#));
    assert_eq!(
        api(&s, "/api/stop", &json!({"client": "a"}))["stopped"],
        false
    );
    // Export writes the report and the scenario under the output folder, nowhere else.
    let e = api(
        &s,
        "/api/export",
        &json!({"client": "a", "scenario": thesis_json()}),
    );
    assert_eq!(e["ok"], true, "{e}");
    for f in e["files"].as_array().unwrap() {
        let p = std::path::PathBuf::from(f.as_str().unwrap());
        assert!(p.starts_with(&dir) && p.exists(), "{}", p.display());
    }
    s.stop().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
