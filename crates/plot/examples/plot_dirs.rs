//! Draws the figures of run directories from the command line.
//!
//! ```text
//! cargo run -p teleop-plot --example plot_dirs -- RUN_DIR...
//! cargo run -p teleop-plot --example plot_dirs -- --compare OUT.png LABEL=RUN_DIR...
//! ```

use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        None => {
            eprintln!("usage: plot_dirs RUN_DIR... | plot_dirs --compare OUT.png LABEL=RUN_DIR...");
            return ExitCode::from(2);
        }
        Some("--compare") => compare(&args[1..]),
        Some(_) => args.iter().try_for_each(|dir| {
            for p in teleop_plot::plot_run(Path::new(dir))? {
                println!("{}", p.display());
            }
            Ok(())
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn compare(args: &[String]) -> Result<(), teleop_plot::PlotError> {
    let Some((out, runs)) = args.split_first() else {
        return Err(teleop_plot::PlotError::NothingToPlot("--compare needs OUT.png".into()));
    };
    let runs: Vec<(&str, PathBuf)> = runs
        .iter()
        .map(|r| match r.split_once('=') {
            Some((label, dir)) => (label, PathBuf::from(dir)),
            None => (r.as_str(), PathBuf::from(r)),
        })
        .collect();
    let refs: Vec<(&str, &Path)> = runs.iter().map(|(l, d)| (*l, d.as_path())).collect();
    let out = teleop_plot::plot_comparison(&refs, Path::new(out))?;
    println!("{}", out.display());
    Ok(())
}
