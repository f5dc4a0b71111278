//! `plant`: thin binary over [`plant::cli`].

use clap::Parser;

fn main() {
    shared::cli::default_sigpipe();
    let cli = plant::cli::Cli::parse();
    if let Err(e) = plant::cli::run(cli) {
        shared::errln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
