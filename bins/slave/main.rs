//! `slave`: the slave side as a real-time process, with the toolkit's controllers. See `slave
//! --help` and the README.

fn main() -> std::process::ExitCode {
    let registry = teleop_scenario::Registry::builtin();
    teleop_front::main("slave", |args| teleop_front::node::run(teleop_node::SideName::Slave, args, &registry))
}
