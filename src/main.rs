//! The `volstudio` binary: parse the command line, run the subcommand, print errors with their
//! full context and exit with status 2 on failure.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = volstudio::cli::Cli::parse();
    match volstudio::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
