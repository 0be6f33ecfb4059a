//! Black-box tests of `teleop sweep`: points equal `teleop sim`, expansion, validation errors,
//! resume after kill -9 and SIGTERM, shards merged, the diverged rule, plot, table, samples.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{config, is_png, teleop};

fn s(p: &Path) -> String {
    p.to_str().expect("UTF-8 path").to_string()
}

/// A sweep file on `configs/comparison.toml` (absolute base), `body` appended.
fn sweep_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let base = config("comparison");
    let text = format!("name = {name:?}\nbase = {:?}\n{body}", s(&base));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Split a CSV line (quoted fields allowed).
fn split(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') => quoted = true,
            (false, ',') => out.push(std::mem::take(&mut field)),
            (_, c) => field.push(c),
        }
    }
    out.push(field);
    out
}

/// `results.csv` as header and rows.
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(dir: &Path) -> Table {
        let text = std::fs::read_to_string(dir.join("results.csv")).expect("results.csv");
        assert!(text.ends_with('\n'), "results.csv ends in a partial row");
        let mut lines = text.lines();
        let header = split(lines.next().expect("header"));
        let rows: Vec<Vec<String>> = lines.map(split).collect();
        for r in &rows {
            assert_eq!(r.len(), header.len(), "row {r:?} has the wrong width");
        }
        Table { header, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    fn get(&self, row: usize, name: &str) -> &str {
        &self.rows[row][self.col(name)]
    }

    /// Rows sorted by point id, timing columns removed.
    fn comparable(&self) -> Vec<Vec<String>> {
        let keep: Vec<usize> = (0..self.header.len())
            .filter(|&i| !matches!(self.header[i].as_str(), "sim_wall_s" | "point_wall_s"))
            .collect();
        let mut rows: Vec<Vec<String>> =
            self.rows.iter().map(|r| keep.iter().map(|&i| r[i].clone()).collect()).collect();
        rows.sort_by_key(|r| r[0].parse::<usize>().unwrap());
        rows
    }

    fn ids(&self) -> Vec<usize> {
        self.rows.iter().map(|r| r[0].parse().unwrap()).collect()
    }
}

/// Just enough JSON for `summary.json`, numbers kept as their text.
#[derive(Debug)]
enum Json {
    Scalar(String),
    Arr(Vec<Json>),
    Obj(Vec<(String, Json)>),
}

impl Json {
    fn parse(text: &str) -> Json {
        let b = text.as_bytes();
        let mut i = 0;
        Json::value(b, &mut i)
    }

    fn ws(b: &[u8], i: &mut usize) {
        while *i < b.len() && b[*i].is_ascii_whitespace() {
            *i += 1;
        }
    }

    fn string(b: &[u8], i: &mut usize) -> String {
        *i += 1;
        let start = *i;
        while b[*i] != b'"' {
            *i += if b[*i] == b'\\' { 2 } else { 1 };
        }
        *i += 1;
        String::from_utf8_lossy(&b[start..*i - 1]).into_owned()
    }

    fn value(b: &[u8], i: &mut usize) -> Json {
        Json::ws(b, i);
        match b[*i] {
            b'{' => {
                *i += 1;
                let mut out = Vec::new();
                loop {
                    Json::ws(b, i);
                    if b[*i] == b'}' {
                        *i += 1;
                        return Json::Obj(out);
                    }
                    let k = Json::string(b, i);
                    Json::ws(b, i);
                    *i += 1; // ':'
                    out.push((k, Json::value(b, i)));
                    Json::ws(b, i);
                    if b[*i] == b',' {
                        *i += 1;
                    }
                }
            }
            b'[' => {
                *i += 1;
                let mut out = Vec::new();
                loop {
                    Json::ws(b, i);
                    if b[*i] == b']' {
                        *i += 1;
                        return Json::Arr(out);
                    }
                    out.push(Json::value(b, i));
                    Json::ws(b, i);
                    if b[*i] == b',' {
                        *i += 1;
                    }
                }
            }
            b'"' => Json::Scalar(Json::string(b, i)),
            _ => {
                let start = *i;
                while *i < b.len() && !matches!(b[*i], b',' | b']' | b'}') && !b[*i].is_ascii_whitespace() {
                    *i += 1;
                }
                Json::Scalar(String::from_utf8_lossy(&b[start..*i]).into_owned())
            }
        }
    }

    /// The scalar text at a path of keys and array indices.
    fn at(&self, path: &[&str]) -> &str {
        let mut v = self;
        for p in path {
            v = match v {
                Json::Obj(m) => &m.iter().find(|(k, _)| k == p).unwrap_or_else(|| panic!("no key {p}")).1,
                Json::Arr(a) => &a[p.parse::<usize>().unwrap()],
                Json::Scalar(_) => panic!("{p}: not a container"),
            };
        }
        match v {
            Json::Scalar(s) => s,
            other => panic!("{path:?} is not a scalar: {other:?}"),
        }
    }
}

/// Lines of `results.csv` after the header, a partial last line included.
fn data_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("results.csv")).map_or(0, |t| t.matches('\n').count().saturating_sub(1))
}

