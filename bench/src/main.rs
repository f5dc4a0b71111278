//! `bench`: thin binary over [`bench::cli`].

use clap::Parser;

/// Counts allocations per thread for `bench core` (one thread-local increment each).
#[global_allocator]
static GLOBAL: bench::core::CountingAlloc = bench::core::CountingAlloc;

fn main() {
    shared::cli::default_sigpipe();
    let cli = bench::cli::Cli::parse();
    if let Err(e) = bench::cli::run(cli) {
        shared::errln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
