//! `controller`: thin binary over [`controller::cli`].

use clap::Parser;

fn main() {
    shared::cli::default_sigpipe();
    let cli = controller::cli::Cli::parse();
    if let Err(e) = controller::cli::run(cli) {
        shared::errln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