#[test]
fn a_point_equals_teleop_sim_on_its_scenario_file() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(
        tmp.path(),
        "equal",
        "[set]\nduration_s = 2.0\n\
         [[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
         [[axis]]\npath = \"delays.master_to_slave.amplitude_s\"\nvalues = [0.3, 1.3]\n",
    );
    let out = tmp.path().join("out");
    teleop(["sweep", &s(&sweep), "--out", &s(&out), "--jobs", "2", "--progress", "quiet"]).expect_code(0);
    let t = Table::read(&out);
    assert_eq!(t.ids(), [0, 1, 2, 3], "sorted by id when complete");
    for id in [1usize, 2] {
        let shown = teleop(["sweep", "show", &s(&sweep), "--point", &id.to_string()]);
        shown.expect_code(0);
        let file = tmp.path().join(format!("point{id}.toml"));
        std::fs::write(&file, &shown.stdout).unwrap();
        let run = tmp.path().join(format!("sim{id}"));
        teleop(["sim", &s(&file), "--out", &s(&run), "--no-plots", "--allow-unproven-gains"]).expect_code(0);
        let text = std::fs::read_to_string(run.join("summary.json")).unwrap();
        // Numbers kept as text: serde_json's default float parsing is not always correctly
        // rounded, and the claim is about the digits.
        let summary = Json::parse(&text);
        let row = t.rows.iter().position(|r| r[0] == id.to_string()).unwrap();
        assert_eq!(t.get(row, "controller"), summary.at(&["controller"]));
        assert_eq!(t.get(row, "gains_proven"), summary.at(&["gains_proven"]));
        assert_eq!(t.get(row, "ticks"), summary.at(&["ticks"]));
        let same = |col: &str, path: &[&str]| {
            let (cell, want) = (t.get(row, col), summary.at(path));
            assert_eq!(cell, want, "point {id} {col}: {cell} != teleop sim's {want}");
            let bits = |x: &str| x.parse::<f64>().unwrap().to_bits();
            assert_eq!(bits(cell), bits(want));
        };
        for (family, key) in [
            ("rms_sync_error_rad", "rms_sync_error_rad"),
            ("max_sync_error_rad", "max_sync_error_rad"),
            ("rms_error_master_rad", "rms_error_master_rad"),
            ("rms_error_slave_rad", "rms_error_slave_rad"),
        ] {
            for j in ["0", "1", "2"] {
                same(&format!("{family}_{}", j.parse::<usize>().unwrap() + 1), &[key, j]);
            }
        }
        for side in ["master", "slave"] {
            for j in ["0", "1", "2"] {
                same(
                    &format!("max_abs_torque_{side}_nm_{}", j.parse::<usize>().unwrap() + 1),
                    &["max_abs_torque_nm", side, j],
                );
            }
            same(&format!("saturated_fraction_{side}"), &["saturated_fraction", side]);
            same(&format!("at_stops_fraction_{side}"), &["at_stops_fraction", side]);
        }
    }
    // The paper's controller has a theta interval, the baseline none.
    assert_eq!(t.get(0, "theta_master_hi"), "5.5");
    assert_eq!(t.get(2, "theta_master_hi"), "");
}

