//! `armctl`: simulate robot arms under classic joint-space controllers, compare controllers, benchmark.
//!
//! `main` parses the arguments ([`args`]), resolves the scenario and the command-line overrides in one place
//! ([`settings`]) and dispatches to one file per subcommand ([`commands`]).
#![warn(missing_docs)]

mod args;
mod commands;
mod settings;
mod table;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = args::Cli::parse();
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(1)
        }
    }
}
