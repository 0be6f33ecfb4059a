//! The scenario crate's tests, one binary: shipped and bad scenario files, the delay grammar, the
//! sensor tables.

mod config_files;
mod delay_spec;
mod sensor_config;
mod urdf;