#[test]
fn product_and_zip_expand_in_file_order() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(
        tmp.path(),
        "expand",
        "[set]\nduration_s = 0.1\n\
         [[axis]]\nname = \"k2\"\npath = \"paper.master.k2\"\nvalues = [5, 10, 20]\nzip = \"gains\"\n\
         [[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
         [[axis]]\nname = \"p1\"\npath = \"paper.master.p1\"\nfrom = 20.0\nto = 30.0\nsteps = 3\nzip = \"gains\"\n",
    );
    let out = tmp.path().join("out");
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--progress", "quiet"]);
    r.expect_code(0);
    assert!(r.stdout.contains("6 points"), "{}", r.stdout);
    let t = Table::read(&out);
    let got: Vec<(String, String, String)> =
        (0..6).map(|i| (t.get(i, "k2").into(), t.get(i, "controller").into(), t.get(i, "p1").into())).collect();
    let want: Vec<(String, String, String)> = [
        ("5.0", "paper", "20.0"),
        ("5.0", "baseline", "20.0"),
        ("10.0", "paper", "25.0"),
        ("10.0", "baseline", "25.0"),
        ("20.0", "paper", "30.0"),
        ("20.0", "baseline", "30.0"),
    ]
    .iter()
    .map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()))
    .collect();
    assert_eq!(got, want);
    let shown = teleop(["sweep", "show", &s(&sweep)]);
    shown.expect_code(0);
    assert!(shown.stdout.contains("6 points") && shown.stdout.contains("every point validates"), "{}", shown.stdout);
}

#[test]
fn bad_sweeps_are_refused_with_axis_value_and_reason_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[[axis]]\npath = \"delays.master_to_slave.amplitude\"\nvalues = [0.5]\n",
            &["axis `delays.master_to_slave.amplitude`", "value 0.5", "no field `delays.master_to_slave.amplitude`"][..],
        ),
        (
            "[[axis]]\npath = \"delays.master_to_slave.amplitude_s\"\nvalues = [0.5, -0.25]\n",
            &["axis `delays.master_to_slave.amplitude_s`", "value -0.25", "must be a finite number >= 0"][..],
        ),
        (
            "[[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"pid\"]\n",
            &["axis `controller`", "value \"pid\"", "unknown controller \"pid\""][..],
        ),
        ("[[axis]]\npath = \"saturation.tau_max_nm\"\nvalues = [\"big\"]\n", &["value \"big\"", "expects a float"][..]),
        ("[[axis]]\npath = \"paper.master.k2\"\nfrom = 1\nto = 10\n", &["needs all of `from`, `to` and `steps`"][..]),
        ("[[axes]]\npath = \"paper.master.k2\"\nvalues = [1.0]\n", &["unknown field `axes`"][..]),
    ];
    for (i, (body, want)) in cases.iter().enumerate() {
        let sweep = sweep_file(tmp.path(), &format!("bad{i}"), body);
        let out = tmp.path().join(format!("out{i}"));
        let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--progress", "quiet"]);
        r.expect_code(2);
        for w in *want {
            assert!(r.stderr.contains(w), "case {i}: stderr lacks {w:?}:\n{}", r.stderr);
        }
        assert!(!out.join("results.csv").exists(), "case {i}: nothing may run");
    }
    // A missing base file.
    let path = tmp.path().join("nobase.toml");
    std::fs::write(&path, "name = \"x\"\nbase = \"missing.toml\"\n").unwrap();
    let r = teleop(["sweep", &s(&path), "--out", &s(&tmp.path().join("o")), "--progress", "quiet"]);
    r.expect_code(2);
    assert!(r.stderr.contains("missing.toml"), "{}", r.stderr);
    // A bad shard.
    let ok = sweep_file(tmp.path(), "ok", "[[axis]]\npath = \"paper.master.k2\"\nvalues = [1.0]\n");
    let r = teleop(["sweep", &s(&ok), "--out", &s(&tmp.path().join("o2")), "--shard", "3/2"]);
    r.expect_code(2);
    assert!(r.stderr.contains("--shard"), "{}", r.stderr);
}

