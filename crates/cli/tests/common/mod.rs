//! Helpers shared by the end-to-end tests of the `armctl` binary.
// Each test crate uses a different subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `armctl args` in `dir` (without `$BROWSER`).
pub fn armctl(args: &[&str], dir: &Path) -> Output {
    armctl_env(args, dir, &[])
}

/// Runs `armctl args` in `dir` with the extra environment `env` (and without `$BROWSER` unless given).
pub fn armctl_env(args: &[&str], dir: &Path, env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_armctl"));
    c.args(args).current_dir(dir).env_remove("BROWSER");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("armctl runs")
}

/// A fresh, empty folder in the system's temporary folder, removed when dropped (kept if the test panicked, to be
/// looked at). It dereferences to its path.
pub struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh, empty folder `armctl-<suite>-<name>-<pid>` in the system's temporary folder, removed when the returned
/// guard drops.
pub fn temp_dir(suite: &str, name: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!("armctl-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}

/// Standard output and standard error together.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Standard error.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A path in the repository (`scenarios/...`) as a string.
pub fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
        .display()
        .to_string()
}
