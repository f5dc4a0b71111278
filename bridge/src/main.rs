//! `sensor-bridge`: thin binary over the `bridge` library.

use clap::Parser;

fn main() {
    let cli = bridge::cli::Cli::parse();
    if let Err(e) = bridge::cli::run(cli) {
        eprintln!("sensor-bridge: {e}");
        std::process::exit(e.exit_code());
    }
}
