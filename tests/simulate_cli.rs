//! `estim simulate` range checks and atomic output, through the binary: an out-of-range
//! option exits with status 1 (not 101, no panic) and one line naming the option and
//! its range, without creating anything; a run that fails while writing leaves no
//! partial file (and the files of an earlier run as they were).

use std::fs;
use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

fn estim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_estim"))
        .args(args)
        .output()
        .expect("the estim binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn out_of_range_options_fail_with_status_1_naming_option_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["--rate", "1e7"], "invalid value for --rate: must be between 1 and 10000 Hz, got 1e7"),
        (&["--rate", "1e300"], "invalid value for --rate: must be between 1 and 10000 Hz, got 1e300"),
        (&["--laps", "4294967297"], "invalid value for --laps: must be between 1 and 1000, got 4294967297"),
        (&["--rotation-rate", "-1e5"], "invalid value for --rotation-rate: must be between -3600 and 3600 deg/s"),
        (&["--lever-arm-mm", "0,2e3,0"], "invalid value for --lever-arm-mm"),
        (&["--index-flip", "1e9"], "invalid value for --index-flip: must be between 0.01 and 3600 s"),
        (&["--jitter", "NaN"], "invalid value for --jitter: must be between 0 and 100 %, got NaN"),
        (
            &["--laps", "1000", "--rate", "10000"],
            "invalid value for --rate: 10000 Hz over the 57203 s walk gives 572030000 samples, more than the 10000000 allowed",
        ),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["simulate", "--scenario", "square-walk", "--out", out_s];
        args.extend_from_slice(extra);
        let start = Instant::now();
        let o = estim(&args);
        let msg = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {msg}");
        assert!(msg.contains(expected), "{args:?}: {msg}");
        assert_eq!(msg.trim_end().lines().count(), 1, "one line: {msg}");
        assert!(!msg.contains("panicked"), "{msg}");
        assert!(
            start.elapsed().as_secs_f64() < 5.0,
            "{args:?} took {:?}",
            start.elapsed()
        );
        assert!(!out.exists(), "{args:?} created the output directory");
    }
}

/// Runs `estim simulate` with the file-size limit set to `blocks` (and SIGXFSZ
/// ignored, so that a write beyond it fails with EFBIG instead of killing the process).
fn simulate_with_file_limit(out: &Path, blocks: u32, seed: &str) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_estim"))
        .args([
            "simulate",
            "--scenario",
            "square-walk",
            "--quiet",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .expect("sh runs")
}

#[test]
fn a_run_that_fails_while_writing_leaves_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    // A fresh directory: the failed run removes what it created.
    let fresh = dir.path().join("fresh");
    let o = simulate_with_file_limit(&fresh, 200, "5");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("File too large"), "{}", stderr(&o));
    assert!(!fresh.exists(), "left behind: {:?}", listing(&fresh));

    // An earlier, complete run: a failed rerun leaves its files untouched.
    let out = dir.path().join("run");
    let o = estim(&[
        "simulate",
        "--scenario",
        "square-walk",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let names = listing(&out);
    assert_eq!(names, ["imu.csv", "meta.json", "truth.csv"]);
    let before: Vec<Vec<u8>> = names.iter().map(|n| fs::read(out.join(n)).unwrap()).collect();
    let o = simulate_with_file_limit(&out, 200, "6");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(listing(&out), names, "no temporary file is left");
    let after: Vec<Vec<u8>> = names.iter().map(|n| fs::read(out.join(n)).unwrap()).collect();
    assert!(before == after, "the earlier run's files changed");
    // Without the limit the same rerun replaces them.
    let o = simulate_with_file_limit(&out, 1 << 30, "6");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(listing(&out), names);
    assert_ne!(fs::read(out.join("imu.csv")).unwrap(), before[0]);
}

#[test]
fn a_directory_in_the_way_is_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    fs::create_dir_all(out.join("truth.csv")).unwrap();
    let o = estim(&[
        "simulate",
        "--scenario",
        "square-walk",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("truth.csv"), "{}", stderr(&o));
    assert_eq!(listing(&out), ["truth.csv"]);
}
