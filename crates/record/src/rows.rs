//! The sample writer: the tick thread hands fixed-size rows to a bounded queue (never blocking:
//! a full queue drops the row and counts it), a writer thread formats them as CSV.

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};

/// Most columns a row can hold: a 7-joint simulation has 78, a 7-joint wave node fewer.
/// [`crate::Columns`] refuses to declare more, so no value is ever dropped from a row.
pub const MAX_COLUMNS: usize = 128;

/// One row of `samples.csv`, stack-allocated.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    len: u8,
    values: [f64; MAX_COLUMNS],
}

impl Default for Row {
    fn default() -> Self {
        Row { len: 0, values: [0.0; MAX_COLUMNS] }
    }
}

impl Row {
    #[inline]
    pub fn push(&mut self, x: f64) {
        if (self.len as usize) < MAX_COLUMNS {
            self.values[self.len as usize] = x;
            self.len += 1;
        }
    }

    #[inline]
    pub fn extend(&mut self, xs: impl IntoIterator<Item = f64>) {
        for x in xs {
            self.push(x);
        }
    }

    pub fn values(&self) -> &[f64] {
        &self.values[..self.len as usize]
    }
}

/// The producing thread's end of the queue.
#[derive(Debug, Clone)]
pub struct RowSender {
    tx: Sender<Row>,
    dropped: u64,
}

impl RowSender {
    /// Queue a row without blocking; a full queue drops it (counted).
    #[inline]
    pub fn send(&mut self, row: Row) {
        match self.tx.try_send(row) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Queue a row, waiting while the queue is full (for producers that must not lose rows
    /// and may wait, such as the simulation; never call it from a real-time tick). False when
    /// the writer has stopped.
    pub fn send_blocking(&mut self, row: Row) -> bool {
        self.tx.send(row).is_ok()
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Start the writer thread on `path` with `header`; `capacity` rows may wait in the queue.
/// The thread ends when every sender is dropped, after flushing; it returns the rows written.
pub fn spawn(
    path: &Path,
    header: Vec<String>,
    capacity: usize,
) -> std::io::Result<(RowSender, JoinHandle<std::io::Result<u64>>)> {
    let file = File::create(path)?;
    let (tx, rx) = bounded::<Row>(capacity);
    let handle = std::thread::Builder::new()
        .name("sample-writer".into())
        .spawn(move || write_rows(file, header, rx, &mut NoTap))?;
    Ok((RowSender { tx, dropped: 0 }, handle))
}

/// What else the writer thread does with each row after formatting it for `samples.csv`
/// (the MCAP recording, the live view). Runs on the writer thread, never on the tick.
pub trait RowTap: Send + 'static {
    fn row(&mut self, values: &[f64]);
    /// Called when no row came for [`FLUSH_INTERVAL`].
    fn idle(&mut self) {}
}

impl<T: RowTap> RowTap for Option<T> {
    fn row(&mut self, values: &[f64]) {
        if let Some(t) = self {
            t.row(values);
        }
    }
    fn idle(&mut self) {
        if let Some(t) = self {
            t.idle();
        }
    }
}

/// A tap that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoTap;

impl RowTap for NoTap {
    fn row(&mut self, _: &[f64]) {}
}

/// The writer thread of [`spawn_tapped`]: it returns the rows written and the tap.
pub type TappedWriter<T> = JoinHandle<std::io::Result<(u64, T)>>;

/// [`spawn`] with a [`RowTap`] that sees every row written (in order, after its CSV line is
/// formatted); the thread returns the rows written and the tap. `samples.csv` is the same
/// bytes with or without a tap.
pub fn spawn_tapped<T: RowTap>(
    path: &Path,
    header: Vec<String>,
    capacity: usize,
    tap: T,
) -> std::io::Result<(RowSender, TappedWriter<T>)> {
    let file = File::create(path)?;
    let (tx, rx) = bounded::<Row>(capacity);
    let handle = std::thread::Builder::new().name("sample-writer".into()).spawn(move || {
        let mut tap = tap;
        let n = write_rows(file, header, rx, &mut tap)?;
        Ok((n, tap))
    })?;
    Ok((RowSender { tx, dropped: 0 }, handle))
}

/// Most time a written row waits in the writer's memory before it reaches the file.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(50);

/// Rows are formatted into one batch of whole lines and the batch is written to the file with
/// one `write_all` at least every [`FLUSH_INTERVAL`] (and whenever it exceeds 64 KiB), so a
/// process killed with SIGKILL leaves a file of complete rows, missing at most the rows of the
/// last interval (plus the queue's contents).
fn write_rows(mut file: File, header: Vec<String>, rx: Receiver<Row>, tap: &mut dyn RowTap) -> std::io::Result<u64> {
    let mut batch: Vec<u8> = Vec::with_capacity(1 << 17);
    writeln!(batch, "{}", header.join(","))?;
    file.write_all(&batch)?;
    batch.clear();
    let mut buf = ryu::Buffer::new();
    let mut n = 0u64;
    let mut last_write = Instant::now();
    loop {
        let row = match rx.recv_timeout(FLUSH_INTERVAL) {
            Ok(row) => Some(row),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if let Some(row) = &row {
            crate::output::write_csv_row(&mut batch, row.values(), &mut buf)?;
            n += 1;
            tap.row(row.values());
        } else {
            tap.idle();
        }
        if !batch.is_empty() && (batch.len() >= 1 << 16 || last_write.elapsed() >= FLUSH_INTERVAL) {
            file.write_all(&batch)?;
            batch.clear();
            last_write = Instant::now();
        }
    }
    file.write_all(&batch)?;
    file.flush()?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_reach_the_file_within_the_flush_interval_as_whole_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let (mut tx, writer) = spawn(&path, vec!["t".into(), "x".into()], 64).unwrap();
        for k in 0..10 {
            let mut row = Row::default();
            row.extend([k as f64 * 0.002, 1.5]);
            tx.send(row);
        }
        // The writer is still running (the sender is alive): the rows must be on disk anyway.
        std::thread::sleep(FLUSH_INTERVAL * 4);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 11, "{text}");
        assert!(text.ends_with('\n'));
        drop(tx);
        assert_eq!(writer.join().unwrap().unwrap(), 10);
    }
}
