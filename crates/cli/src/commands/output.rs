//! What the commands that write a run folder share beyond the folder itself (which is
//! [`armctl_report::run_folder`]): telling the user where the report is (or opening it) and the robot file's
//! warnings.

pub use armctl_report::run_folder::{run_health, write_outputs, write_report, SolverInfo};
use std::path::Path;

/// Takes the advisory lock of an output folder (see [`armctl_report::run_folder::lock_folder`]).
pub(crate) fn lock_folder(dir: &Path) -> anyhow::Result<armctl_report::run_folder::FolderLock> {
    Ok(armctl_report::run_folder::lock_folder(dir)?)
}

/// Opens `path` in the user's browser when there is one (`$BROWSER`, else `xdg-open` with a display, `open` on
/// macOS, `start` on Windows); returns whether a browser was started.
pub fn open_in_browser(path: &Path) -> bool {
    use std::process::{Command, Stdio};
    let spawn = |prog: &str, args: &[&std::ffi::OsStr]| {
        Command::new(prog)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .is_ok()
    };
    let p = path.as_os_str();
    if let Ok(b) = std::env::var("BROWSER") {
        if !b.trim().is_empty() && spawn(b.trim(), &[p]) {
            return true;
        }
    }
    if cfg!(target_os = "macos") {
        return spawn("open", &[p]);
    }
    if cfg!(windows) {
        return spawn("cmd", &["/C".as_ref(), "start".as_ref(), "".as_ref(), p]);
    }
    let display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    display && spawn("xdg-open", &[p])
}

/// Tells the user where the report is, opening it first when asked.
pub fn announce_report(path: &Path, open: bool) {
    println!("report: {}", path.display());
    if open {
        if open_in_browser(path) {
            println!("opened it in your browser");
        } else {
            println!("no browser to open it in (no display); open the file above yourself");
        }
    }
}

/// Prints the robot file's import warnings to stderr (once per command), unless `quiet`.
pub(crate) fn warn_model(setup: &armctl_scenario::Setup, quiet: bool) {
    if quiet {
        return;
    }
    for w in setup.model_warnings() {
        eprintln!("warning: robot file: {w}");
    }
}
