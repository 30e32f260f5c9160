//! The `volstudio` binary: parse the command line, run the subcommand, print errors with their
//! full context and exit with status 2 on failure.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = volstudio::cli::Cli::parse();
    // Uncompressed files are memory-mapped unless asked not to be (for diagnosis).
    if std::env::var("VOLSTUDIO_MMAP").is_ok_and(|v| v.eq_ignore_ascii_case("off")) {
        volstudio::volume::io::set_mapping(false);
    }
    match volstudio::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A closed pipe (`volstudio spectrum … | head`) is the reader's choice, not an error.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            std::process::ExitCode::SUCCESS
        }
        // Another rank of a distributed run failed; rank 0 reports it.
        Err(e)
            if matches!(
                e.downcast_ref::<volstudio::distributed::DistributedError>(),
                Some(volstudio::distributed::DistributedError::Stopped)
            ) =>
        {
            std::process::ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
