//! The `jawkit` binary: see `jawkit --help` and the README.

use clap::Parser;

fn main() {
    let cli = jawkit::cli::Cli::parse();
    let code = match jawkit::cli::main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<jawkit::cli::UsageError>().is_some() {
                2
            } else {
                1
            }
        }
    };
    std::process::exit(code);
}
