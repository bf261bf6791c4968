//! Fuzz-style property tests of every log reader: a small valid input, built here, is
//! mutated — bit flips, bytes and 32-bit words overwritten with boundary values,
//! truncation, deleted and duplicated spans, inserted tokens (NaN, ±inf, huge and tiny
//! exponents, garbage, separators, newlines), a field replaced by such a token, a
//! newline removed — and read. The reader must return `Ok` or a typed error, never
//! panic (checked with `catch_unwind`, so a panic is reported with its input), and an
//! `Ok` result must hold only finite samples with strictly increasing time stamps.
//!
//! Cases per reader: 256, or `PROPTEST_CASES` when set (a longer local run, e.g.
//! `PROPTEST_CASES=75000 CARGO_PROFILE_RELEASE_OVERFLOW_CHECKS=true cargo test
//! --release -p estim-sensors --test fuzz_readers`).

// Test helpers return `LogError` by value; its size is deliberate (see `logs`).
#![allow(clippy::result_large_err)]

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use common::{compress_elements, PyShoeData};
use estim_sensors::logs::generic::IncrementRecording;
use estim_sensors::logs::truth::{read_truth_csv, TruthRow};
use estim_sensors::logs::{dualfoot, generic, openshoe, pyshoe, xio, LogError, ReadOptions, Recording};
use proptest::prelude::*;
use proptest::sample::Index;

thread_local! {
    /// One scratch directory per test thread (each test runs on its own thread; the
    /// directory goes when the thread ends): a case writes its input here.
    static SCRATCH: tempfile::TempDir = tempfile::tempdir().expect("a temporary directory");
}

/// The path `name` in this thread's scratch directory.
fn scratch(name: &str) -> std::path::PathBuf {
    SCRATCH.with(|d| d.path().join(name))
}

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    ProptestConfig {
        cases,
        // Failures are reported with their input; no regression files are written.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

const TOKENS: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "1e308",
    "-1.7976931348623157e308",
    "1e309",
    "9e999",
    "1e-320",
    "-0",
    "0",
    "1",
    "2",
    "",
    ",",
    ",,",
    "\n",
    "\r\n",
    "\r",
    "\"",
    "#",
    "# comment\n",
    "abc",
    "0x10",
    "1e",
    "1.",
    "-",
    "+",
    "18446744073709551616",
    "9007199254740993",
    "  ",
    "\u{feff}",
    "é",
    "\u{0}",
    "(",
    ")",
    "[",
    "]",
];

#[derive(Debug, Clone)]
enum Mutation {
    Flip(Index, u8),
    Byte(Index, u8),
    Word(Index, u32, bool),
    Truncate(Index),
    Delete(Index, usize),
    Duplicate(Index, usize, Index),
    Insert(Index, &'static str),
    Field(Index, Index, &'static str),
    RemoveNewline(Index),
}

fn boundary_byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        prop::sample::select(vec![
            0x00u8, 0xFF, 0x7F, 0x80, 0x01, b',', b'\n', b'\r', b'"', b'#', b'-', b'e', b'.'
        ]),
        any::<u8>(),
    ]
}

fn boundary_word() -> impl Strategy<Value = u32> {
    prop_oneof![
        prop::sample::select(vec![
            0u32,
            1,
            2,
            4,
            7,
            8,
            9,
            14,
            15,
            0x7FFF_FFFF,
            0x8000_0000,
            0xFFFF_FFFF,
            0xFFFF_FFF8,
            0x0001_0001,
            0x0004_0009,
            0x0008_0001,
            0x0800,
        ]),
        any::<u32>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<Index>(), boundary_byte()).prop_map(|(i, b)| Mutation::Byte(i, b)),
        (any::<Index>(), boundary_word(), any::<bool>()).prop_map(|(i, w, a)| Mutation::Word(i, w, a)),
        any::<Index>().prop_map(Mutation::Truncate),
        (any::<Index>(), 1usize..64).prop_map(|(i, n)| Mutation::Delete(i, n)),
        (any::<Index>(), 1usize..64, any::<Index>()).prop_map(|(a, n, b)| Mutation::Duplicate(a, n, b)),
        (any::<Index>(), prop::sample::select(TOKENS)).prop_map(|(i, t)| Mutation::Insert(i, t)),
        (any::<Index>(), any::<Index>(), prop::sample::select(TOKENS))
            .prop_map(|(l, f, t)| Mutation::Field(l, f, t)),
        any::<Index>().prop_map(Mutation::RemoveNewline),
    ]
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..5)
}

