//! How numbers are written, in every file the toolkit writes.
//!
//! The rule for values that are not finite numbers:
//!
//! - CSV (`samples.csv`, `packets.csv`, `results.csv`): a finite value in shortest round-trip
//!   decimal (ryu: the bytes depend only on the value), and `NaN`, `inf`, `-inf` otherwise: the
//!   spellings that Rust's `f64::from_str`, Python's `float()`, numpy and pandas read back as the
//!   same value.
//! - JSON (`summary.json`, MCAP messages, the live view): JSON has no such numbers; any
//!   non-finite value is written `null` (a reader of this toolkit takes `null` as NaN).
//!
//! [`write_csv`] is the one CSV writer of a number; [`crate::mcap::JsonMessage`] writes `null`,
//! and `serde_json` does the same for summaries.

use std::io::Write;

/// Write `x` as a CSV field: shortest round-trip decimal, or `NaN`, `inf`, `-inf`.
#[inline]
pub fn write_csv(w: &mut impl Write, x: f64, buf: &mut ryu::Buffer) -> std::io::Result<()> {
    if x.is_finite() {
        w.write_all(buf.format_finite(x).as_bytes())
    } else {
        w.write_all(non_finite(x).as_bytes())
    }
}

/// `x` as a CSV field, in a new string (for code off the real-time path).
pub fn csv(x: f64) -> String {
    if x.is_finite() {
        ryu::Buffer::new().format_finite(x).to_string()
    } else {
        non_finite(x).to_string()
    }
}

fn non_finite(x: f64) -> &'static str {
    if x.is_nan() {
        "NaN"
    } else if x > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_spelling_reads_back_as_the_same_value() {
        for x in [0.0, -0.0, 1.5, -2.25e-300, f64::MAX, f64::MIN_POSITIVE, f64::INFINITY, f64::NEG_INFINITY] {
            let s = csv(x);
            let back: f64 = s.parse().expect("Rust reads it back");
            assert_eq!(back.to_bits(), x.to_bits(), "{s}");
        }
        assert!(csv(f64::NAN).parse::<f64>().expect("NaN parses").is_nan());
        assert_eq!([csv(f64::NAN), csv(f64::INFINITY), csv(f64::NEG_INFINITY)], ["NaN", "inf", "-inf"]);
        let mut out = Vec::new();
        write_csv(&mut out, f64::NEG_INFINITY, &mut ryu::Buffer::new()).expect("writes");
        assert_eq!(out, b"-inf");
    }
}
