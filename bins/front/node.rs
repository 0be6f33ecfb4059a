//! The front end of the `master` and `slave` executables: options,
//! signal handlers, the node run, and its one-line result.

use teleop_node::cli::NodeArgs;
use teleop_node::node::NodeError;
use teleop_node::SideName;
use teleop_scenario::Registry;

use crate::exit::Failure;

/// Run one side with `args`, its controllers those of `registry`.
pub fn run(role: SideName, args: NodeArgs, registry: &Registry) -> Result<(), Failure> {
    args.runtime.init_logging();
    let name = role.as_str();
    let opts = args.into_options(role, registry).map_err(Failure::usage)?;
    let stop = teleop_rt::stop_on_signals().map_err(|e| anyhow::anyhow!("cannot install a signal handler: {e}"))?;
    let out = opts.out_dir.clone();
    let summary = teleop_node::run(opts, stop).map_err(|e| match e {
        NodeError::Bind { .. }
        | NodeError::Rt(_)
        | NodeError::OutDir { .. }
        | NodeError::Scenario(_)
        | NodeError::PlantConfig { .. }
        | NodeError::PlantRefused { .. } => Failure::usage(e),
        e => Failure::from(e),
    })?;
    let t = &summary.tick;
    let lat = &t.tick_lateness_us;
    println!(
        "{name}: {} ticks, lateness p50 {} us p99 {} us max {} us, overruns {}, packets sent {} received {} lost {} rejected {}, link {}; {}",
        t.ticks,
        lat.p50,
        lat.p99,
        lat.max,
        t.overruns,
        t.packets.sent,
        t.packets.received,
        t.packets.lost,
        t.packets.rejected,
        if t.packets.authenticated { "authenticated" } else { "NOT authenticated" },
        out.join("summary.json").display()
    );
    Ok(())
}
