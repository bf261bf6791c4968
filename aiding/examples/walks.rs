//! The shared recorded walks (`../shared/data`) with each sensor's committed setting
//! (`estim_aiding::setups`), and with any of its values overridden — the sweep behind
//! the sensitivity figures of the README.
//!
//! ```text
//! cargo run --release -p estim-aiding --example walks                     # committed settings
//! cargo run --release -p estim-aiding --example walks -- pf=0.004,0.007,0.01 reach=0.2,0.25
//! cargo run --release -p estim-aiding --example walks -- only=pyshoe quiet=1 kappa=2,3,5
//! cargo run --release -p estim-aiding --example walks -- only=py-14 trace=1   # stance phases
//! cargo run --release -p estim-aiding --example walks -- only=dualfoot profile=1
//! ```
//! Every `KEY=v1,v2,…` is swept (the Cartesian product of all lists); keys (angles in
//! degrees): detector `sa sg w gmin gmax kappa pf reach rate det` (det=0: the fixed SHOE
//! at γ_min), filter `qa qg p0ba p0bg p0tilt p0yaw zupt zscale zaru zarumax gate recov
//! align lat`; `only=` picks walks by name (`openshoe`, `xio`, `pyshoe`, `py-48`,
//! `dualfoot`, …). One line per walk (`end` % for closed loops, `rmse` m against truth)
//! and a `==` summary line per setting. The truth is used for scoring only.

use std::collections::BTreeMap;
use std::path::PathBuf;

use estim_aiding::detector::{AdaptiveShoeParams, Shoe};
use estim_aiding::metrics::{closure_error, horizontal_path, rmse_start_aligned, Horizontal};
use estim_aiding::navigator::{BoxedDetector, NavigatorConfig, PedestrianNavigator};
use estim_aiding::setups::{self, SensorSetup};
use estim_models::GeodeticPosition;
use estim_sensors::logs::{dualfoot, openshoe, pyshoe, xio, ReadOptions};
use estim_sensors::ImuLog;
use nalgebra::Vector3;

struct Walk {
    name: &'static str,
    sensor: &'static str,
    log: ImuLog,
    truth: Option<Vec<Horizontal>>,
}

fn data(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data")).join(rel)
}

fn load(only: &str) -> Vec<Walk> {
    let mut w = Vec::new();
    if !data("").is_dir() {
        eprintln!("SKIP: no shared data at {}", data("").display());
        return w;
    }
    let want = |s: &str| only.is_empty() || only.split(',').any(|o| s.contains(o));
    if want("openshoe") {
        let r = openshoe::read(
            data("openshoe-adis16367-820hz/OpenShoeDataSet.txt"),
            &ReadOptions::default(),
        )
        .unwrap();
        w.push(Walk {
            name: "openshoe",
            sensor: "openshoe",
            log: r.imu,
            truth: None,
        });
    }
    for (n, f) in [("xio-short", "short_walk.csv"), ("xio-long", "long_walk.csv")] {
        if want(n) {
            let r = xio::read(data(&format!("xio-ngimu-400hz/{f}")), &ReadOptions::repairing()).unwrap();
            let mut log = r.imu;
            log.z_up_to_z_down().unwrap();
            w.push(Walk {
                name: n,
                sensor: "xio",
                log,
                truth: None,
            });
        }
    }
    for (n, f) in [
        ("py-48-35", "2017-11-22-11-48-35"),
        ("py-14-52", "2017-11-27-11-14-52"),
        ("py-22-01", "2018-02-09-11-22-01"),
    ] {
        if want(n) || want("pyshoe") {
            let r = pyshoe::read(
                data(&format!("pyshoe-vicon-200hz/{f}.mat")),
                &ReadOptions::default(),
            )
            .unwrap();
            let tr = r.truth.unwrap();
            let gt: Vec<Horizontal> = tr.p.iter().map(|p| [p.x, p.y]).collect();
            let zpath: f64 = tr.p.windows(2).map(|w| (w[1].z - w[0].z).abs()).sum();
            let zr =
                tr.p.iter()
                    .map(|p| p.z)
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
                        (a.min(z), b.max(z))
                    });
            eprintln!(
                "{n}: truth horizontal path {:.1} m, vertical path {zpath:.1} m, z range {:.2}..{:.2}",
                horizontal_path(&gt),
                zr.0,
                zr.1
            );
            w.push(Walk {
                name: n,
                sensor: "pyshoe",
                log: r.imu,
                truth: Some(gt),
            });
        }
    }
    if want("dualfoot") {
        let gt = data("dualfoot-mocap-60hz/positionGt.csv");
        let r = dualfoot::read(
            data("dualfoot-mocap-60hz/imuMeasLeft.csv"),
            Some(gt.as_path()),
            dualfoot::Foot::Left,
            &ReadOptions::default(),
        )
        .unwrap();
        let gt = r.truth.unwrap().p.iter().map(|p| [p.x, p.y]).collect();
        w.push(Walk {
            name: "dualfoot",
            sensor: "dualfoot",
            log: r.imu,
            truth: Some(gt),
        });
    }
    w
}