/// A sweep long enough to be interrupted: 60 points of 4 s.
fn long_sweep(dir: &Path) -> PathBuf {
    sweep_file(
        dir,
        "long",
        "[set]\nduration_s = 4.0\n\
         [[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
         [[axis]]\npath = \"delays.master_to_slave.amplitude_s\"\nfrom = 0.0\nto = 1.45\nsteps = 30\n",
    )
}

/// Start a sweep, wait for at least `rows` rows, return the child.
fn start_and_wait(sweep: &Path, out: &Path, rows: usize) -> std::process::Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(["sweep", &s(sweep), "--out", &s(out), "--jobs", "1", "--progress", "log"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while data_rows(out) < rows {
        assert!(t0.elapsed() < Duration::from_secs(60), "no rows after 60 s");
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the sweep ended ({st}) before {rows} rows");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

#[test]
fn kill_9_keeps_whole_rows_and_resume_finishes_the_same_table() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = long_sweep(tmp.path());
    let reference = tmp.path().join("reference");
    teleop(["sweep", &s(&sweep), "--out", &s(&reference), "--progress", "quiet"]).expect_code(0);

    let out = tmp.path().join("killed");
    let mut child = start_and_wait(&sweep, &out, 3);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let text = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let whole = text.matches('\n').count() - 1;
    assert!(whole < 60, "the sweep finished before the kill ({whole} rows); make it longer");
    // Rows are written whole, one write per batch; emulate the worst case anyway: a row cut in the
    // middle (a kill inside a write that spans pages, or a power cut).
    let mut f = std::fs::OpenOptions::new().append(true).open(out.join("results.csv")).unwrap();
    std::io::Write::write_all(&mut f, b"59,1.45,baseline,true,0.0,5.5,0.0").unwrap();
    drop(f);

    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--resume", "--progress", "quiet"]);
    r.expect_code(0);
    assert!(r.stderr.contains("dropped a partial last row"), "{}", r.stderr);
    assert!(r.stdout.contains(&format!("{whole} already done")), "{}", r.stdout);
    let a = Table::read(&out);
    let mut ids = a.ids();
    ids.dedup();
    assert_eq!(ids, (0..60).collect::<Vec<_>>(), "every point once, sorted");
    assert_eq!(a.comparable(), Table::read(&reference).comparable());

    // Resuming a finished sweep runs nothing; running again without --resume is refused.
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--resume", "--progress", "quiet"]);
    r.expect_code(0);
    assert!(r.stdout.contains("60 already done, 0 run now"), "{}", r.stdout);
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--progress", "quiet"]);
    r.expect_code(2);
    assert!(r.stderr.contains("--resume"), "{}", r.stderr);
    // Another sweep into the same directory is refused even with --resume.
    let other = sweep_file(tmp.path(), "other", "[[axis]]\npath = \"paper.master.k2\"\nvalues = [1.0]\n");
    let r = teleop(["sweep", &s(&other), "--out", &s(&out), "--resume", "--progress", "quiet"]);
    r.expect_code(2);
    assert!(r.stderr.contains("another sweep"), "{}", r.stderr);
}

#[test]
fn sigterm_stops_after_whole_rows_with_exit_130() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = long_sweep(tmp.path());
    let out = tmp.path().join("out");
    let child = start_and_wait(&sweep, &out, 2);
    // SAFETY: kill(2) on our own child's pid.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let st = child.wait_with_output().unwrap().status;
    assert_eq!(st.code(), Some(130), "interrupted sweeps exit with 130");
    let t = Table::read(&out);
    assert!(t.rows.len() < 60, "finished before SIGTERM");
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--resume", "--progress", "quiet"]);
    r.expect_code(0);
    assert_eq!(Table::read(&out).ids(), (0..60).collect::<Vec<_>>());
}

#[test]
fn shards_run_as_separate_processes_merge_into_the_unsharded_table() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(
        tmp.path(),
        "sharded",
        "[set]\nduration_s = 1.0\n\
         [[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
         [[axis]]\npath = \"slave.payload.mass_kg\"\nfrom = 0.01\nto = 0.3\nsteps = 7\nscale = \"log\"\n",
    );
    let whole = tmp.path().join("whole");
    teleop(["sweep", &s(&sweep), "--out", &s(&whole), "--progress", "quiet"]).expect_code(0);
    let shard_dirs: Vec<PathBuf> = (1..=3).map(|k| tmp.path().join(format!("shard{k}"))).collect();
    let children: Vec<_> = shard_dirs
        .iter()
        .enumerate()
        .map(|(k, dir)| {
            Command::new(env!("CARGO_BIN_EXE_teleop"))
                .args(["sweep", &s(&sweep), "--out", &s(dir), "--shard", &format!("{}/3", k + 1), "--jobs", "1"])
                .args(["--progress", "quiet"])
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        assert!(c.wait_with_output().unwrap().status.success());
    }
    for (k, dir) in shard_dirs.iter().enumerate() {
        let ids = Table::read(dir).ids();
        assert!(ids.iter().all(|i| i % 3 == k), "shard {} holds {ids:?}", k + 1);
    }
    let merged = tmp.path().join("merged");
    let mut args = vec!["sweep".to_string(), "merge".into()];
    args.extend(shard_dirs.iter().map(|d| s(d)));
    args.extend(["--out".into(), s(&merged)]);
    teleop(&args).expect_code(0);
    assert_eq!(Table::read(&merged).comparable(), Table::read(&whole).comparable());
    let text = |d: &Path| std::fs::read_to_string(d.join("results.csv")).unwrap();
    assert_eq!(text(&merged).lines().count(), text(&whole).lines().count());

    // A missing shard, or a shard given twice, is refused.
    let r = teleop(["sweep", "merge", &s(&shard_dirs[0]), &s(&shard_dirs[1]), "--out", &s(&tmp.path().join("m2"))]);
    r.expect_code(2);
    assert!(r.stderr.contains("have no row"), "{}", r.stderr);
    let r = teleop(["sweep", "merge", &s(&shard_dirs[0]), &s(&shard_dirs[0]), "--out", &s(&tmp.path().join("m3"))]);
    r.expect_code(2);
    assert!(r.stderr.contains("also in"), "{}", r.stderr);
}

#[test]
fn diverged_points_are_recorded_with_their_reason_and_the_sweep_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    // A light payload (tracks), a heavy one (the arms end up held at their stops), and a heavy
    // one against near-rigid stops with one RK4 sub-step (the plant state blows up).
    let sweep = sweep_file(
        tmp.path(),
        "diverge",
        "[set]\nduration_s = 8.0\nsubsteps = 1\n\
         [[axis]]\npath = \"slave.payload.mass_kg\"\nvalues = [0.04, 0.5, 0.5]\nzip = \"p\"\n\
         [[axis]]\npath = \"slave.stops.stiffness_nm_per_rad\"\nvalues = [10.0, 10.0, 1e7]\nzip = \"p\"\n",
    );
    let out = tmp.path().join("out");
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&out), "--progress", "quiet"]);
    r.expect_code(0);
    assert!(r.stdout.contains("2 diverged"), "{}", r.stdout);
    let t = Table::read(&out);
    assert_eq!(t.get(0, "diverged"), "false");
    assert_eq!(t.get(0, "diverged_reason"), "");
    assert_eq!(t.get(1, "diverged"), "true");
    assert!(t.get(1, "diverged_reason").contains("slave at its stops"), "{}", t.get(1, "diverged_reason"));
    assert_eq!(t.get(2, "diverged"), "true");
    assert!(t.get(2, "diverged_reason").starts_with("non-finite state"), "{}", t.get(2, "diverged_reason"));
    assert!(t.get(2, "ticks").parse::<u64>().unwrap() < 4000, "the blown-up run stopped early");
    let table = teleop(["sweep", "table", &s(&out), "--top", "2"]);
    table.expect_code(0);
    assert!(table.stdout.contains("2 diverged") && table.stdout.contains("non-finite state"), "{}", table.stdout);
}

