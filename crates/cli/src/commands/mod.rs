//! One file per subcommand, and `output` for what the commands that write a run folder share.

mod bench;
mod certify;
mod check_model;
mod compare;
mod dynamics;
mod output;
mod run;
mod studio;
mod sweep;
mod tune;

use crate::args::{BenchCommand, Cli, Command};
use anyhow::Result;
use std::process::ExitCode;

/// Runs the parsed command.
pub fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Run(a) => run::run(a),
        Command::Compare(a) => compare::compare(a),
        Command::Certify(a) => certify::certify(a),
        Command::CheckModel(a) => check_model::check_model(a),
        Command::Tune(a) => tune::tune(a),
        Command::Sweep(a) => sweep::sweep(a),
        Command::Studio(a) => studio::studio(a),
        Command::Dynamics(a) => dynamics::dynamics(a),
        Command::Inspect(a) => dynamics::inspect(a),
        Command::Bench { what } => match what {
            BenchCommand::Sim(a) => bench::sim(a),
            BenchCommand::Dynamics(a) => dynamics::bench(a),
            BenchCommand::Sweep(a) => sweep::bench(a),
        },
        Command::Scenario { name } => {
            let text = armctl_scenario::schema::builtin(&name).ok_or_else(|| {
                let names: Vec<&str> = armctl_scenario::BUILTIN.iter().map(|(n, _)| *n).collect();
                anyhow::anyhow!(
                    "no built-in scenario `{name}` (built-in: {})",
                    names.join(", ")
                )
            })?;
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
    }
}
