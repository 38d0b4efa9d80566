//! `armctl studio`: serves the tuning page (armctl-studio) and tells the user where it is.

use crate::args::StudioArgs;
use crate::commands::output::open_in_browser;
use crate::settings;
use anyhow::Result;
use std::process::ExitCode;
use std::time::Duration;

/// Starts the server and serves until interrupted.
pub fn studio(a: StudioArgs) -> Result<ExitCode> {
    let sc = settings::load(a.scenario.as_deref())?;
    if !(a.run_timeout > 0.0 && a.run_timeout <= 3600.0) {
        anyhow::bail!(
            "`--run-timeout`: must be more than 0 and at most 3600 s, got {}",
            a.run_timeout
        );
    }
    let mut opts = armctl_studio::StudioOptions {
        host: a.host,
        port: a.port,
        out_dir: a.out,
        run_timeout: Duration::from_secs_f64(a.run_timeout),
        ..Default::default()
    };
    if let Some(w) = a.workers {
        opts.workers = w;
    }
    let name = sc.name.clone();
    let studio = armctl_studio::Studio::bind(sc, opts).map_err(|e| match e {
        armctl_studio::StudioError::Bind { .. } => anyhow::Error::new(e).context(format!(
            "cannot start the studio on scenario `{name}` (a busy port? try `--port 0` for any free one)"
        )),
        other => anyhow::Error::new(other).context(format!("cannot start the studio on scenario `{name}`")),
    })?;
    if !studio.addr().ip().is_loopback() {
        eprintln!(
            "warning: listening on {}, reachable from other machines; anyone with the URL (its token) can run \
             simulations here",
            studio.addr()
        );
    }
    println!("armctl studio on scenario `{name}`: open {}", studio.url());
    println!("(Ctrl+C stops it; the token in the URL is required on every request)");
    if a.open && !open_in_browser(std::path::Path::new(studio.url())) {
        eprintln!("warning: could not open a browser; open the URL above by hand");
    }
    studio.serve()?;
    Ok(ExitCode::SUCCESS)
}
