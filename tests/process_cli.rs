//! `estim process` end to end through the built binary: the JSON figures agree with an
//! independent computation from `trajectory.csv` and the truth, one row per sample,
//! `config.toml` reproduces the run, and bad input fails with one line naming file,
//! line and problem (never a panic). The inputs are a few seconds of `estim simulate`
//! output, so this runs in debug builds; whole real recordings run in release only
//! (`real_data`, skipped with a message when ../shared/data is absent).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn estim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_estim"))
        .args(args)
        .output()
        .expect("the estim binary runs")
}

fn ok(args: &[&str]) -> Output {
    let out = estim(args);
    assert!(
        out.status.success(),
        "estim {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// The first `keep` data rows of a simulated walk (comments and header kept).
fn truncate_csv(from: &Path, to: &Path, keep: usize, every: usize) {
    let text = fs::read_to_string(from).unwrap();
    let mut out = String::new();
    let mut data = 0;
    let mut header = false;
    for line in text.lines() {
        if line.starts_with('#') || !header {
            header |= !line.starts_with('#');
            out.push_str(line);
            out.push('\n');
            continue;
        }
        if data < keep && data % every == 0 {
            out.push_str(line);
            out.push('\n');
        }
        data += 1;
    }
    fs::write(to, out).unwrap();
}

/// A 14 s walk (2 s still, then walking) as generic CSV, with its truth; `every`
/// thins the truth to every n-th row.
struct Walk {
    dir: tempfile::TempDir,
    imu: PathBuf,
    truth: PathBuf,
}

fn walk(truth_every: usize) -> Walk {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    ok(&[
        "simulate",
        "--scenario",
        "square-walk",
        "--laps",
        "1",
        "--seed",
        "3",
        "--out",
        s(&sim),
    ]);
    let imu = dir.path().join("imu.csv");
    let truth = dir.path().join("truth.csv");
    truncate_csv(&sim.join("imu.csv"), &imu, 1400, 1);
    truncate_csv(&sim.join("truth.csv"), &truth, 1400, truth_every);
    Walk { dir, imu, truth }
}

/// Data rows of a CSV (comments skipped) and its header.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{name} in {header:?}"))
}

fn json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    assert_eq!(text.trim_end().lines().count(), 1, "one line of JSON: {text}");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

fn process(w: &Walk, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "process",
        "--format",
        "csv",
        s(&w.imu),
        "--truth",
        s(&w.truth),
        "--out",
        s(out),
        "--json",
    ];
    args.extend_from_slice(extra);
    json(&ok(&args))
}

/// Independent figures: start-aligned RMSE by rotating the truth onto the estimate
/// (the inverse problem; the same angle), end error, path, from the two CSV files,
/// with the truth interpolated linearly at the trajectory's times.
struct Independent {
    rmse: f64,
    end_error: f64,
    path: f64,
}

fn independent(trajectory: &Path, truth: &Path) -> Independent {
    let (th, tr) = csv(trajectory);
    let (gh, gr) = csv(truth);
    let (tn, te, tt) = (col(&th, "p_n_m"), col(&th, "p_e_m"), col(&th, "t_s"));
    let (gn, ge, gt) = (col(&gh, "p_n[m]"), col(&gh, "p_e[m]"), col(&gh, "t[s]"));
    let all: Vec<(f64, f64, f64)> = tr.iter().map(|r| (r[tt], r[tn], r[te])).collect();
    // Rows outside the truth's time span are not scored.
    let (g_first, g_last) = (gr[0][gt], gr[gr.len() - 1][gt]);
    let est: Vec<(f64, f64, f64)> = all
        .iter()
        .copied()
        .filter(|e| e.0 >= g_first && e.0 <= g_last)
        .collect();
    let truth_at = |t: f64| -> (f64, f64) {
        let j = gr.iter().position(|r| r[gt] >= t).unwrap();
        let b = &gr[j];
        if b[gt] == t {
            return (b[gn], b[ge]);
        }
        let a = &gr[j - 1];
        let w = (t - a[gt]) / (b[gt] - a[gt]);
        (a[gn] + w * (b[gn] - a[gn]), a[ge] + w * (b[ge] - a[ge]))
    };
    let g: Vec<(f64, f64)> = est.iter().map(|e| truth_at(e.0)).collect();
    // Fit over samples 0..=k, k the first where the truth has walked 2 m.
    let mut walked = 0.0;
    let mut k = g.len() - 1;
    for i in 1..g.len() {
        walked += (g[i].0 - g[i - 1].0).hypot(g[i].1 - g[i - 1].1);
        if walked >= 2.0 {
            k = i;
            break;
        }
    }
    let (e0, g0) = ((est[0].1, est[0].2), g[0]);
    let (mut dot, mut cross) = (0.0, 0.0);
    for i in 0..=k {
        let a = (est[i].1 - e0.0, est[i].2 - e0.1);
        let b = (g[i].0 - g0.0, g[i].1 - g0.1);
        dot += a.0 * b.0 + a.1 * b.1;
        cross += a.0 * b.1 - a.1 * b.0;
    }
    let th = cross.atan2(dot);
    let (sn, cs) = th.sin_cos();
    let mut sse = 0.0;
    let mut last = 0.0;
    for (e, gi) in est.iter().zip(&g) {
        let a = (e.1 - e0.0, e.2 - e0.1);
        let r = (cs * a.0 - sn * a.1 + g0.0, sn * a.0 + cs * a.1 + g0.1);
        let d2 = (r.0 - gi.0).powi(2) + (r.1 - gi.1).powi(2);
        sse += d2;
        last = d2.sqrt();
    }
    let path = all
        .windows(2)
        .map(|w| (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2))
        .sum();
    Independent {
        rmse: (sse / est.len() as f64).sqrt(),
        end_error: last,
        path,
    }
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * b.abs().max(1.0),
        "{what}: JSON {a} vs independent {b}"
    );
}