type Knobs = BTreeMap<String, f64>;

/// The committed setting of a sensor (`estim_aiding::setups`).
fn setup(sensor: &str) -> SensorSetup {
    match sensor {
        "openshoe" => setups::openshoe_adis16367(),
        "xio" => setups::xio_ngimu(),
        "pyshoe" => setups::pyshoe_microstrain(),
        _ => setups::dualfoot_mocap(),
    }
}

/// The knobs of a sensor, read from its committed setting (degrees for angles; 0 or
/// 1e30 for "off"), so that an override changes exactly one value of it.
fn base(sensor: &str) -> Knobs {
    let st = setup(sensor);
    let d = &st.detector;
    let i = &st.initial;
    let deg = |x: f64| x.to_degrees();
    let mut k = Knobs::new();
    for (n, v) in [
        ("det", 1.0),
        ("sa", d.sigma_a),
        ("sg", deg(d.sigma_g)),
        ("w", d.window as f64),
        ("gmin", d.gamma_min),
        ("gmax", d.gamma_max),
        ("kappa", d.kappa),
        ("pf", d.peak_fraction),
        ("reach", d.reach),
        ("rate", st.sample_rate_hz),
        ("qa", st.accel_sigma_per_sample),
        ("qg", deg(st.gyro_sigma_per_sample)),
        ("p0ba", i.accel_bias),
        ("p0bg", deg(i.gyro_bias)),
        ("p0tilt", deg(i.tilt)),
        ("p0yaw", deg(i.yaw)),
        ("zupt", st.zupt_sigma),
        ("zscale", 0.0),
        ("zaru", st.zaru_sigma.map_or(0.0, deg)),
        ("zarumax", st.zaru_max_statistic.unwrap_or(1e30)),
        ("gate", st.gate_probability),
        ("recov", st.max_recovery_position_correction),
        ("align", st.alignment_duration),
        ("lat", 45.0),
    ] {
        k.insert(n.to_string(), v);
    }
    k
}

/// The setting of `sensor` with the knobs applied.
fn configured(sensor: &str, k: &Knobs) -> SensorSetup {
    let rad = |x: f64| x.to_radians();
    let mut st = setup(sensor);
    st.sample_rate_hz = k["rate"];
    st.detector = AdaptiveShoeParams {
        sigma_a: k["sa"],
        sigma_g: rad(k["sg"]),
        window: k["w"] as usize,
        gamma_min: k["gmin"],
        gamma_max: k["gmax"],
        kappa: k["kappa"],
        peak_fraction: k["pf"],
        reach: k["reach"],
        sample_rate_hz: k["rate"],
        ..st.detector
    };
    st.accel_sigma_per_sample = k["qa"];
    st.gyro_sigma_per_sample = rad(k["qg"]);
    st.initial.accel_bias = k["p0ba"];
    st.initial.gyro_bias = rad(k["p0bg"]);
    st.initial.tilt = rad(k["p0tilt"]);
    st.initial.yaw = rad(k["p0yaw"]);
    st.zupt_sigma = k["zupt"];
    st.zaru_sigma = (k["zaru"] > 0.0).then(|| rad(k["zaru"]));
    st.zaru_max_statistic = (k["zarumax"] < 1e29).then(|| k["zarumax"]);
    st.gate_probability = k["gate"];
    st.max_recovery_position_correction = k["recov"];
    st.alignment_duration = k["align"];
    st
}