/// Positions of `pred` bytes in `b`.
fn positions(b: &[u8], pred: impl Fn(u8) -> bool) -> Vec<usize> {
    b.iter()
        .enumerate()
        .filter(|(_, &c)| pred(c))
        .map(|(k, _)| k)
        .collect()
}

fn apply(base: &[u8], muts: &[Mutation]) -> Vec<u8> {
    let mut b = base.to_vec();
    for m in muts {
        let len = b.len();
        let at = |i: &Index| if len == 0 { 0 } else { i.index(len) };
        match m {
            Mutation::Flip(i, bit) if len > 0 => b[at(i)] ^= 1 << bit,
            Mutation::Byte(i, v) if len > 0 => b[at(i)] = *v,
            Mutation::Word(i, w, aligned) if len >= 4 => {
                let mut k = at(i).min(len - 4);
                if *aligned {
                    k -= k % 4;
                }
                b[k..k + 4].copy_from_slice(&w.to_le_bytes());
            }
            Mutation::Truncate(i) => b.truncate(at(i)),
            Mutation::Delete(i, n) if len > 0 => {
                let k = at(i);
                b.drain(k..(k + n).min(len));
            }
            Mutation::Duplicate(a, n, c) if len > 0 => {
                let k = at(a);
                let span = b[k..(k + n).min(len)].to_vec();
                let to = at(c);
                b.splice(to..to, span);
            }
            Mutation::Insert(i, t) => {
                let k = at(i);
                b.splice(k..k, t.bytes());
            }
            Mutation::Field(l, f, t) => {
                // Replace one comma-separated field of one line.
                let starts: Vec<usize> = std::iter::once(0)
                    .chain(positions(&b, |c| c == b'\n').into_iter().map(|p| p + 1))
                    .filter(|&p| p < len)
                    .collect();
                if starts.is_empty() {
                    continue;
                }
                let s = starts[l.index(starts.len())];
                let e = b[s..].iter().position(|&c| c == b'\n').map_or(len, |p| s + p);
                let mut bounds = vec![s];
                bounds.extend(positions(&b[s..e], |c| c == b',').into_iter().map(|p| s + p + 1));
                let k = f.index(bounds.len());
                let fs = bounds[k];
                let fe = b[fs..e].iter().position(|&c| c == b',').map_or(e, |p| fs + p);
                b.splice(fs..fe, t.bytes());
            }
            Mutation::RemoveNewline(i) => {
                let nl = positions(&b, |c| c == b'\n');
                if !nl.is_empty() {
                    // Half the time the final newline (the truncation case).
                    let k = if i.index(2) == 0 {
                        *nl.last().unwrap_or(&0)
                    } else {
                        nl[i.index(nl.len())]
                    };
                    b.remove(k);
                }
            }
            _ => {}
        }
    }
    b
}

fn opts(repair: bool) -> ReadOptions {
    if repair {
        ReadOptions::repairing()
    } else {
        ReadOptions::default()
    }
}

/// Runs `read`, turning a panic into a test failure that shows the input.
fn guarded<T>(
    input: &[u8],
    read: impl FnOnce() -> Result<T, LogError>,
) -> Result<Result<T, LogError>, TestCaseError> {
    catch_unwind(AssertUnwindSafe(read)).map_err(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        TestCaseError::fail(format!(
            "reader panicked: {msg}\ninput ({} bytes): {:?}",
            input.len(),
            String::from_utf8_lossy(input)
        ))
    })
}