fn check_against_csv(w: &Walk, out: &Path, v: &serde_json::Value) {
    let ind = independent(&out.join("trajectory.csv"), &w.truth);
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    close(f("rmse_m"), ind.rmse, "rmse_m");
    close(f("end_error_m"), ind.end_error, "end_error_m");
    close(f("distance_m"), ind.path, "distance_m");
    close(
        f("end_error_pct"),
        100.0 * ind.end_error / ind.path,
        "end_error_pct",
    );
    assert!(f("rmse_fit_m") <= f("rmse_m") + 1e-12, "{v}");
}

#[test]
fn json_figures_agree_with_an_independent_computation_from_the_csv() {
    let w = walk(1);
    let out = w.dir.path().join("out");
    let v = process(&w, &out, &[]);
    check_against_csv(&w, &out, &v);
    // The walk moved and the figures are sane.
    assert!(v["distance_m"].as_f64().unwrap() > 10.0, "{v}");
    assert!(v["rmse_m"].as_f64().unwrap() < 2.0, "{v}");
    for key in [
        "samples",
        "duration_s",
        "stance_fraction",
        "rejected_updates",
        "recoveries",
    ] {
        assert!(v[key].is_number(), "{key} in {v}");
    }
    for png in ["top_view.png", "detector.png", "biases.png", "sigma.png"] {
        let bytes = fs::read(out.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}

#[test]
fn truth_at_another_rate_is_interpolated_by_time() {
    let w = walk(3);
    let out = w.dir.path().join("out");
    let v = process(&w, &out, &[]);
    check_against_csv(&w, &out, &v);
    // Rows after the last thinned truth sample are not scored.
    let scored = v["truth_samples_scored"].as_u64().unwrap();
    let samples = v["samples"].as_u64().unwrap();
    assert!(scored <= samples && scored + 3 > samples, "{scored} of {samples}");
}

#[test]
fn one_row_per_sample_at_the_sample_times() {
    let w = walk(1);
    let out = w.dir.path().join("out");
    let v = process(&w, &out, &[]);
    let (ih, irows) = csv(&w.imu);
    let (th, trows) = csv(&out.join("trajectory.csv"));
    assert_eq!(
        th.join(","),
        "t_s,p_n_m,p_e_m,p_d_m,v_n_mps,v_e_mps,v_d_mps,roll_deg,pitch_deg,yaw_deg,stance"
    );
    assert_eq!(trows.len(), irows.len());
    assert_eq!(v["samples"].as_u64().unwrap() as usize, irows.len());
    let (it, tt) = (col(&ih, "t[s]"), col(&th, "t_s"));
    assert!(irows.iter().zip(&trows).all(|(a, b)| a[it] == b[tt]));
    let stance = col(&th, "stance");
    let fraction = trows.iter().filter(|r| r[stance] == 1.0).count() as f64 / trows.len() as f64;
    close(
        v["stance_fraction"].as_f64().unwrap(),
        fraction,
        "stance_fraction",
    );
}

#[test]
fn config_toml_reproduces_the_run() {
    let w = walk(1);
    let a = w.dir.path().join("a");
    let b = w.dir.path().join("b");
    // Overrides on the command line end up in config.toml.
    let va = process(&w, &a, &["--filter", "iekf", "--aid", "zupt", "zaru"]);
    let config = a.join("config.toml");
    let text = fs::read_to_string(&config).unwrap();
    assert!(text.contains("engine = \"iekf\""), "{text}");
    assert!(text.contains("kind = \"zaru\""), "{text}");
    let vb = process(&w, &b, &["--config", s(&config)]);
    assert_eq!(
        fs::read(a.join("trajectory.csv")).unwrap(),
        fs::read(b.join("trajectory.csv")).unwrap()
    );
    let settings = |p: &Path| -> String {
        fs::read_to_string(p)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(settings(&config), settings(&b.join("config.toml")));
    for k in ["rmse_m", "end_error_pct", "rejected_updates", "stance_fraction"] {
        assert_eq!(va[k], vb[k], "{k}");
    }
    assert_eq!(vb["aids"], serde_json::json!(["zupt", "zaru"]));
}

#[test]
fn without_truth_the_end_error_is_the_closure() {
    let w = walk(1);
    let out = w.dir.path().join("out");
    let v = json(&ok(&[
        "process",
        "--format",
        "csv",
        s(&w.imu),
        "--out",
        s(&out),
        "--json",
    ]));
    assert!(v["rmse_m"].is_null() && v["rmse_fit_m"].is_null(), "{v}");
    let (h, rows) = csv(&out.join("trajectory.csv"));
    let (n, e) = (col(&h, "p_n_m"), col(&h, "p_e_m"));
    let (first, last) = (&rows[0], &rows[rows.len() - 1]);
    close(
        v["end_error_m"].as_f64().unwrap(),
        (last[n] - first[n]).hypot(last[e] - first[e]),
        "closure",
    );
}

#[test]
fn the_smoother_and_increment_input_give_one_row_per_sample() {
    let w = walk(1);
    let out = w.dir.path().join("smooth");
    let v = process(&w, &out, &["--smooth"]);
    assert_eq!(v["smooth"], serde_json::json!(true));
    let (_, rows) = csv(&out.join("trajectory.csv"));
    assert_eq!(rows.len() as u64, v["samples"].as_u64().unwrap());
    assert!(fs::read_to_string(out.join("config.toml"))
        .unwrap()
        .contains("smooth = true"));
    check_against_csv(&w, &out, &v);

    let sim = w.dir.path().join("inc");
    ok(&[
        "simulate",
        "--scenario",
        "square-walk",
        "--seed",
        "3",
        "--imu-output",
        "increments",
        "--out",
        s(&sim),
    ]);
    let inc = Walk {
        imu: w.dir.path().join("inc.csv"),
        truth: w.dir.path().join("inc-truth.csv"),
        dir: w.dir,
    };
    truncate_csv(&sim.join("imu.csv"), &inc.imu, 1400, 1);
    truncate_csv(&sim.join("truth.csv"), &inc.truth, 1400, 1);
    let out = inc.dir.path().join("inc-out");
    let v = json(&ok(&[
        "process",
        "--format",
        "csv-increments",
        s(&inc.imu),
        "--truth",
        s(&inc.truth),
        "--out",
        s(&out),
        "--json",
    ]));
    let (_, rows) = csv(&out.join("trajectory.csv"));
    assert_eq!(rows.len(), 1400);
    check_against_csv(&inc, &out, &v);
    // The smoother needs rate samples: a clear error, not a panic.
    fails(
        &["process", "--format", "csv-increments", s(&inc.imu), "--smooth"],
        &["--smooth", "rate samples"],
    );
}

#[test]
fn a_rotating_imu_runs_with_a_platform_in_the_settings() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    ok(&[
        "simulate",
        "--scenario",
        "square-walk",
        "--rotation",
        "continuous",
        "--rotation-rate",
        "36",
        "--seed",
        "5",
        "--out",
        s(&sim),
    ]);
    let w = Walk {
        imu: dir.path().join("imu.csv"),
        truth: dir.path().join("truth.csv"),
        dir,
    };
    truncate_csv(&sim.join("imu.csv"), &w.imu, 1400, 1);
    truncate_csv(&sim.join("truth.csv"), &w.truth, 1400, 1);
    // Without the platform the spinning start is not still: a one-line error.
    fails(
        &["process", "--format", "csv", s(&w.imu)],
        &["imu.csv", "alignment"],
    );
    let config = w.dir.path().join("rotating.toml");
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("aiding/settings/generic.toml");
    let text = fs::read_to_string(base).unwrap() + "\n[platform]\naxis_b = [0.0, 1.0, 0.0]\n";
    fs::write(&config, text).unwrap();
    let out = w.dir.path().join("out");
    let v = process(&w, &out, &["--config", s(&config), "--aid", "zupt", "zaru"]);
    check_against_csv(&w, &out, &v);
    assert!(v["stance_fraction"].as_f64().unwrap() > 0.2, "{v}");
    assert!(v["rmse_m"].as_f64().unwrap() < 1.0, "{v}");
    assert!(fs::read_to_string(out.join("config.toml"))
        .unwrap()
        .contains("[platform]"));
}

/// One failing run: status 1 (never 101, never 0), nothing on stdout, exactly one line on
/// stderr containing every `needle`.
fn fails(args: &[&str], needles: &[&str]) {
    let out = estim(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "estim {args:?}: {err}");
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

/// A small generic CSV with `bad` as its third data line (line 5 of the file).
fn small_csv(dir: &Path, name: &str, bad: &str) -> PathBuf {
    let p = dir.join(name);
    let mut text = String::from(
        "# test\nt[s],omega_x[rad/s],omega_y[rad/s],omega_z[rad/s],f_x[m/s^2],f_y[m/s^2],f_z[m/s^2]\n",
    );
    text.push_str("0,0,0,0,0,0,-9.81\n0.01,0,0,0,0,0,-9.81\n");
    text.push_str(bad);
    text.push_str("\n0.03,0,0,0,0,0,-9.81\n");
    fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_input_fails_with_one_line_naming_file_line_and_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Missing file.
    let missing = d.join("nope.csv");
    fails(
        &["process", "--format", "csv", s(&missing), "--json"],
        &["nope.csv"],
    );
    // Malformed line: a field that is not a number, on line 5.
    let p = small_csv(d, "malformed.csv", "0.02,0,abc,0,0,0,-9.81");
    fails(
        &["process", "--format", "csv", s(&p), "--json"],
        &["malformed.csv:5", "abc"],
    );
    // NaN.
    let p = small_csv(d, "nan.csv", "0.02,0,0,NaN,0,0,-9.81");
    fails(
        &["process", "--format", "csv", s(&p)],
        &["nan.csv:5", "non-finite"],
    );
    // A truncated last line (cut mid-row: too few columns).
    let p = d.join("cut.csv");
    let text = fs::read_to_string(small_csv(d, "whole.csv", "0.02,0,0,0,0,0,-9.81")).unwrap();
    fs::write(&p, &text[..text.len() - 8]).unwrap();
    fails(&["process", "--format", "csv", s(&p)], &["cut.csv:6"]);
    // Wrong format: a generic CSV read as x-io, and as OpenShoe.
    let p = small_csv(d, "generic.csv", "0.02,0,0,0,0,0,-9.81");
    fails(&["process", "--format", "xio", s(&p)], &["generic.csv:1", "time"]);
    fails(
        &["process", "--format", "openshoe", s(&p)],
        &["generic.csv:1", "columns"],
    );
    // Too short to align: the navigator's error names the recording.
    fails(
        &["process", "--format", "csv", s(&p)],
        &["generic.csv", "too short"],
    );
    // A truncated .mat: a valid header, then an element that claims more than remains.
    let p = d.join("cut.mat");
    let mut bytes = vec![b' '; 116];
    bytes[..10].copy_from_slice(b"MATLAB 5.0");
    bytes.extend_from_slice(&[0; 8]);
    bytes.extend_from_slice(&[0x00, 0x01]);
    bytes.extend_from_slice(b"IM");
    bytes.extend_from_slice(&14u32.to_le_bytes());
    bytes.extend_from_slice(&4096u32.to_le_bytes());
    bytes.extend_from_slice(&[0; 40]);
    fs::write(&p, bytes).unwrap();
    fails(
        &["process", "--format", "pyshoe-mat", s(&p), "--json"],
        &["cut.mat", "byte 128", "truncated"],
    );
    // A real trial cut in half, when the shared data is there.
    let trial = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/pyshoe-vicon-200hz/2017-11-22-11-48-35.mat"
    ));
    match fs::read(trial) {
        Ok(bytes) => {
            let p = d.join("half.mat");
            fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
            fails(
                &["process", "--format", "pyshoe-mat", s(&p)],
                &["half.mat", "byte", "truncated"],
            );
        }
        Err(_) => eprintln!("SKIP: the cut real trial ({} not found)", trial.display()),
    }
    // A settings file with an unknown key names its line.
    let cfg = d.join("bad.toml");
    let good = small_csv(d, "ok.csv", "0.02,0,0,0,0,0,-9.81");
    fs::write(&cfg, "[sensor]\nname = \"x\"\nbogus_m = 1\n").unwrap();
    fails(
        &["process", "--format", "csv", s(&good), "--config", s(&cfg)],
        &["bad.toml:3", "bogus_m"],
    );
    // A foot for a format without feet.
    fails(
        &["process", "--format", "csv", s(&good), "--foot", "left"],
        &["--foot", "dualfoot"],
    );
    // An unknown aid.
    fails(
        &["process", "--format", "csv", s(&good), "--aid", "teleport"],
        &["--aid", "teleport", "zupt"],
    );
}

/// Release only: every shared walk through the CLI with its committed settings, with
/// the figures printed (`cargo test --release --test process_cli -- --nocapture`).
/// Bounds catch a divergence only; the accuracy targets are the tuning work's.
#[cfg(not(debug_assertions))]
mod real_data {
    use super::*;

    fn data(rel: &str) -> Option<PathBuf> {
        let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel);
        if p.is_file() {
            Some(p)
        } else {
            eprintln!("SKIP: shared data file {rel} not found under ../shared/data");
            None
        }
    }

    fn run(format: &str, rel: &str, truth: Option<&str>) -> Option<serde_json::Value> {
        let file = data(rel)?;
        let truth = match truth {
            Some(t) => Some(data(t)?),
            None => None,
        };
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let mut args = vec![
            "process",
            "--format",
            format,
            s(&file),
            "--out",
            s(&out),
            "--json",
        ];
        if let Some(t) = &truth {
            args.extend_from_slice(&["--truth", s(t)]);
        }
        let v = json(&ok(&args));
        println!(
            "estim process --format {format} {rel}: samples {}, distance {:.2} m, end error {:.3} m ({:.2} %), \
             rmse {}, rmse_fit {}, stance {:.3}, rejected {}, recoveries {}",
            v["samples"],
            v["distance_m"].as_f64().unwrap_or(f64::NAN),
            v["end_error_m"].as_f64().unwrap_or(f64::NAN),
            v["end_error_pct"].as_f64().unwrap_or(f64::NAN),
            v["rmse_m"],
            v["rmse_fit_m"],
            v["stance_fraction"].as_f64().unwrap_or(f64::NAN),
            v["rejected_updates"],
            v["recoveries"],
        );
        let (_, rows) = csv(&out.join("trajectory.csv"));
        assert_eq!(rows.len() as u64, v["samples"].as_u64().unwrap());
        Some(v)
    }

    #[test]
    fn openshoe_figure_eight() {
        if let Some(v) = run("openshoe", "openshoe-adis16367-820hz/OpenShoeDataSet.txt", None) {
            assert!(v["end_error_pct"].as_f64().unwrap() < 3.0, "{v}");
        }
    }

    #[test]
    fn xio_walks() {
        for (walk, path) in [("short_walk.csv", 25.0), ("long_walk.csv", 60.0)] {
            if let Some(v) = run("xio", &format!("xio-ngimu-400hz/{walk}"), None) {
                let d = v["distance_m"].as_f64().unwrap();
                assert!((0.7 * path..1.3 * path).contains(&d), "{walk}: {v}");
                assert!(v["dropped_duplicate_rows"].as_u64().unwrap() > 0, "{v}");
            }
        }
    }

    #[test]
    fn pyshoe_vicon_trials() {
        for trial in [
            "2017-11-22-11-48-35",
            "2017-11-27-11-14-52",
            "2018-02-09-11-22-01",
        ] {
            if let Some(v) = run("pyshoe-mat", &format!("pyshoe-vicon-200hz/{trial}.mat"), None) {
                assert!(v["rmse_m"].as_f64().unwrap() < 8.0, "{trial}: {v}");
            }
        }
    }

    #[test]
    fn dualfoot_left() {
        if let Some(v) = run(
            "dualfoot",
            "dualfoot-mocap-60hz/imuMeasLeft.csv",
            Some("dualfoot-mocap-60hz/positionGt.csv"),
        ) {
            assert!(v["rmse_m"].as_f64().unwrap() < 3.0, "{v}");
        }
    }
}
