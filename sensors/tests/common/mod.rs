//! Shared test helpers: the shared-data location (with skip), temp files, a minimal
//! MAT v5 writer for synthetic and corrupted PyShoe files.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `../../shared/data` beside the crate (CI lays a copy of shared/ next to the clone).
pub fn data_dir() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
    p.is_dir().then_some(p)
}

/// The path of a shared data file, or `None` after printing why the test is skipped.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    match data_dir().map(|d| d.join(rel)) {
        Some(p) if p.is_file() => Some(p),
        _ => {
            eprintln!(
                "SKIP: shared data file {rel} not found under {}/../../shared/data",
                env!("CARGO_MANIFEST_DIR")
            );
            None
        }
    }
}

/// Writes `text` to `name` inside `dir` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Replaces line `line` (1-based) of `text` by `new`.
pub fn replace_line(text: &str, line: usize, new: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[line - 1] = new.to_string();
    lines.join("\n") + "\n"
}

/// Line `line` (1-based) of `text`.
pub fn line_of(text: &str, line: usize) -> String {
    text.lines().nth(line - 1).unwrap().to_string()
}

/// The first `n` lines of `text`.
pub fn head(text: &str, n: usize) -> String {
    text.lines().take(n).collect::<Vec<_>>().join("\n") + "\n"
}

/// Replaces field `col` (1-based) of line `line` (1-based).
pub fn replace_field(text: &str, line: usize, col: usize, new: &str) -> String {
    let l = line_of(text, line);
    let mut f: Vec<&str> = l.split(',').collect();
    f[col - 1] = new;
    replace_line(text, line, &f.join(","))
}

/// Swaps lines `a` and `b` (1-based).
pub fn swap_lines(text: &str, a: usize, b: usize) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines.swap(a - 1, b - 1);
    lines.join("\n") + "\n"
}

/// A MAT v5 variable to write: column-major data of `rows` × `cols`.
pub enum MatVar<'a> {
    Double {
        name: &'a str,
        rows: usize,
        cols: usize,
        data: &'a [f64],
    },
    Int64 {
        name: &'a str,
        rows: usize,
        cols: usize,
        data: &'a [i64],
    },
}

fn tag(out: &mut Vec<u8>, ty: u32, n: usize) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(n as u32).to_le_bytes());
}

fn pad8(out: &mut Vec<u8>) {
    while out.len() % 8 != 0 {
        out.push(0);
    }
}

/// A little-endian, uncompressed MAT v5 file (MathWorks "MAT-File Format": 128-byte
/// header, then one miMATRIX element per variable with array-flags, dimensions, name and
/// real-part sub-elements).
pub fn write_mat(vars: &[MatVar]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut text = b"MATLAB 5.0 MAT-file, written by estim-sensors tests".to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for v in vars {
        let (name, rows, cols, class, data_type, payload): (&str, usize, usize, u32, u32, Vec<u8>) = match v {
            MatVar::Double {
                name,
                rows,
                cols,
                data,
            } => (
                name,
                *rows,
                *cols,
                6,
                9,
                data.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
            MatVar::Int64 {
                name,
                rows,
                cols,
                data,
            } => (
                name,
                *rows,
                *cols,
                14,
                12,
                data.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
        };
        let mut body = Vec::new();
        tag(&mut body, 6, 8); // miUINT32 array flags
        body.extend_from_slice(&class.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        tag(&mut body, 5, 8); // miINT32 dimensions
        body.extend_from_slice(&(rows as i32).to_le_bytes());
        body.extend_from_slice(&(cols as i32).to_le_bytes());
        tag(&mut body, 1, name.len()); // miINT8 name
        body.extend_from_slice(name.as_bytes());
        pad8(&mut body);
        tag(&mut body, data_type, payload.len());
        body.extend_from_slice(&payload);
        pad8(&mut body);
        tag(&mut out, 14, body.len());
        out.extend_from_slice(&body);
    }
    out
}

/// A synthetic PyShoe-like trial: `n` samples at 200 Hz, at rest with z down.
pub struct PyShoeData {
    pub imu: Vec<f64>, // n × 6 column-major
    pub ts: Vec<f64>,
    pub gt: Vec<f64>, // n × 3 column-major
    pub zv: Vec<i64>,
    pub n: usize,
}

impl PyShoeData {
    pub fn new(n: usize) -> Self {
        let mut imu = vec![0.0; n * 6];
        let mut gt = vec![0.0; n * 3];
        for r in 0..n {
            let s = r as f64;
            imu[r] = 0.01 * (s * 0.3).sin(); // acc x
            imu[n + r] = -0.02; // acc y
            imu[2 * n + r] = -9.80 + 0.001 * s; // acc z (down)
            imu[3 * n + r] = 0.001 * s; // gyro x
            imu[4 * n + r] = -0.002; // gyro y
            imu[5 * n + r] = 0.0005 * (s * 0.1).cos(); // gyro z
            gt[r] = 0.01 * s;
            gt[n + r] = -0.5;
            gt[2 * n + r] = 0.1;
        }
        Self {
            imu,
            ts: (0..n).map(|r| 0.005 + r as f64 * 0.005).collect(),
            gt,
            zv: (0..n).map(|r| i64::from(r % 10 < 6)).collect(),
            n,
        }
    }

    pub fn bytes(&self) -> Vec<u8> {
        let best = [0.029];
        write_mat(&[
            MatVar::Int64 {
                name: "zv_vicon_opt",
                rows: 1,
                cols: self.n,
                data: &self.zv,
            },
            MatVar::Double {
                name: "gt",
                rows: self.n,
                cols: 3,
                data: &self.gt,
            },
            MatVar::Double {
                name: "ts",
                rows: 1,
                cols: self.n,
                data: &self.ts,
            },
            MatVar::Double {
                name: "imu",
                rows: self.n,
                cols: 6,
                data: &self.imu,
            },
            MatVar::Double {
                name: "best_error",
                rows: 1,
                cols: 1,
                data: &best,
            },
        ])
    }
}

/// The MAT file `bytes` (as [`write_mat`] writes it, or a real uncompressed file) with
/// the top-level elements `which(k)` re-encoded as `miCOMPRESSED` (zlib) elements, as
/// MATLAB ≥ 7 writes them: the compressed data are the element's tag and body.
pub fn compress_elements(bytes: &[u8], which: impl Fn(usize) -> bool) -> Vec<u8> {
    use std::io::Write;
    // Also used on mutated files: whatever the tags say, nothing here may panic.
    let Some(head) = bytes.get(..128) else {
        return bytes.to_vec();
    };
    let mut out = head.to_vec();
    let mut pos = 128;
    let mut k = 0;
    while pos + 8 <= bytes.len() {
        let n = u32::from_le_bytes(bytes[pos + 4..pos + 8].try_into().unwrap()) as usize;
        let end = pos.saturating_add(8).saturating_add(n).min(bytes.len());
        let element = &bytes[pos..end];
        if which(k) {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            z.write_all(element).unwrap();
            let z = z.finish().unwrap();
            tag(&mut out, 15, z.len());
            out.extend_from_slice(&z);
        } else {
            out.extend_from_slice(element);
        }
        pos = end;
        k += 1;
    }
    out
}
