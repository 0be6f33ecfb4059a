//! `teleop`: the toolkit's command line (simulation, comparisons, gain checks, sweeps, reports,
//! and the real-time processes) with the toolkit's controllers. See `teleop --help`.

fn main() -> std::process::ExitCode {
    teleop_front::teleop::main(teleop_scenario::Registry::builtin())
}
