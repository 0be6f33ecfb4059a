//! `teleop-example`: the whole `teleop` command line with the example controller registered
//! beside the toolkit's (`--controller plain-pd` in `sim`, `check-gains`, `master`, `slave`; in
//! `compare` and sweeps by name).

fn main() -> std::process::ExitCode {
    teleop_front::teleop::main(teleop_example_controller::registry())
}
