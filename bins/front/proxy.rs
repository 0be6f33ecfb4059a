//! The front end of the `delay-proxy` executable (and `teleop delay-proxy`): options, signal
//! handlers, the proxy run, and its result in a few lines.

use teleop_proxy::cli::ProxyArgs;
use teleop_proxy::ProxyError;

use crate::exit::Failure;

/// Run the proxy with `args`.
pub fn run(args: ProxyArgs) -> Result<(), Failure> {
    args.runtime.init_logging();
    let opts = args.into_options().map_err(Failure::usage)?;
    let stop = teleop_rt::stop_on_signals().map_err(|e| anyhow::anyhow!("cannot install a signal handler: {e}"))?;
    tracing::info!(
        listen_master = %opts.listen_master,
        listen_slave = %opts.listen_slave,
        accept_master_from = %opts.accept_master_from,
        accept_slave_from = %opts.accept_slave_from,
        m2s = %opts.delay_master_to_slave.describe(),
        s2m = %opts.delay_slave_to_master.describe(),
        "delay proxy starting"
    );
    if opts.key.is_some() {
        tracing::info!("delay proxy verifies tags: only datagrams authenticated with the link key are forwarded");
    } else {
        tracing::info!(
            "delay proxy has no key (--key-file): it forwards datagrams from the nodes' addresses unverified"
        );
    }
    let out = opts.out_dir.clone();
    let s = teleop_proxy::run(opts, stop).map_err(|e| match e {
        ProxyError::Bind { .. } | ProxyError::Rt(_) => Failure::usage(e),
        e => Failure::from(e),
    })?;
    for (d, x) in [("master_to_slave", &s.master_to_slave), ("slave_to_master", &s.slave_to_master)] {
        println!(
            "delay-proxy {d}: received {} forwarded {} dropped {} | refused: source {} tag {} header {} | mapped at arrival {} (implausible timestamp {}) | release error p50 {} us p99 {} us | applied-profile p99 {} us",
            x.received,
            x.forwarded,
            x.dropped_by_impairment,
            x.refused_source,
            x.bad_tag,
            x.unparsed_header,
            x.mapped_on_arrival,
            x.implausible_timestamp,
            x.release_error_us.p50,
            x.release_error_us.p99,
            x.applied_minus_profile_us.p99
        );
    }
    println!("delay-proxy: {}", out.join("summary.json").display());
    Ok(())
}
