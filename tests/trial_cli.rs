//! `estim trial` and `estim observability` end to end, short: the direction of every
//! claim of the trial report on two laps and a few seeds (the full Monte Carlo is the
//! main job, not a test), `--json` printing exactly one object with the documented
//! row fields, and `estim trial merge` of two seed ranges equal to one run over both.
//!
//! The debug `cargo test` runs the EKF only; the release build adds the iterated EKF,
//! the UKF, the protocol and the robustness variants.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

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

/// The single JSON object on stdout.
fn json(out: &Output) -> Value {
    let text = String::from_utf8(out.stdout.clone()).expect("utf-8 stdout");
    let mut objects = serde_json::Deserializer::from_str(&text).into_iter::<Value>();
    let first = objects.next().expect("one JSON object").expect("valid JSON");
    assert!(objects.next().is_none(), "more than one JSON value on stdout");
    assert!(first.is_object());
    first
}

fn row<'a>(summary: &'a Value, config: &str, filter: &str) -> &'a Value {
    summary["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["config"] == config && r["filter"] == filter)
        .unwrap_or_else(|| panic!("no row {config}/{filter}"))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number: {v}"))
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// The direction of each claim of the report (module documentation) on `summary`.
fn assert_claim_directions(summary: &Value, filter: &str) {
    let norot = row(summary, "norot-zupt", filter);
    let rot = row(summary, "rot-zupt", filter);
    let norot_h = row(summary, "norot-zupt-heading", filter);
    let rot_h = row(summary, "rot-zupt-heading", filter);
    // Every documented field is there (null allowed where documented).
    for key in [
        "config",
        "filter",
        "seeds",
        "zgyro_t005_s_p95",
        "zgyro_t001_s_p95",
        "zgyro_err_end_dps_median",
        "heading_drift_deg_per_10min_median",
        "end_error_pct_median",
        "nees_mean",
        "nees_lo",
        "nees_hi",
    ] {
        assert!(rot.get(key).is_some(), "row lacks {key}: {rot}");
    }
    // Rotation makes the z-gyro bias observable: its σ shrinks far more and the
    // error at the end is smaller than without.
    let ratio = |r: &Value| num(r, "zgyro_sigma_ratio_median");
    assert!(
        ratio(rot) < 0.5 * ratio(norot),
        "σ ratio rot {} norot {}",
        ratio(rot),
        ratio(norot)
    );
    assert!(ratio(rot) < 0.2, "rot σ ratio {}", ratio(rot));
    let zerr = |r: &Value| num(r, "zgyro_err_end_dps_median");
    assert!(
        zerr(rot) < zerr(norot),
        "z-gyro error rot {} norot {}",
        zerr(rot),
        zerr(norot)
    );
    assert!(zerr(rot) < 0.05, "rot z-gyro error {}", zerr(rot));
    // It reaches 0.05 °/s (in every seed) and stays.
    assert!(!rot["zgyro_t005_s_p95"].is_null(), "{rot}");
    assert!(num(rot, "zgyro_t005_s_p95") <= 50.0, "{rot}");
    // x and y gyro biases within 0.1 °/s, accelerometer biases off the axis within 0.05.
    for a in [0, 1] {
        let p95 = rot["gyro_err_end_dps"][a]["p95"].as_f64().unwrap();
        assert!(p95 < 0.1, "gyro axis {a}: {p95}");
    }
    for a in [0, 2] {
        let p95 = rot["accel_err_end"][a]["p95"].as_f64().unwrap();
        assert!(p95 < 0.05, "accelerometer axis {a}: {p95}");
    }
    // Heading drifts less with rotation, and less than 5°/10 min.
    let drift = |r: &Value| num(r, "heading_drift_deg_per_10min_median");
    assert!(
        drift(rot) < drift(norot),
        "drift rot {} norot {}",
        drift(rot),
        drift(norot)
    );
    assert!(drift(rot) < 5.0, "rot drift {}", drift(rot));
    // End errors: rotation better than none, building heading better than none, and
    // rotating within 1 % of the distance.
    let pct = |r: &Value| num(r, "end_error_pct_median");
    assert!(
        pct(rot) < pct(norot),
        "end error rot {} norot {}",
        pct(rot),
        pct(norot)
    );
    assert!(
        pct(norot_h) < pct(norot),
        "end error norot+heading {} norot {}",
        pct(norot_h),
        pct(norot)
    );
    assert!(pct(rot) < 1.0 && pct(rot_h) < 1.0, "{} {}", pct(rot), pct(rot_h));
    // NEES: a mean and a band for every row (several seeds).
    for r in [norot, rot, norot_h, rot_h] {
        let (m, lo, hi) = (num(r, "nees_mean"), num(r, "nees_lo"), num(r, "nees_hi"));
        assert!(m.is_finite() && m > 0.0 && lo < 6.0 && hi > 6.0, "{r}");
    }
    // The rotating filter's attitude + gyro-bias NEES is not overconfident.
    assert!(num(rot, "nees_mean") < num(rot, "nees_hi"), "{rot}");
}

#[test]
fn short_trial_shows_the_direction_of_every_claim() {
    let dir = tempfile::tempdir().unwrap();
    let full = cfg!(not(debug_assertions));
    let mut args = vec![
        "trial",
        "--out",
        path(dir.path()),
        "--laps",
        "2",
        "--monte-carlo",
        "3",
        "--json",
        "--no-plots",
    ];
    if full {
        args.extend(["--ukf-every", "1", "--extras-every", "1"]);
    } else {
        args.extend(["--filters", "ekf", "--no-robustness", "--no-protocol"]);
    }
    let out = ok(&args);
    let summary = json(&out);
    assert_eq!(summary["seeds"].as_array().unwrap().len(), 3);
    assert_claim_directions(&summary, "ekf");
    let report = fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("## Claims") && report.contains("rot-zupt"));
    assert!(dir.path().join("results/seed-1.json").exists());
    assert!(dir.path().join("summary.json").exists());
    if full {
        for f in ["iekf", "ukf"] {
            assert_claim_directions(&summary, f);
        }
        // The protocol row: rotation learnt the bias, the still half keeps it.
        let p = row(&summary, "protocol", "ekf");
        assert!(num(p, "zgyro_err_end_dps_median") < 0.05, "{p}");
        // Robustness: an unmodelled lever arm biases the ZUPT; the lever-arm ZUPT
        // restores the NEES of the plain 0 mm case.
        let robust = summary["robustness"].as_array().unwrap();
        let get = |v: &str| {
            robust
                .iter()
                .find(|r| r["variant"] == v)
                .unwrap_or_else(|| panic!("no {v}"))
        };
        let plain = get("lever-arm-10mm");
        let fixed = get("lever-arm-10mm+lever-zupt");
        assert!(
            num(fixed, "nees_mean") <= num(plain, "nees_mean"),
            "{plain} {fixed}"
        );
        // Errors the filter carries an allowance for, or a modelled lever arm, keep
        // the z-gyro bias converged; an unmodelled scale factor makes the filter
        // overconfident, its allowance restores the NEES.
        for v in [
            "lever-arm-10mm+lever-zupt",
            "scale-factor-0.05%+allowance",
            "no-jitter",
        ] {
            assert!(num(get(v), "zgyro_err_end_dps_median") < 0.05, "{v}: {}", get(v));
        }
        assert!(
            num(get("scale-factor-0.05%+allowance"), "nees_mean")
                < num(get("scale-factor-0.05%"), "nees_mean"),
            "scale factor: allowance should lower the NEES"
        );
    }
}

