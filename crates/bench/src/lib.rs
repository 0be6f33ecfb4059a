//! `teleop-bench`: no code, only the criterion benchmarks in `benches/` (one controller, plant and
//! sensor tick; a whole 20 s run). Run them with `cargo bench -p teleop-bench`; BENCHMARKS.md
//! has the results. They live apart from the crates they measure so that `cargo test` never
//! builds criterion.
