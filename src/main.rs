//! The `zpm` binary: parse the command line, run, map errors to exit codes
//! (2 bad input, 1 failure).

use clap::Parser;

fn main() {
    let cli = zpm::cli::Cli::parse();
    match zpm::cli::run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("zpm: error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