#[test]
fn figures_and_report_are_written() {
    let dir = tempfile::tempdir().unwrap();
    ok(&[
        "trial",
        "--out",
        path(dir.path()),
        "--laps",
        "1",
        "--monte-carlo",
        "1",
        "--filters",
        "ekf",
        "--no-robustness",
        "--quiet",
    ]);
    for f in [
        "fig3_zgyro_bias.png",
        "fig4_xy_gyro_bias.png",
        "fig5_accel_bias.png",
        "fig6_protocol.png",
        "top_view.png",
        "heading_error.png",
        "report.md",
    ] {
        let meta = fs::metadata(dir.path().join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(meta.len() > 1000, "{f} is {} bytes", meta.len());
    }
    let report = fs::read_to_string(dir.path().join("report.md")).unwrap();
    // One seed: no NEES band, said so.
    assert!(report.contains("n/a"));
}

/// Rows without the measured wall-clock fields.
fn without_runtime(mut v: Value) -> Value {
    if let Some(rows) = v.get_mut("rows").and_then(Value::as_array_mut) {
        for r in rows {
            r.as_object_mut().unwrap().remove("runtime_s_median");
        }
    }
    v["rows"].clone()
}

#[test]
fn merging_two_seed_ranges_equals_one_run_over_both() {
    let root = tempfile::tempdir().unwrap();
    let (a, b, both, merged) = (
        root.path().join("a"),
        root.path().join("b"),
        root.path().join("both"),
        root.path().join("merged"),
    );
    let common = [
        "--laps",
        "1",
        "--filters",
        "ekf",
        "--no-robustness",
        "--no-protocol",
        "--no-plots",
        "--quiet",
    ];
    for (dir, seeds) in [(&a, "5..7"), (&b, "7..=7"), (&both, "5..8")] {
        let mut args = vec!["trial", "--out", path(dir), "--seeds", seeds];
        args.extend_from_slice(&common);
        ok(&args);
    }
    let out = ok(&[
        "trial",
        "merge",
        path(&a),
        path(&b),
        "--out",
        path(&merged),
        "--json",
        "--no-plots",
    ]);
    let merged_summary = json(&out);
    assert_eq!(merged_summary["seeds"], serde_json::json!([5, 6, 7]));
    let one: Value = serde_json::from_str(&fs::read_to_string(both.join("summary.json")).unwrap()).unwrap();
    assert_eq!(without_runtime(merged_summary), without_runtime(one));
    // A seed in two folders, or other settings, is refused.
    let dup = estim(&["trial", "merge", path(&a), path(&both), "--out", path(&merged)]);
    assert!(!dup.status.success());
    assert!(String::from_utf8_lossy(&dup.stderr).contains("twice"));
}

#[test]
fn bad_options_are_refused_with_the_option_name() {
    for (extra, option) in [
        (&["--laps", "0"][..], "--laps"),
        (&["--filters", "kalman"][..], "--filters"),
        (&["--rate", "0"][..], "--rate"),
        (&["--monte-carlo", "0"][..], "--monte-carlo"),
    ] {
        let mut args = vec!["trial", "--out", "/tmp/estim-unused-trial"];
        args.extend_from_slice(extra);
        let out = estim(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(option), "{err}");
    }
    assert!(!estim(&["trial", "--seeds", "4..2"]).status.success());
}

#[test]
fn observability_claims_hold() {
    let out = ok(&["observability", "--json"]);
    let v = json(&out);
    let claims = v["claims"].as_array().unwrap();
    assert!(claims.len() >= 6);
    for c in claims {
        assert_eq!(c[1], Value::Bool(true), "claim fails: {c}");
    }
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 8);
    let stationary_none = &cases[0];
    assert_eq!(stationary_none["rank"], 8);
    let table = String::from_utf8(ok(&["observability"]).stdout).unwrap();
    assert!(table.contains("b_gz") && table.contains("| walking |"));
}