/// An error must name the file it is about.
fn check_error(e: &LogError, paths: &[&Path]) -> Result<(), TestCaseError> {
    prop_assert!(
        paths.contains(&e.location().path.as_path()),
        "error names another file: {e}"
    );
    prop_assert!(e.to_string().contains(&e.location().path.display().to_string()));
    Ok(())
}

fn check_recording(rec: &Recording) -> Result<(), TestCaseError> {
    let s = rec.imu.samples();
    prop_assert!(!s.is_empty());
    for x in s {
        prop_assert!(x.is_finite(), "non-finite sample {x:?}");
    }
    for w in s.windows(2) {
        prop_assert!(w[1].t > w[0].t, "time not increasing: {} then {}", w[0].t, w[1].t);
        prop_assert!((w[1].t - w[0].t).is_finite());
    }
    prop_assert_eq!(rec.report.samples, s.len());
    if let Some(truth) = &rec.truth {
        prop_assert_eq!(truth.p.len(), s.len());
        prop_assert_eq!(truth.t.len(), s.len());
        prop_assert!(truth.p.iter().all(|p| p.iter().all(|x| x.is_finite())));
    }
    for labels in &rec.stance {
        prop_assert_eq!(labels.stance.len(), s.len());
    }
    for g in &rec.report.gaps {
        prop_assert!(g.dt.is_finite());
    }
    Ok(())
}

fn check_increments(rec: &IncrementRecording) -> Result<(), TestCaseError> {
    prop_assert!(!rec.increments.is_empty());
    for inc in &rec.increments {
        prop_assert!(inc.is_finite(), "non-finite increment {inc:?}");
        prop_assert!(inc.t_end > inc.t_start && inc.dt().is_finite());
    }
    for w in rec.increments.windows(2) {
        prop_assert!(w[1].t_end > w[0].t_end);
    }
    for labels in &rec.stance {
        prop_assert_eq!(labels.stance.len(), rec.increments.len());
    }
    Ok(())
}

fn check_truth_rows(rows: &[TruthRow]) -> Result<(), TestCaseError> {
    for r in rows {
        let q = r.q_bn.quaternion();
        let values = [r.t, r.platform_angle, r.platform_rate, q.w, q.i, q.j, q.k];
        prop_assert!(values.iter().all(|x| x.is_finite()), "{r:?}");
        prop_assert!(r.p_n.iter().chain(r.v_n.iter()).all(|x| x.is_finite()));
        prop_assert!(r
            .bias
            .gyro
            .iter()
            .chain(r.bias.accel.iter())
            .all(|x| x.is_finite()));
        prop_assert!((q.norm() - 1.0).abs() < 1e-6);
    }
    for w in rows.windows(2) {
        prop_assert!(w[1].t > w[0].t);
    }
    Ok(())
}

// ---------- valid inputs ----------

fn openshoe_text() -> String {
    (0..12)
        .map(|i| {
            format!(
                "0.1,-0.4,{},0.001,-0.002,{}\n",
                9.8 + 0.001 * i as f64,
                1e-4 * i as f64
            )
        })
        .collect()
}

fn xio_text() -> String {
    let mut s = String::from(
        "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),\
         Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT)\n",
    );
    for i in 0..12 {
        // Line 6 repeats line 5 (the x-io duplicate case).
        let k = if i == 5 { 4 } else { i };
        s += &format!(
            "{},0.1,-0.2,{},-0.49,0.24,0.83,21.5\n",
            0.0025 * k as f64,
            0.01 * k as f64
        );
    }
    s
}

