//! `master`: the master side as a real-time process, with the toolkit's controllers. See `master
//! --help` and the README.

fn main() -> std::process::ExitCode {
    let registry = teleop_scenario::Registry::builtin();
    teleop_front::main("master", |args| teleop_front::node::run(teleop_node::SideName::Master, args, &registry))
}
