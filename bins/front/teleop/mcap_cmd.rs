//! `teleop sim --mcap FILE` (the simulation's rows as the nodes' channels) and
//! `teleop merge-mcap DIR` (one timeline for a networked run).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use teleop_record::mcap::{entries, JsonMessage, Recorder, RowLayout};
use teleop_record::CsvWriter;
use teleop_scenario::{Configured, Scenario};

use crate::Failure;

/// `samples.csv` and the MCAP recording from the same rows.
pub struct Tee<'a> {
    pub csv: &'a mut CsvWriter,
    pub mcap: Option<(Recorder, RowLayout, JsonMessage)>,
}

impl teleop_sim::RowSink for Tee<'_> {
    fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        self.csv.row(values)?;
        if let Some((rec, layout, msg)) = &mut self.mcap {
            layout.log(rec, 0, values, msg);
        }
        Ok(())
    }
}

/// Open the simulation's recording at `path` (its channels: `teleop_sim::columns`).
pub fn open_sim(
    s: &Scenario,
    controller: &Configured,
    path: &Path,
) -> std::io::Result<(Recorder, RowLayout, JsonMessage)> {
    let layout = teleop_sim::columns::layout_for(s, controller)?;
    let mut rec = Recorder::new(Some(path), None, &layout.defs())
        .map_err(|e| std::io::Error::new(e.kind(), format!("--mcap {}: {e}", path.display())))?;
    rec.metadata(
        "run",
        entries([
            ("role", "sim".to_string()),
            ("scenario", s.name.clone()),
            ("controller", controller.name().to_string()),
            ("rate_hz", s.rate_hz.to_string()),
            ("duration_s", s.duration_s.to_string()),
            ("tau_max_nm", s.tau_max_nm.to_string()),
            ("clock", "simulated: ns since t = 0 (tick k at k dt)".to_string()),
        ]),
    );
    if let Ok(text) = std::fs::read(&s.source) {
        rec.attach("scenario.toml", "application/toml", 0, &text);
    }
    Ok((rec, layout, JsonMessage::new()))
}

/// The recordings a run directory holds: `<dir>/<part>/*.mcap` for master, slave, proxy (and sim).
fn recordings(dir: &Path) -> std::io::Result<Vec<(String, PathBuf)>> {
    let mut found = Vec::new();
    for part in ["master", "slave", "proxy"] {
        let sub = dir.join(part);
        let Ok(entries) = std::fs::read_dir(&sub) else { continue };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        files.sort();
        for f in files {
            found.push((part.to_string(), f));
        }
    }
    Ok(found)
}

/// `teleop merge-mcap DIR [--out FILE]`.
pub fn merge(dir: &Path, out: Option<PathBuf>) -> Result<(), Failure> {
    let inputs = recordings(dir).with_context(|| format!("reading {}", dir.display()))?;
    if inputs.is_empty() {
        return Err(Failure::usage(anyhow::anyhow!(
            "{}: no recordings (expected master/*.mcap, slave/*.mcap, proxy/*.mcap: run the nodes and the proxy with --mcap)",
            dir.display()
        )));
    }
    let out = out.unwrap_or_else(|| dir.join("run.mcap"));
    let s = teleop_record::mcap::merge(&inputs, &out).with_context(|| format!("merging into {}", out.display()))?;
    for ((label, path), n) in inputs.iter().zip(&s.messages) {
        println!("{label}: {n} messages from {}", path.display());
    }
    println!(
        "wrote {} ({} messages, {} attachments, {} metadata records)",
        out.display(),
        s.messages.iter().sum::<u64>(),
        s.attachments,
        s.metadata
    );
    Ok(())
}
