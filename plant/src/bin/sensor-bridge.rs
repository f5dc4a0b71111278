//! `sensor-bridge`: thin binary over [`plant::sensor_bridge`].

use clap::Parser;

fn main() {
    // SIGPIPE stays ignored: `decode` and `monitor` end quietly (exit 0) on a closed
    // pipe themselves.
    let cli = plant::sensor_bridge::Cli::parse();
    if let Err(e) = plant::sensor_bridge::run(cli) {
        shared::errln!("sensor-bridge: {e}");
        std::process::exit(e.exit_code());
    }
}
