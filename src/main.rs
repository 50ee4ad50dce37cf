//! The `zpm` binary: parse the command line, run, map errors to exit codes
//! (2 bad input, 1 failure).

use clap::Parser;

fn main() {
    let cli = zpm::cli::Cli::parse();
    if let Err(e) = zpm::cli::run(cli) {
        eprintln!("zpm: error: {e}");
        std::process::exit(e.exit_code());
    }
}