/// The detector of the knobs: the setting's adaptive one, or (`det=0`) the fixed SHOE
/// at γ_min.
fn detector(sensor: &str, k: &Knobs) -> BoxedDetector {
    let st = configured(sensor, k);
    if k["det"] == 0.0 {
        Box::new(st.navigator_config().detector)
    } else {
        st.detector().expect("valid detector knobs")
    }
}

fn config(sensor: &str, k: &Knobs) -> NavigatorConfig {
    let mut c = configured(sensor, k).navigator_config();
    c.zupt_statistic_scale = k["zscale"];
    c
}

struct Score {
    metric: f64,
    line: String,
}

fn run(w: &Walk, k: &Knobs) -> Score {
    let start = GeodeticPosition::from_degrees(k["lat"], 10.0, 0.0);
    let nav = PedestrianNavigator::from_log(config(w.sensor, k), &w.log, start, 0.0);
    let mut nav = match nav {
        Ok(n) => n.with_detector(detector(w.sensor, k)),
        Err(e) => {
            return Score {
                metric: f64::INFINITY,
                line: format!("{:10} build error {e}", w.name),
            }
        }
    };
    let traj = match nav.run_log(&w.log) {
        Ok(t) => t,
        Err(e) => {
            return Score {
                metric: f64::INFINITY,
                line: format!("{:10} run error {e}", w.name),
            }
        }
    };
    let p: Vec<Horizontal> = traj.positions_ned().iter().map(|p| [p.x, p.y]).collect();
    let path = horizontal_path(&p);
    let z = traj.counts("zupt");
    let za = traj.counts("zaru");
    let common = format!(
        "stance {:.3} zupt {}/{}/{} zaru {:?} recov {}",
        traj.stance_fraction(),
        z.0,
        z.1,
        z.2,
        za,
        traj.recoveries()
    );
    match &w.truth {
        Some(gt) => {
            let gt = &gt[traj.skipped.end..];
            let r = rmse_start_aligned(&p, gt, 2.0).unwrap();
            let fit = estim_aiding::metrics::rmse_rigid_fit(&p, gt).unwrap();
            // Similarity scale of the aligned estimate about the start (diagnostic).
            let (mut num, mut den) = (0.0, 0.0);
            for (a, b) in r.aligned.iter().zip(gt) {
                let (ax, ay) = (a[0] - gt[0][0], a[1] - gt[0][1]);
                let (bx, by) = (b[0] - gt[0][0], b[1] - gt[0][1]);
                num += ax * bx + ay * by;
                den += ax * ax + ay * ay;
            }
            let scale = num / den;
            if std::env::var("HEADING").is_ok() {
                // Heading of the aligned estimate against truth, fitted per 10 s segment.
                let n = gt.len();
                let seg = (10.0 * k["rate"]) as usize;
                let mut a = 0;
                let mut out = String::new();
                while a + seg / 2 < n {
                    let b = (a + seg).min(n);
                    let (mut sd, mut sc) = (0.0, 0.0);
                    for i in a..b {
                        let (ex, ey) = (
                            r.aligned[i][0] - r.aligned[a][0],
                            r.aligned[i][1] - r.aligned[a][1],
                        );
                        let (tx, ty) = (gt[i][0] - gt[a][0], gt[i][1] - gt[a][1]);
                        sd += ex * tx + ey * ty;
                        sc += ex * ty - ey * tx;
                    }
                    out += &format!(" {:.1}", sc.atan2(sd).to_degrees());
                    a = b;
                }
                eprintln!("{}: heading offset per 10 s (deg):{out}", w.name);
            }
            Score {
                metric: r.rmse_m,
                line: format!(
                    "{:10} rmse {:.3} m fit {fit:.3} end {:.3} path {:.1}/{:.1} scale {scale:.3} {common}",
                    w.name,
                    r.rmse_m,
                    r.end_error_m,
                    path,
                    horizontal_path(gt)
                ),
            }
        }
        None => {
            let c = closure_error(&p).unwrap();
            let pct = 100.0 * c / path;
            Score {
                metric: pct,
                line: format!(
                    "{:10} end {:.3} % ({c:.3} m of {path:.1} m) {common}",
                    w.name, pct
                ),
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut only = String::new();
    let mut over: Vec<(String, Vec<f64>)> = Vec::new();
    let mut quiet = false;
    for a in &args {
        let (key, val) = a.split_once('=').expect("key=value");
        match key {
            "only" => only = val.to_string(),
            "quiet" => quiet = val == "1",
            _ => over.push((
                key.to_string(),
                val.split(',').map(|v| v.parse().unwrap()).collect(),
            )),
        }
    }
    let walks = load(&only);
    for w in &walks {
        let s = w.log.samples();
        let n = s.iter().take_while(|x| x.t - s[0].t < 1.0).count();
        let m = s[..n].iter().fold(Vector3::zeros(), |a, x| a + x.omega_ib_b) / n as f64;
        let f = s[..n].iter().fold(Vector3::zeros(), |a, x| a + x.f_ib_b) / n as f64;
        let sd = (s[..n]
            .iter()
            .map(|x| (x.omega_ib_b - m).norm_squared())
            .sum::<f64>()
            / n as f64
            / 3.0)
            .sqrt();
        let fsd = (s[..n].iter().map(|x| (x.f_ib_b - f).norm_squared()).sum::<f64>() / n as f64 / 3.0).sqrt();
        eprintln!(
            "{}: first 1 s ({n} samples): mean gyro {:.3?} deg/s, per-axis sd {:.3} deg/s; |f| {:.4}, f sd {:.4} m/s²",
            w.name,
            m.map(f64::to_degrees).as_slice(),
            sd.to_degrees(),
            f.norm(),
            fsd
        );
    }
    if let Some((_, v)) = over.iter().find(|(k, _)| k == "profile") {
        for w in &walks {
            println!("== {}", w.name);
            profile(w, &base(w.sensor), v[0]);
        }
        return;
    }
    if over.iter().any(|(k, _)| k == "trace") {
        for w in &walks {
            let mut k = base(w.sensor);
            for (key, v) in over.iter().filter(|(k, _)| k != "trace") {
                k.insert(key.clone(), v[0]);
            }
            println!("== {}", w.name);
            trace(w, &k);
        }
        return;
    }
    if let Some((_, starts)) = over.iter().find(|(k, _)| k == "split") {
        // Sub-walks: each walk cut to start at t0 (the navigator aligns on the first still
        // window after it), scored like the whole walk.
        for w in &walks {
            let k = base(w.sensor);
            for &t0 in starts {
                let s = w.log.samples();
                let i0 = s.iter().position(|x| x.t - s[0].t >= t0).unwrap_or(s.len());
                if s.len() - i0 < 1000 {
                    continue;
                }
                let sub = Walk {
                    name: w.name,
                    sensor: w.sensor,
                    log: ImuLog::new(s[i0..].to_vec(), "sub-walk").unwrap(),
                    truth: w.truth.as_ref().map(|g| g[i0..].to_vec()),
                };
                println!("[from {t0} s] {}", run(&sub, &k).line);
            }
        }
        return;
    }
    // Cartesian product of the override lists.
    let mut combos: Vec<Vec<(String, f64)>> = vec![Vec::new()];
    for (key, vals) in &over {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                vals.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.clone(), *v));
                    c
                })
            })
            .collect();
    }
    for combo in combos {
        let label: Vec<String> = combo
            .iter()
            .filter(|(k, _)| over.iter().any(|(o, v)| o == k && v.len() > 1))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let mut summary = Vec::new();
        for w in &walks {
            let mut k = base(w.sensor);
            for (key, v) in &combo {
                assert!(k.contains_key(key), "unknown knob {key}");
                k.insert(key.clone(), *v);
            }
            let s = run(w, &k);
            if !quiet {
                println!("[{}] {}", label.join(" "), s.line);
            }
            summary.push(format!("{}={:.3}", w.name, s.metric));
        }
        println!("== [{}] {}", label.join(" "), summary.join(" "));
    }
}

