//! `master`: the master side as a real-time process. See `master --help` and the README.

#[path = "../node_main.rs"]
mod node_main;

fn main() -> std::process::ExitCode {
    node_main::node_main(teleop_node::Role::Master)
}
