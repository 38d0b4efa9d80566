//! End-to-end tests of `armctl sweep`: the shipped sweeps, sharding and merging, resuming after a kill, `--only`,
//! and the errors for bad sweep files and options.

mod common;

use common::{armctl, repo, text};
use std::path::Path;
use std::process::{Command, Stdio};

fn temp_dir(name: &str) -> common::TempDir {
    common::temp_dir("sweep", name)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A small sweep: 3 gain scales x 4 random initial states, 1 s each (12 runs).
const SMALL: &str = r#"
name = "small"
scenario = "thesis"
seed = 11
samples = 4
[set]
"simulation.t_end" = 1.0
[[grid]]
key = "controller.gain_scale"
values = [0.5, 1.0, 2.0]
[[random]]
key = "initial.q[0]"
uniform = [-0.3, 0.3]
"#;

#[test]
fn thesis_gains_sweep_writes_one_row_per_run_a_heatmap_and_rows_that_match_run() {
    let dir = temp_dir("gains");
    let file = repo("scenarios/sweeps/thesis-gains.toml");
    let o = armctl(&["sweep", &file, "--out", "g", "--threads", "2"], &dir);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("100 ok") && out.contains("worst run"), "{out}");
    // sweep.json (state `complete`) is the last file written: every other file of the folder is older.
    let modified = |p: &str| std::fs::metadata(dir.join(p)).unwrap().modified().unwrap();
    let manifest = modified("g/sweep.json");
    for entry in std::fs::read_dir(dir.join("g")).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() && !path.ends_with(".armctl.lock") {
            let m = std::fs::metadata(&path).unwrap().modified().unwrap();
            assert!(m <= manifest, "{} is newer than sweep.json", path.display());
        }
    }
    let csv = read(&dir.join("g/results.csv"));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..5],
        [
            "run_id",
            "status",
            "reason",
            "controller.kp_scale",
            "controller.kd_scale"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 100);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string());
        assert_eq!(r[1], "ok");
        assert_eq!(r.len(), header.len());
    }
    assert_eq!(rows[0][3], "0.25");
    assert_eq!(rows[99][3], "4");
    for f in [
        "heatmap_steady_error.png",
        "heatmap_steady_error.svg",
        "heatmap_settling.png",
        "sweep.json",
    ] {
        assert!(dir.join("g").join(f).exists(), "{f}");
    }
    // Every run is ok, but some never settle below 0.05 rad: the settling heatmap shows them as `never` (its own
    // colour-bar entry), not as failed (hatched), and says so in its key.
    let never = rows
        .iter()
        .filter(|r| r[header.iter().position(|h| *h == "settling_s_0.05").unwrap()] == "inf")
        .count();
    assert!(never > 0);
    let report = read(&dir.join("g/report.html"));
    assert!(report.contains("light grey (never): a run never got below the threshold"));
    assert!(report.contains(">never</text>"));
    assert!(!report.contains("hatched: a run"), "no run failed");
    // Row 0 is the thesis run with Kp, Kd scaled by 0.25: `armctl run` with those gains gives the same numbers.
    let o = armctl(
        &[
            "run",
            "--kp",
            "200,150",
            "--kd",
            "35,30",
            "--json",
            "--no-figures",
            "--out",
            "r0",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let steady: f64 = rows[0][col("steady_max_error_norm_rad")].parse().unwrap();
    assert_eq!(steady, m["steady"]["max_error_norm_rad"].as_f64().unwrap());
    let tau: f64 = rows[0][col("max_abs_torque_nm_1")].parse().unwrap();
    assert_eq!(tau, m["max_abs_torque_nm"][0].as_f64().unwrap());
    // Higher gains shrink the steady band (the theorem's trend): corner (4, 4) beats corner (0.25, 0.25).
    let e = |r: &Vec<&str>| r[col("steady_max_error_norm_rad")].parse::<f64>().unwrap();
    assert!(
        e(&rows[99]) < 0.2 * e(&rows[0]),
        "{} {}",
        e(&rows[99]),
        e(&rows[0])
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&read(&dir.join("g/sweep.json"))).unwrap();
    assert_eq!(manifest["state"], "complete");
    assert_eq!(manifest["total_runs"], 100);
    assert_eq!(manifest["summary"]["ok"], 100);
}

#[test]
fn montecarlo_sweep_has_a_thousand_rows_and_distributions() {
    let dir = temp_dir("mc");
    let file = repo("scenarios/sweeps/thesis-montecarlo.toml");
    let o = armctl(&["sweep", &file, "--out", "mc", "-q"], &dir);
    assert!(o.status.success(), "{}", text(&o));
    assert!(o.stdout.is_empty(), "-q prints nothing: {}", text(&o));
    let csv = read(&dir.join("mc/results.csv"));
    assert_eq!(csv.lines().count(), 1001);
    assert!(csv.lines().next().unwrap().starts_with("run_id,status,"));
    for f in [
        "ecdf_steady_error.png",
        "ecdf_settling.svg",
        "ecdf_max_torque.png",
    ] {
        assert!(dir.join("mc").join(f).exists(), "{f}");
    }
    // The torque limits hold and saturation is counted.
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let c1 = header
        .iter()
        .position(|h| *h == "max_abs_torque_nm_1")
        .unwrap();
    let s1 = header
        .iter()
        .position(|h| *h == "time_saturated_s_1")
        .unwrap();
    let mut saturated = 0;
    for l in csv.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[1], "ok", "{l}");
        assert!(f[c1].parse::<f64>().unwrap() <= 150.0 + 1e-9);
        if f[s1].parse::<f64>().unwrap() > 0.0 {
            saturated += 1;
        }
    }
    assert!(
        saturated > 0,
        "some runs start far enough away to saturate joint 1"
    );
}