/// Prints a per-interval profile of a walk: truth speed, the SHOE statistic's min and median.
#[allow(dead_code)]
fn profile(w: &Walk, k: &Knobs, every: f64) {
    use estim_aiding::detector::{detect, SlidingDetector};
    let shoe = Shoe::new(k["sa"], k["sg"].to_radians(), 9.81).unwrap();
    let mut det = SlidingDetector::new(shoe, k["w"] as usize, 1.0).unwrap();
    let d = detect(&mut det, w.log.samples()).unwrap();
    let s = w.log.samples();
    let mut i = 0;
    while i < s.len() {
        let t0 = s[i].t;
        let mut j = i;
        while j < s.len() && s[j].t < t0 + every {
            j += 1;
        }
        let mut st: Vec<f64> = d.statistic[i..j].to_vec();
        st.sort_by(f64::total_cmp);
        let gyro_max = s[i..j]
            .iter()
            .map(|x| x.omega_ib_b.norm())
            .fold(0.0, f64::max)
            .to_degrees();
        let truth = w.truth.as_ref().map(|gt| {
            let path: f64 = gt[i..j]
                .windows(2)
                .map(|p| ((p[1][0] - p[0][0]).powi(2) + (p[1][1] - p[0][1]).powi(2)).sqrt())
                .sum();
            path / (s[j - 1].t - t0).max(1e-9)
        });
        println!(
            "{:7.2} s  truth {:5.2} m/s  gyro max {:6.1} deg/s  T min {:9.3e} p10 {:9.3e} p50 {:9.3e} p90 {:9.3e} max {:9.3e}",
            t0,
            truth.unwrap_or(f64::NAN),
            gyro_max,
            st[0],
            st[st.len() / 10],
            st[st.len() / 2],
            st[st.len() * 9 / 10],
            st[st.len() - 1]
        );
        i = j;
    }
}

