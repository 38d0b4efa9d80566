//! The HTML report of `run`, `compare`, `certify --simulate` and `sweep`: one self-contained file with every figure
//! and the animation data, small, no network resources; `--open` starts `$BROWSER` on it. (The browser itself is
//! exercised by `scripts/browser_check.py` in `.ci/run`.)

mod common;

use common::{armctl_env as armctl, text};
use std::path::Path;
use std::process::Command;

fn temp_dir(name: &str) -> common::TempDir {
    common::temp_dir("report", name)
}

/// The largest report a 5 s run may give.
const MAX_BYTES: usize = 2_000_000;

/// Checks what every report must hold; returns the embedded data.
fn check_report(path: &Path, figures_at_least: usize) -> serde_json::Value {
    let html = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        html.len() < MAX_BYTES,
        "{} is {} bytes",
        path.display(),
        html.len()
    );
    assert!(html.starts_with("<!DOCTYPE html>"));
    for bad in ["src=\"http", "href=\"http", "<link ", "@import", "src=\"//"] {
        assert!(
            !html.contains(bad),
            "{} loads an external resource ({bad})",
            path.display()
        );
    }
    let n = html.matches("<figure ").count();
    assert!(n >= figures_at_least, "{} figures in {}", n, path.display());
    let start = html
        .find("<script id=\"data\" type=\"application/json\">")
        .unwrap();
    let rest = &html[start..];
    let body = &rest[rest.find('>').unwrap() + 1..rest.find("</script>").unwrap()];
    let data: serde_json::Value = serde_json::from_str(body).expect("embedded data is JSON");
    assert_eq!(data["figures"].as_u64().unwrap() as usize, n);
    assert!(!html.contains("NaN"), "no NaN written as a value");
    data
}

#[test]
fn run_writes_a_self_contained_report_with_the_arm_animated() {
    let dir = temp_dir("run");
    let o = armctl(&["run", "--out", "r"], &dir, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("report: r/report.html"), "{}", text(&o));
    let data = check_report(&dir.join("r/report.html"), 10);
    let html = std::fs::read_to_string(dir.join("r/report.html")).unwrap();
    for must in [
        "id=\"play\"",
        "id=\"slider\"",
        "id=\"speed\"",
        "pd-gravity-tracking",
        "0.648",
    ] {
        assert!(html.contains(must), "{must}");
    }
    let anim = &data["anim"];
    let frames = anim["t"].as_array().unwrap().len();
    assert!(frames > 100 && frames <= 400, "{frames}");
    assert_eq!(anim["parents"].as_array().unwrap().len(), 3);
    assert_eq!(anim["planar"], true);
    // Frame 0: the arm at q = 0 lies along +y: base, elbow at l1, tip at l1 + l2 (Table 5.1).
    let p0 = anim["runs"][0]["points"][0].as_array().unwrap();
    let y: Vec<f64> = p0.iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(
        (y[4] - 0.25).abs() < 1e-9 && (y[7] - 0.41).abs() < 1e-9,
        "{y:?}"
    );
}

#[test]
fn compare_certify_urdf_and_sweep_reports() {
    let dir = temp_dir("variants");
    let o = armctl(
        &[
            "compare",
            "--controllers",
            "pd,pd-gravity-tracking,computed-torque",
            "--out",
            "c",
            "-q",
        ],
        &dir,
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    let data = check_report(&dir.join("c/report.html"), 4);
    assert_eq!(data["anim"]["runs"].as_array().unwrap().len(), 3);
    let html = std::fs::read_to_string(dir.join("c/report.html")).unwrap();
    assert!(html.contains("Ranking") && html.contains("computed-torque"));

    let o = armctl(
        &["certify", "--simulate", "--out", "k", "--no-figures"],
        &dir,
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    check_report(&dir.join("k/report.html"), 10);
    let html = std::fs::read_to_string(dir.join("k/report.html")).unwrap();
    assert!(
        html.contains("Certificate") && html.contains("r1*"),
        "certificate header"
    );
    let o = armctl(&["certify", "--open"], &dir, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--simulate"), "{}", text(&o));

    let panda = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/panda-circle.toml");
    let o = armctl(
        &[
            "run",
            panda.to_str().unwrap(),
            "--out",
            "p",
            "-q",
            "--no-figures",
        ],
        &dir,
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    let data = check_report(&dir.join("p/report.html"), 10);
    assert_eq!(data["anim"]["planar"], false);
    assert_eq!(data["anim"]["parents"].as_array().unwrap().len(), 7 + 2);
    let html = std::fs::read_to_string(dir.join("p/report.html")).unwrap();
    assert!(
        html.contains("id=\"view\""),
        "3-D arms get a view-plane selector"
    );

    let sweep =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/sweeps/thesis-gains.toml");
    let o = armctl(
        &["sweep", sweep.to_str().unwrap(), "--out", "s", "-q"],
        &dir,
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    check_report(&dir.join("s/report.html"), 2);
    let html = std::fs::read_to_string(dir.join("s/report.html")).unwrap();
    assert_eq!(html.matches("<rect class=\"cell\"").count(), 2 * 100);
    assert!(
        html.contains("--only 9 --out"),
        "the worst run is re-runnable"
    );
    assert_eq!(
        html.matches("<rect class=\"worst\"").count(),
        2,
        "the worst run is outlined on both maps"
    );
}

#[test]
fn open_starts_the_browser_and_prints_the_path() {
    let dir = temp_dir("open");
    let script = dir.join("fake-browser.sh");
    std::fs::write(
        &script,
        "#!/bin/sh\necho \"$1\" > \"$(dirname \"$0\")/opened.txt\"\n",
    )
    .unwrap();
    let o = Command::new("chmod")
        .arg("+x")
        .arg(&script)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = armctl(
        &["run", "--out", "r", "--no-figures", "--open"],
        &dir,
        &[("BROWSER", script.to_str().unwrap())],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("opened it in your browser"),
        "{}",
        text(&o)
    );
    let t0 = std::time::Instant::now();
    while !dir.join("opened.txt").exists() && t0.elapsed().as_secs() < 10 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let opened = std::fs::read_to_string(dir.join("opened.txt")).unwrap();
    assert!(opened.trim().ends_with("r/report.html"), "{opened}");
    // No browser and no display: the path is printed and the run still succeeds.
    let o = Command::new(env!("CARGO_BIN_EXE_armctl"))
        .args(["run", "--out", "r2", "--no-figures", "--open"])
        .current_dir(&dir)
        .env_remove("BROWSER")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("r2/report.html") && text(&o).contains("no browser"),
        "{}",
        text(&o)
    );
}
