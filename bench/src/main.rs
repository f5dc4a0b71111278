//! `bench`: thin binary over [`bench::cli`].

use clap::Parser;

fn main() {
    let cli = bench::cli::Cli::parse();
    if let Err(e) = bench::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