/// Prints the detected stance phases of a walk with the threshold in force and the truth speed.
fn trace(w: &Walk, k: &Knobs) {
    let mut det = detector(w.sensor, k);
    let s = w.log.samples();
    let mut out = Vec::new();
    for x in s {
        if let Some(d) = det.push(x).unwrap() {
            out.push((d, det.threshold()));
        }
    }
    let thr = det.threshold();
    out.extend(det.flush().into_iter().map(|d| (d, thr)));
    let speed = |i: usize| -> f64 {
        w.truth.as_ref().map_or(f64::NAN, |gt| {
            let a = gt[i.saturating_sub(2)];
            let b = gt[(i + 2).min(gt.len() - 1)];
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
                / (s[(i + 2).min(s.len() - 1)].t - s[i.saturating_sub(2)].t)
        })
    };
    let mut i = 0;
    let mut last_end = 0usize;
    while i < out.len() {
        if out[i].0.stance {
            let a = i;
            while i < out.len() && out[i].0.stance {
                i += 1;
            }
            let tmin = out[a..i]
                .iter()
                .map(|o| o.0.statistic)
                .fold(f64::INFINITY, f64::min);
            let vmax = (a..i).map(speed).fold(0.0, f64::max);
            let vmean = (a..i).map(speed).sum::<f64>() / (i - a) as f64;
            // The truth minimum speed in the motion gap before.
            let gap_vmin = (last_end..a).map(speed).fold(f64::INFINITY, f64::min);
            println!(
                "{:7.3}-{:7.3} s ({:3} smp) Tmin {:9.3e} thr {:9.3e}..{:9.3e} truth v mean {:.3} max {:.3} | gap before {:.3} s, min v {:.3}",
                out[a].0.t,
                out[i - 1].0.t,
                i - a,
                tmin,
                out[a].1,
                out[i - 1].1,
                vmean,
                vmax,
                out[a].0.t - out[last_end.min(out.len() - 1)].0.t,
                gap_vmin
            );
            last_end = i - 1;
        } else {
            i += 1;
        }
    }
}
