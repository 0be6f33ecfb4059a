//! Writers: `samples.csv` (shortest round-trip decimal, so the bytes depend only on the values)
//! and `summary.json`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Write a header and row-major values as CSV.
pub fn write_csv(path: &Path, header: &[String], rows: &[f64]) -> std::io::Result<()> {
    let mut w = CsvWriter::create(path, header)?;
    for row in rows.chunks(header.len().max(1)) {
        w.row(row)?;
    }
    w.finish()
}

/// A CSV file written row by row through a bounded buffer (1 MiB): memory does not grow with
/// the number of rows.
pub struct CsvWriter {
    w: BufWriter<File>,
    buf: ryu::Buffer,
    rows: u64,
}

impl std::fmt::Debug for CsvWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvWriter").field("rows", &self.rows).finish_non_exhaustive()
    }
}

impl CsvWriter {
    /// Create `path` and write the header line.
    pub fn create(path: &Path, header: &[String]) -> std::io::Result<Self> {
        let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
        writeln!(w, "{}", header.join(","))?;
        Ok(CsvWriter { w, buf: ryu::Buffer::new(), rows: 0 })
    }

    /// Append one row.
    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        self.rows += 1;
        write_csv_row(&mut self.w, values, &mut self.buf)
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flush what is buffered to the file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }

    /// Flush and close.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

/// One CSV line of numbers, each as [`crate::number::write_csv`] writes it (shortest round-trip
/// decimal; `NaN`, `inf`, `-inf` for non-finite values).
pub fn write_csv_row(w: &mut impl Write, row: &[f64], buf: &mut ryu::Buffer) -> std::io::Result<()> {
    for (i, x) in row.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        crate::number::write_csv(w, *x, buf)?;
    }
    w.write_all(b"\n")
}

/// Write a value as JSON, pretty-printed, with a trailing newline.
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    serde_json::to_writer_pretty(&mut w, value)?;
    w.write_all(b"\n")?;
    w.flush()
}
