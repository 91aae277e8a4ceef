//! The `jawkit` binary: see `jawkit --help` and the README.

use clap::Parser;

fn main() {
    quiet_mesa();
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

/// Mesa's Vulkan drivers print `error: XDG_RUNTIME_DIR is invalid or not set` on every device
/// probe without that variable (a shell over ssh, a container, CI), and tracking's
/// `backend: auto` probes for a GPU; pointing it at the temporary folder silences them.
fn quiet_mesa() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: called first thing in `main`, before any other thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
}
