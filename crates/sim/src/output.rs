//! Writers: `samples.csv` (shortest round-trip decimal, so the bytes depend only on the values)
//! and `summary.json`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Write a header and row-major values as CSV.
pub fn write_csv(path: &Path, header: &[String], rows: &[f64]) -> std::io::Result<()> {
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
    writeln!(w, "{}", header.join(","))?;
    let mut buf = ryu::Buffer::new();
    for row in rows.chunks(header.len().max(1)) {
        write_csv_row(&mut w, row, &mut buf)?;
    }
    w.flush()
}

/// One CSV line of numbers: shortest round-trip decimal (ryu), `NaN` for non-finite values.
pub fn write_csv_row(w: &mut impl Write, row: &[f64], buf: &mut ryu::Buffer) -> std::io::Result<()> {
    for (i, x) in row.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        if x.is_finite() {
            w.write_all(buf.format_finite(*x).as_bytes())?;
        } else {
            w.write_all(b"NaN")?;
        }
    }
    w.write_all(b"\n")
}

/// Write a JSON value, pretty-printed, with a trailing newline.
pub fn write_json(path: &Path, value: &serde_json::Value) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    serde_json::to_writer_pretty(&mut w, value)?;
    w.write_all(b"\n")?;
    w.flush()
}