#[test]
fn shards_merge_into_exactly_the_unsharded_table() {
    let dir = temp_dir("shards");
    std::fs::write(dir.join("small.toml"), SMALL).unwrap();
    let o = armctl(
        &["sweep", "small.toml", "--out", "all", "-q", "--no-figures"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    for k in 1..=3 {
        let shard = format!("{k}/3");
        let out = format!("s{k}");
        let o = armctl(
            &[
                "sweep",
                "small.toml",
                "--shard",
                &shard,
                "--out",
                &out,
                "-q",
            ],
            &dir,
        );
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(
            read(&dir.join(&out).join("results.csv")).lines().count(),
            1 + 4
        );
    }
    let o = armctl(
        &["sweep", "merge", "s1", "s2", "s3", "--out", "merged"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("exactly once"), "{}", text(&o));
    assert_eq!(
        read(&dir.join("merged/results.csv")),
        read(&dir.join("all/results.csv"))
    );
    assert!(dir.join("merged/ecdf_steady_error.png").exists());
    // The README's Slurm array script, run as Slurm would run its three tasks, gives the same table.
    for k in 1..=3 {
        let o = Command::new("bash")
            .arg(repo("scripts/cluster/slurm-sweep.sh"))
            .env("ARMCTL", env!("CARGO_BIN_EXE_armctl"))
            .env("SWEEP", "small.toml")
            .env("OUT", "cluster")
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    let o = armctl(
        &[
            "sweep",
            "merge",
            "cluster/shard-1",
            "cluster/shard-2",
            "cluster/shard-3",
            "--out",
            "cm",
            "-q",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        read(&dir.join("cm/results.csv")),
        read(&dir.join("all/results.csv"))
    );
    // A missing shard, a shard given twice, and a shard of another sweep are errors.
    let o = armctl(&["sweep", "merge", "s1", "s2", "--out", "m2"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("missing"), "{}", text(&o));
    let o = armctl(
        &["sweep", "merge", "s1", "s2", "s3", "s3", "--out", "m3"],
        &dir,
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("exactly once"), "{}", text(&o));
    std::fs::write(
        dir.join("other.toml"),
        SMALL.replace("seed = 11", "seed = 12"),
    )
    .unwrap();
    let o = armctl(
        &["sweep", "other.toml", "--shard", "1/3", "--out", "o1", "-q"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = armctl(&["sweep", "merge", "o1", "s2", "s3", "--out", "m4"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("another sweep"), "{}", text(&o));
    // A failed merge leaves no output folder behind.
    for out in ["m2", "m3", "m4"] {
        assert!(!dir.join(out).exists(), "the failed merge left `{out}`");
    }
}

#[test]
fn a_killed_sweep_resumes_without_losing_or_duplicating_runs() {
    let dir = temp_dir("resume");
    // 2400 runs of 1 s: long enough to be killed in the middle.
    let big = SMALL.replace("samples = 4", "samples = 800");
    std::fs::write(dir.join("big.toml"), &big).unwrap();
    let o = armctl(
        &["sweep", "big.toml", "--out", "ref", "-q", "--no-figures"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    let reference = read(&dir.join("ref/results.csv"));
    assert_eq!(reference.lines().count(), 2401);

    let mut child = Command::new(env!("CARGO_BIN_EXE_armctl"))
        .args(["sweep", "big.toml", "--out", "k", "-q", "--no-figures"])
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until some runs are journaled, then SIGKILL.
    let chunks = dir.join("k/chunks");
    let t0 = std::time::Instant::now();
    loop {
        let rows: usize = std::fs::read_dir(&chunks)
            .map(|d| {
                d.flatten()
                    .map(|e| {
                        std::fs::read_to_string(e.path())
                            .unwrap_or_default()
                            .lines()
                            .count()
                    })
                    .sum()
            })
            .unwrap_or(0);
        if rows > 50 || t0.elapsed().as_secs() > 20 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !dir.join("k/results.csv").exists(),
        "the sweep was killed before it finished"
    );
    // Also tear the last journal line, as a kill in the middle of a write would.
    let journal = std::fs::read_dir(&chunks)
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    let mut bytes = std::fs::read(&journal).unwrap();
    bytes.extend_from_slice(b"2399,ok,,1,0.1");
    std::fs::write(&journal, bytes).unwrap();
    // Without --resume the folder is refused; with it the sweep completes.
    let o = armctl(&["sweep", "big.toml", "--out", "k", "-q"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("--resume"), "{}", text(&o));
    let o = armctl(
        &[
            "sweep",
            "big.toml",
            "--out",
            "k",
            "--resume",
            "--no-figures",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&dir.join("k/results.csv")), reference);
    // A complete sweep keeps its runs in results.csv only: the journals are gone.
    for d in ["ref", "k"] {
        assert!(
            !dir.join(d).join("chunks").exists(),
            "{d}/chunks stayed behind"
        );
    }
    // Resuming a complete sweep runs nothing and changes nothing (the runs are read back from results.csv).
    let o = armctl(
        &[
            "sweep",
            "big.toml",
            "--out",
            "k",
            "--resume",
            "--no-figures",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("ran 0"), "{}", text(&o));
    assert_eq!(read(&dir.join("k/results.csv")), reference);
}

#[test]
fn only_reruns_one_run_and_reproduces_its_row() {
    let dir = temp_dir("only");
    std::fs::write(dir.join("small.toml"), SMALL).unwrap();
    let o = armctl(&["sweep", "small.toml", "--out", "s", "-q"], &dir);
    assert!(o.status.success(), "{}", text(&o));
    let o = armctl(
        &[
            "sweep",
            "small.toml",
            "--out",
            "s",
            "--only",
            "7",
            "--no-figures",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("controller.gain_scale = 1"), "{out}");
    assert!(out.contains("reproduced exactly"), "{out}");
    // The full outputs of `armctl run`: the same file list, report included.
    let listing = |d: &Path| {
        let mut names: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| !n.starts_with('.'))
            .collect();
        names.sort();
        names
    };
    let o = armctl(&["run", "--out", "single", "--no-figures", "-q"], &dir);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(listing(&dir.join("s/run-7")), listing(&dir.join("single")));
    assert!(dir.join("s/run-7/report.html").exists());
    assert!(out.contains("report: s/run-7/report.html"), "{out}");
    let o = armctl(&["sweep", "small.toml", "--out", "s", "--only", "12"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("run 12 does not exist"), "{}", text(&o));
}

#[test]
fn bad_sweep_input_is_a_clear_error() {
    let dir = temp_dir("bad");
    let cases = [
        (
            SMALL.replace("controller.gain_scale", "controller.gain_scal"),
            "controller.gain_scal",
        ),
        (
            SMALL.replace(
                "values = [0.5, 1.0, 2.0]",
                "log = { from = 0.5, to = 2.0, count = 0 }",
            ),
            "grid[0].log.count",
        ),
        (
            SMALL.replace("values = [0.5, 1.0, 2.0]", "values = []"),
            "empty",
        ),
        (
            SMALL.replace("[-0.3, 0.3]", "[0.3, -0.3]"),
            "random[0].uniform",
        ),
        (
            SMALL.replace("key = \"initial.q[0]\"", "key = \"initial.qq\""),
            "initial.qq",
        ),
        (SMALL.replace("[[grid]]", "[[axis]]"), "axis"),
    ];
    for (i, (body, needle)) in cases.iter().enumerate() {
        let name = format!("bad{i}.toml");
        std::fs::write(dir.join(&name), body).unwrap();
        let o = armctl(&["sweep", &name, "--out", "x"], &dir);
        assert!(!o.status.success(), "case {i}");
        let t = text(&o);
        assert!(t.contains(needle) && t.contains(&name), "case {i}: {t}");
        assert!(!t.contains("panicked"), "{t}");
    }
    std::fs::write(dir.join("small.toml"), SMALL).unwrap();
    for shard in ["0/3", "4/3", "x"] {
        let o = armctl(
            &["sweep", "small.toml", "--shard", shard, "--out", "x"],
            &dir,
        );
        assert!(!o.status.success());
        assert!(text(&o).contains("--shard"), "{}", text(&o));
    }
    let o = armctl(&["sweep", "missing.toml"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("missing.toml"), "{}", text(&o));
    // A folder holding another sweep is refused even with --resume.
    let o = armctl(&["sweep", "small.toml", "--out", "y", "-q"], &dir);
    assert!(o.status.success(), "{}", text(&o));
    std::fs::write(
        dir.join("other.toml"),
        SMALL.replace("seed = 11", "seed = 5"),
    )
    .unwrap();
    let o = armctl(&["sweep", "other.toml", "--out", "y", "--resume"], &dir);
    assert!(!o.status.success());
    assert!(text(&o).contains("another sweep"), "{}", text(&o));
}

#[test]
fn bench_sweep_json_has_the_documented_keys() {
    let dir = temp_dir("bench");
    std::fs::write(dir.join("small.toml"), SMALL).unwrap();
    let o = armctl(
        &["bench", "sweep", "small.toml", "--runs", "24", "--json"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "runs_per_s_1_thread",
        "runs_per_s_all_threads",
        "scaling",
        "ms_per_run_1_thread",
    ] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
}

/// A `chunks` folder that is a symbolic link would send the journals outside `--out`: refused, and nothing is
/// written where the link points.
#[cfg(unix)]
#[test]
fn a_chunks_symlink_is_refused() {
    let dir = temp_dir("chunks-link");
    std::fs::write(dir.join("small.toml"), SMALL).unwrap();
    std::fs::create_dir_all(dir.join("elsewhere")).unwrap();
    std::fs::create_dir_all(dir.join("s")).unwrap();
    std::os::unix::fs::symlink(dir.join("elsewhere"), dir.join("s/chunks")).unwrap();
    let o = armctl(&["sweep", "small.toml", "-q", "--out", "s"], &dir);
    assert!(
        !o.status.success() && text(&o).contains("symbolic link"),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read_dir(dir.join("elsewhere")).unwrap().count(), 0);
}