fn generic_text() -> String {
    let mut s =
        String::from("# generic\nt[ms],gx[deg/s],gy[rad/s],gz[dps],ax[g],ay[m/s^2],az[mg],stance[bool]\n");
    for i in 0..12 {
        s += &format!("{},0.5,-0.01,0.2,0.01,-0.1,-1000,{}\n", 10 * i, i % 2);
        if i == 6 {
            s += "# a comment between rows\n";
        }
    }
    s
}

fn increment_text() -> String {
    let mut s = String::from(
        "t_start[s],t_end[s],dtheta_x[deg],dtheta_y[rad],dtheta_z[rad],dv_x[mm/s],dv_y[m/s],dv_z[m/s],zv[bool]\n",
    );
    for i in 0..12 {
        s += &format!(
            "{},{},0.01,-2e-4,1e-5,1.5,0.0004,-0.098,{}\n",
            0.01 * i as f64,
            0.01 * (i + 1) as f64,
            i % 3 / 2
        );
    }
    s
}

fn dualfoot_texts() -> (String, String) {
    let mut imu = String::from("time_index,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z,is_zero_vel\n");
    let mut gt =
        String::from("time_index,pos_left_x,pos_left_y,pos_left_z,pos_right_x,pos_right_y,pos_right_z\n");
    for i in 0..12 {
        imu += &format!("{i},0.33,0.78,9.87,0.01,-0.02,{},{}\n", 0.001 * i as f64, i % 2);
        gt += &format!("{i},{},0.5,0.1,{},-0.5,0.1\n", 0.01 * i as f64, 0.02 * i as f64);
    }
    (imu, gt)
}

fn truth_text() -> String {
    let header = estim_sensors::logs::truth::TRUTH_HEADER.join(",");
    let mut s = format!("# truth\n{header}\n");
    for i in 0..8 {
        s += &format!(
            "{},{},0,-0.1,1,0,0,1,0,0,0,0,0,0,{},0,0,1e-4,0,0,0,0.01,0,0\n",
            0.01 * i as f64,
            0.01 * i as f64,
            i % 2
        );
    }
    s
}

fn mat_bytes(variant: u8) -> Vec<u8> {
    let plain = PyShoeData::new(12).bytes();
    match variant {
        0 => plain,
        1 => compress_elements(&plain, |_| true),
        _ => compress_elements(&plain, |k| k % 2 == 0),
    }
}

// ---------- the properties ----------

fn text_case(
    base: &str,
    muts: &[Mutation],
    name: &str,
    read: impl FnOnce(&Path) -> Result<(), LogError>,
) -> Result<Option<LogError>, TestCaseError> {
    let input = apply(base.as_bytes(), muts);
    let p = scratch(name);
    std::fs::write(&p, &input).map_err(|e| TestCaseError::fail(e.to_string()))?;
    match guarded(&input, || read(&p))? {
        Ok(()) => Ok(None),
        Err(e) => {
            check_error(&e, &[&p])?;
            Ok(Some(e))
        }
    }
}

