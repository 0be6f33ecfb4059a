//! `delay-proxy`: forwards master <-> slave datagrams under the delay profiles, with optional
//! seeded impairments. See `delay-proxy --help` and the README.

use std::process::ExitCode;

use clap::Parser;
use teleop_proxy::cli::ProxyArgs;
use teleop_proxy::ProxyError;

fn main() -> ExitCode {
    let args = ProxyArgs::parse();
    teleop_node::cli::init_logging();
    let opts = match args.into_options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("delay-proxy: error: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = match teleop_node::cli::stop_on_signals() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("delay-proxy: error: cannot install a signal handler: {e}");
            return ExitCode::from(1);
        }
    };
    tracing::info!(
        listen_master = %opts.listen_master,
        listen_slave = %opts.listen_slave,
        m2s = %opts.delay_master_to_slave.describe(),
        s2m = %opts.delay_slave_to_master.describe(),
        "delay proxy starting"
    );
    let out = opts.out_dir.clone();
    match teleop_proxy::run(opts, stop) {
        Ok(s) => {
            for d in ["master_to_slave", "slave_to_master"] {
                let x = &s[d];
                println!(
                    "delay-proxy {d}: received {} forwarded {} dropped {} | release error p50 {} us p99 {} us | applied-profile p99 {} us",
                    x["received"],
                    x["forwarded"],
                    x["dropped_by_impairment"],
                    x["release_error_us"]["p50"],
                    x["release_error_us"]["p99"],
                    x["applied_minus_profile_us"]["p99"]
                );
            }
            println!("delay-proxy: {}", out.join("summary.json").display());
            ExitCode::SUCCESS
        }
        Err(e @ (ProxyError::Bind { .. } | ProxyError::Rt(_))) => {
            eprintln!("delay-proxy: error: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("delay-proxy: error: {e}");
            ExitCode::from(1)
        }
    }
}
