//! `armctl`: simulate robot arms under classic joint-space controllers, compare controllers, benchmark.
//!
//! `main` parses the arguments ([`args`]), resolves the scenario and the command-line overrides in one place
//! ([`settings`]) and dispatches to one file per subcommand ([`commands`]).
#![warn(missing_docs)]
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

mod args;
mod commands;
mod settings;
mod table;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so a closed pipe (`armctl dynamics ... | head -1`) would make the next print panic
    // (exit 101). Restore the default action: the process ends quietly, as Unix tools do.
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = args::Cli::parse();
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", settings::name_flags(&err.to_string()));
            // Error types that show their source in their own message would repeat it as a cause: print each
            // sentence once.
            let mut said = err.to_string();
            for cause in err.chain().skip(1) {
                let text = cause.to_string();
                if !said.contains(&text) {
                    eprintln!("  caused by: {}", settings::name_flags(&text));
                    said.push_str(&text);
                }
            }
            ExitCode::from(1)
        }
    }
}