/// Runs `read` on the file and applies `check` to an `Ok` result (inside the reader
/// closure so the check sees the value).
fn recording_case(
    base: &str,
    muts: &[Mutation],
    name: &str,
    read: impl Fn(&Path) -> Result<Recording, LogError>,
) -> Result<(), TestCaseError> {
    let mut checked = Ok(());
    text_case(base, muts, name, |p| {
        let rec = read(p)?;
        checked = check_recording(&rec);
        Ok(())
    })?;
    checked
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn openshoe_reader_holds(muts in mutations(), repair in any::<bool>()) {
        recording_case(&openshoe_text(), &muts, "os.txt", |p| openshoe::read(p, &opts(repair)))?;
    }

    #[test]
    fn xio_reader_holds(muts in mutations(), repair in any::<bool>()) {
        recording_case(&xio_text(), &muts, "x.csv", |p| xio::read(p, &opts(repair)))?;
    }

    #[test]
    fn generic_reader_holds(muts in mutations(), repair in any::<bool>()) {
        recording_case(&generic_text(), &muts, "g.csv", |p| generic::read(p, &opts(repair)))?;
    }

    #[test]
    fn increment_reader_holds(muts in mutations(), repair in any::<bool>()) {
        let mut checked = Ok(());
        text_case(&increment_text(), &muts, "i.csv", |p| {
            let rec = generic::read_increments(p, &opts(repair))?;
            checked = check_increments(&rec);
            Ok(())
        })?;
        checked?;
    }

    #[test]
    fn truth_reader_holds(muts in mutations()) {
        let mut checked = Ok(());
        text_case(&truth_text(), &muts, "truth.csv", |p| {
            let rows = read_truth_csv(p)?;
            checked = check_truth_rows(&rows);
            Ok(())
        })?;
        checked?;
    }

    #[test]
    fn dualfoot_reader_holds(muts in mutations(), which in 0u8..3, repair in any::<bool>()) {
        let (imu, gt) = dualfoot_texts();
        let (imu, gt) = match which {
            0 => (apply(imu.as_bytes(), &muts), gt.into_bytes()),
            _ => (imu.into_bytes(), apply(gt.as_bytes(), &muts)),
        };
        let (pi, pg) = (scratch("imu.csv"), scratch("gt.csv"));
        std::fs::write(&pi, &imu).map_err(|e| TestCaseError::fail(e.to_string()))?;
        std::fs::write(&pg, &gt).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let input = if which == 0 { &imu } else { &gt };
        if which == 2 {
            // The truth file alone.
            match guarded(input, || dualfoot::read_truth(&pg, &opts(repair)))? {
                Ok(t) => {
                    prop_assert!(t.left.iter().chain(&t.right).all(|p| p.iter().all(|x| x.is_finite())));
                    prop_assert!(t.t.windows(2).all(|w| w[1] > w[0]));
                    prop_assert_eq!(t.t.len(), t.left.len());
                }
                Err(e) => check_error(&e, &[&pg])?,
            }
        } else {
            match guarded(input, || dualfoot::read(&pi, Some(&pg), dualfoot::Foot::Left, &opts(repair)))? {
                Ok(rec) => check_recording(&rec)?,
                Err(e) => check_error(&e, &[&pi, &pg])?,
            }
        }
    }

    /// `when`: 0 mutates the plain file, 1 mutates and then compresses it (so the
    /// inflated matrices are the mutated ones), 2 mutates a compressed (or part
    /// compressed) file.
    #[test]
    fn pyshoe_mat_reader_holds(muts in mutations(), variant in 0u8..3, when in 0u8..3, repair in any::<bool>()) {
        let input = match when {
            0 => apply(&mat_bytes(0), &muts),
            1 => compress_elements(&apply(&mat_bytes(0), &muts), |k| variant == 1 || k % 2 == 0),
            _ => apply(&mat_bytes(variant.max(1)), &muts),
        };
        let p = scratch("trial.mat");
        std::fs::write(&p, &input).map_err(|e| TestCaseError::fail(e.to_string()))?;
        match guarded(&input, || pyshoe::read(&p, &opts(repair)))? {
            Ok(rec) => check_recording(&rec)?,
            Err(e) => check_error(&e, &[&p])?,
        }
    }
}

/// The offsets of the 32-bit header fields of every top-level element of a file that
/// `common::write_mat` wrote: tag type and size, array-flags tag and words, dimensions
/// tag and values, name tag, real-part tag.
fn mat_fields(b: &[u8]) -> Vec<usize> {
    let word = |k: usize| u32::from_le_bytes(b[k..k + 4].try_into().unwrap()) as usize;
    let mut out = Vec::new();
    let mut p = 128;
    while p + 48 <= b.len() {
        let name_len = word(p + 44);
        let real = p + 48 + name_len.div_ceil(8) * 8;
        out.extend((0..12).map(|k| p + 4 * k));
        out.extend([real, real + 4]);
        p += 8 + word(p + 4);
    }
    out
}

