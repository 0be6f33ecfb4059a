//! `delay-proxy`: forwards master <-> slave datagrams under the delay profiles, with optional
//! seeded impairments. See `delay-proxy --help` and the README.

fn main() -> std::process::ExitCode {
    teleop_front::main("delay-proxy", teleop_front::proxy::run)
}
