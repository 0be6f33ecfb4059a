//! The shared `main` of the `master` and `slave` executables (included by both): parse the
//! options, install SIGINT/SIGTERM handlers, run the node, map errors to exit codes.

use std::process::ExitCode;

use clap::Parser;
use teleop_node::cli::NodeArgs;
use teleop_node::node::NodeError;
use teleop_node::Role;

pub fn node_main(role: Role) -> ExitCode {
    let args = NodeArgs::parse();
    teleop_node::cli::init_logging();
    let name = role.as_str();
    let opts = match args.into_options(role) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = match teleop_node::cli::stop_on_signals() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: error: cannot install a signal handler: {e}");
            return ExitCode::from(1);
        }
    };
    let out = opts.out_dir.clone();
    match teleop_node::run(opts, stop) {
        Ok(summary) => {
            let lat = &summary["tick_lateness_us"];
            println!(
                "{name}: {} ticks, lateness p50 {} us p99 {} us max {} us, overruns {}, packets sent {} received {} lost {} rejected {}; {}",
                summary["ticks"],
                lat["p50"],
                lat["p99"],
                lat["max"],
                summary["overruns"],
                summary["packets"]["sent"],
                summary["packets"]["received"],
                summary["packets"]["lost"],
                summary["packets"]["rejected"],
                out.join("summary.json").display()
            );
            ExitCode::SUCCESS
        }
        Err(e @ (NodeError::Bind { .. } | NodeError::Rt(_) | NodeError::OutDir { .. })) => {
            eprintln!("{name}: error: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("{name}: error: {e}");
            ExitCode::from(1)
        }
    }
}