#[derive(Debug, Clone)]
enum FieldChange {
    Set(u32),
    Add(i64),
    Scale(u32),
}

fn field_change() -> impl Strategy<Value = FieldChange> {
    prop_oneof![
        boundary_word().prop_map(FieldChange::Set),
        (-16i64..=16).prop_map(FieldChange::Add),
        prop::sample::select(vec![2u32, 4, 8, 1 << 16, 1 << 20]).prop_map(FieldChange::Scale),
    ]
}

proptest! {
    #![proptest_config(config())]

    /// Structure-aware: one to four header fields of the MAT elements (sizes, types,
    /// class and flags, dimensions) changed to boundary values, near values or
    /// multiples, optionally compressed afterwards, so that the size checks themselves
    /// are exercised with consistent-looking lies.
    #[test]
    fn pyshoe_mat_reader_holds_against_lying_headers(
        changes in prop::collection::vec((any::<Index>(), field_change()), 1..5),
        compress in 0u8..3,
        repair in any::<bool>(),
    ) {
        let mut b = mat_bytes(0);
        let fields = mat_fields(&b);
        for (i, change) in &changes {
            let k = fields[i.index(fields.len())];
            let old = u32::from_le_bytes(b[k..k + 4].try_into().unwrap());
            let new = match change {
                FieldChange::Set(v) => *v,
                FieldChange::Add(d) => (i64::from(old) + d).clamp(0, i64::from(u32::MAX)) as u32,
                FieldChange::Scale(m) => old.saturating_mul(*m),
            };
            b[k..k + 4].copy_from_slice(&new.to_le_bytes());
        }
        let input = match compress {
            0 => b,
            1 => compress_elements(&b, |_| true),
            _ => compress_elements(&b, |k| k % 2 == 1),
        };
        let p = scratch("trial.mat");
        std::fs::write(&p, &input).map_err(|e| TestCaseError::fail(e.to_string()))?;
        match guarded(&input, || pyshoe::read(&p, &opts(repair)))? {
            Ok(rec) => check_recording(&rec)?,
            Err(e) => check_error(&e, &[&p])?,
        }
    }
}

/// The mutations do reach past the first checks: over a fixed set of seeds, some
/// mutated files still read, and errors of several kinds occur (a fuzz test whose
/// inputs all fail at the header would prove nothing).
#[test]
fn mutated_inputs_reach_deep_into_the_readers() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let mut runner = TestRunner::new_with_rng(
        Config::default(),
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    );
    let mut ok = [0usize; 2];
    let mut kinds = std::collections::BTreeSet::new();
    for _ in 0..300 {
        let muts = mutations().new_tree(&mut runner).unwrap().current();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.csv");
        std::fs::write(&p, apply(generic_text().as_bytes(), &muts)).unwrap();
        match generic::read(&p, &ReadOptions::repairing()) {
            Ok(_) => ok[0] += 1,
            Err(e) => {
                kinds.insert(
                    format!("{e:?}")
                        .split([' ', '{', '('])
                        .next()
                        .unwrap_or("")
                        .to_string(),
                );
            }
        }
        let p = dir.path().join("m.mat");
        std::fs::write(&p, apply(&mat_bytes(0), &muts)).unwrap();
        match pyshoe::read(&p, &ReadOptions::repairing()) {
            Ok(_) => ok[1] += 1,
            Err(e) => {
                kinds.insert(
                    format!("{e:?}")
                        .split([' ', '{', '('])
                        .next()
                        .unwrap_or("")
                        .to_string(),
                );
            }
        }
    }
    assert!(ok[0] > 10 && ok[1] > 10, "too few mutated inputs read: {ok:?}");
    for k in ["Parse", "NonFinite", "ColumnCount", "Mat", "MatTruncated"] {
        assert!(kinds.contains(k), "no {k} error among {kinds:?}");
    }
}