#[test]
fn plot_and_table_of_small_sweeps() {
    let tmp = tempfile::tempdir().unwrap();
    let one = sweep_file(
        tmp.path(),
        "one",
        "[set]\nduration_s = 0.5\n\
         [[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
         [[axis]]\npath = \"slave.payload.mass_kg\"\nfrom = 0.01\nto = 1.0\nsteps = 4\nscale = \"log\"\n",
    );
    let two = sweep_file(
        tmp.path(),
        "two",
        "[set]\nduration_s = 0.5\ncontroller = \"paper\"\n\
         [[axis]]\nname = \"delay\"\npath = \"delays.slave_to_master.amplitude_s\"\nvalues = [0.2, 0.8, 1.4]\n\
         [[axis]]\nname = \"k2\"\npath = \"paper.slave.k2\"\nfrom = 1.0\nto = 1000.0\nsteps = 4\nscale = \"log\"\n",
    );
    for (sweep, name) in [(&one, "one"), (&two, "two")] {
        let out = tmp.path().join(name);
        teleop(["sweep", &s(sweep), "--out", &s(&out), "--progress", "quiet"]).expect_code(0);
        let r = teleop(["sweep", "plot", &s(&out)]);
        r.expect_code(0);
        let png = out.join("sweep-rms_sync_error_rad.png");
        assert!(is_png(&png), "{}: {}", png.display(), r.stdout);
        let other = tmp.path().join(format!("{name}-max.png"));
        teleop(["sweep", "plot", &s(&out), "--metric", "max_abs_torque_slave_nm", "--out", &s(&other)]).expect_code(0);
        assert!(is_png(&other));
        let t = teleop(["sweep", "table", &s(&out), "--metric", "max_sync_error_rad"]);
        t.expect_code(0);
        assert!(t.stdout.contains("best") && t.stdout.contains("worst"), "{}", t.stdout);
    }
    // In the 2-D map, the proven region is where the slave's Ttilde (2 x 1.4 > 2 fails) and K2 allow.
    let t = Table::read(&tmp.path().join("two"));
    let proven: Vec<(String, String, String)> = (0..t.rows.len())
        .map(|i| (t.get(i, "delay").into(), t.get(i, "k2").into(), t.get(i, "gains_proven").into()))
        .collect();
    assert!(proven.iter().any(|p| p.2 == "true") && proven.iter().any(|p| p.2 == "false"), "{proven:?}");
    let r = teleop(["sweep", "plot", &s(&tmp.path().join("two")), "--metric", "no_such_metric"]);
    r.expect_code(2);
    assert!(r.stderr.contains("no metric"), "{}", r.stderr);
}

#[test]
fn samples_are_written_for_chosen_points_only() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(
        tmp.path(),
        "samples",
        "[set]\nduration_s = 0.4\n[[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n",
    );
    let out = tmp.path().join("out");
    teleop(["sweep", &s(&sweep), "--out", &s(&out), "--samples", "1", "--progress", "quiet"]).expect_code(0);
    let csv = std::fs::read_to_string(out.join("points/1/samples.csv")).expect("samples of point 1");
    assert_eq!(csv.lines().count(), 201, "header + 200 ticks");
    assert!(out.join("points/1/scenario.toml").is_file() && out.join("points/1/summary.json").is_file());
    assert!(!out.join("points/0").exists(), "no samples for points not chosen");
    let r = teleop(["sweep", &s(&sweep), "--out", &s(&tmp.path().join("o2")), "--samples", "7"]);
    r.expect_code(2);
    assert!(r.stderr.contains("point 7 does not exist"), "{}", r.stderr);
}
