// Throwaway: write samples.csv for every config and controller into argv[2].
use std::path::Path;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cfg = Path::new(&args[1]);
    let out = Path::new(&args[2]);
    let mut files: Vec<_> = std::fs::read_dir(cfg).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
    files.sort();
    for f in files {
        let s = teleop_scenario::Scenario::load(&f).unwrap();
        for name in s.controller_names() {
            let c = s.require_controller(name).unwrap();
            let gains = s.check_gains(name).unwrap();
            let d = out.join(format!("{}-{}", f.file_stem().unwrap().to_str().unwrap(), name));
            std::fs::create_dir_all(&d).unwrap();
            let mut w = teleop_record::CsvWriter::create(&d.join("samples.csv"), &teleop_sim::header_for(&s, c)).unwrap();
            teleop_sim::simulate_into(&s, c, &gains, &mut w).unwrap();
            w.finish().unwrap();
        }
    }
}
