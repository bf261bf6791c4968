//! A decompression bomb: a PyShoe `.mat` file of about 1.5 MB whose compressed `imu`
//! element inflates to 1.5 GiB (a valid 12 × 6 double matrix followed by zeros, a valid
//! zlib stream with its checksum, as in the 1.46 MB → 1.5 GB file). The reader
//! must refuse it promptly with a typed error, without inflating it: the cap follows
//! from the matrix's declared size, so neither the time nor the memory it takes grows
//! with the bomb. (Alone in its test binary so that the peak-memory reading is its own.)

mod common;

use std::time::Instant;

use common::PyShoeData;
use estim_sensors::logs::{pyshoe, LogError, Position, ReadOptions};
use flate2::{Compress, Compression, FlushCompress};

const MIB: usize = 1 << 20;
const BOMB_MIB: usize = 1536;

/// Raw-deflates `data` and ends with a full flush (byte-aligned, dictionary reset), so
/// that the output can be repeated or followed by other such pieces; with `finish` the
/// final block instead.
fn deflate_piece(data: &[u8], finish: bool) -> Vec<u8> {
    let mut c = Compress::new(Compression::best(), false);
    let mut out = Vec::new();
    let flush = if finish {
        FlushCompress::Finish
    } else {
        FlushCompress::Full
    };
    loop {
        out.reserve(64 * 1024);
        let consumed = c.total_in() as usize;
        let status = c.compress_vec(&data[consumed..], &mut out, flush).unwrap();
        // Done when all input is in and the flush did not run out of output space.
        let all_in = c.total_in() as usize == data.len();
        let flushed = if finish {
            status == flate2::Status::StreamEnd
        } else {
            out.len() < out.capacity()
        };
        if all_in && flushed {
            break;
        }
    }
    out
}

/// Adler-32 of `prefix` followed by `zeros` zero bytes (RFC 1950).
fn adler32(prefix: &[u8], zeros: u64) -> u32 {
    const M: u64 = 65521;
    let (mut a, mut b) = (1u64, 0u64);
    for &x in prefix {
        a = (a + u64::from(x)) % M;
        b = (b + a) % M;
    }
    // Zeros leave a unchanged and add a to b once per byte.
    b = (b + a * (zeros % M)) % M;
    ((b << 16) | a) as u32
}

/// A zlib stream of `prefix` then `zero_mib` MiB of zeros, built from repeated pieces
/// (no need to compress the zeros more than once).
fn zlib_bomb(prefix: &[u8], zero_mib: usize) -> Vec<u8> {
    let mut z = vec![0x78, 0x01];
    z.extend(deflate_piece(prefix, false));
    let block = deflate_piece(&vec![0u8; MIB], false);
    for _ in 0..zero_mib {
        z.extend_from_slice(&block);
    }
    z.extend(deflate_piece(&[], true));
    z.extend_from_slice(&adler32(prefix, (zero_mib * MIB) as u64).to_be_bytes());
    z
}

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn a_decompression_bomb_is_refused_promptly_without_inflating_it() {
    let d = PyShoeData::new(12);
    let plain = d.bytes();
    // Top-level elements: zv_vicon_opt, gt, ts, imu, best_error; replace imu.
    let mut spans = Vec::new();
    let mut pos = 128;
    while pos < plain.len() {
        let n = u32::from_le_bytes(plain[pos + 4..pos + 8].try_into().unwrap()) as usize;
        spans.push(pos..pos + 8 + n);
        pos += 8 + n;
    }
    let imu = spans[3].clone();
    let zlib = zlib_bomb(&plain[imu.clone()], BOMB_MIB);
    // The stream is a valid zlib stream of the matrix and 1.5 GiB of zeros: check its
    // head and its length inflating a bounded amount only.
    let mut bomb = plain[..imu.start].to_vec();
    bomb.extend_from_slice(&15u32.to_le_bytes());
    bomb.extend_from_slice(&(zlib.len() as u32).to_le_bytes());
    bomb.extend_from_slice(&zlib);
    bomb.extend_from_slice(&plain[imu.end..]);
    assert!(bomb.len() < 2 * MIB, "{} bytes", bomb.len());
    eprintln!(
        "bomb: {} bytes inflating to {} bytes",
        bomb.len(),
        imu.len() + BOMB_MIB * MIB
    );
    {
        use std::io::Read;
        let mut head = vec![0u8; imu.len() + 4 * MIB];
        flate2::read::ZlibDecoder::new(&zlib[..])
            .read_exact(&mut head)
            .unwrap();
        assert_eq!(&head[..imu.len()], &plain[imu.clone()]);
        assert!(head[imu.len()..].iter().all(|&x| x == 0));
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bomb.mat");
    std::fs::write(&p, &bomb).unwrap();

    let before = peak_rss_kib();
    let start = Instant::now();
    let result = pyshoe::read(&p, &ReadOptions::default());
    let elapsed = start.elapsed();
    let after = peak_rss_kib();
    match result {
        Err(LogError::MatInflation { location, limit }) => {
            assert_eq!(location.path, p);
            match location.position {
                Position::Mat {
                    variable,
                    offset,
                    inflated,
                } => {
                    assert_eq!(variable.as_deref(), Some("imu"));
                    assert_eq!(offset, imu.start as u64);
                    assert_eq!(inflated, Some(imu.len() as u64));
                }
                other => panic!("{other:?}"),
            }
            assert_eq!(limit, imu.len() as u64 + 7);
        }
        other => panic!("{other:?}"),
    }
    // Inflating 1.5 GiB takes seconds even optimised; refusing it takes milliseconds.
    assert!(elapsed.as_secs_f64() < 1.0, "took {elapsed:?}");
    if let (Some(b), Some(a)) = (before, after) {
        let grown_mib = (a.saturating_sub(b)) as f64 / 1024.0;
        eprintln!(
            "bomb: {} bytes, refused in {elapsed:?}, peak RSS grew {grown_mib:.1} MiB",
            bomb.len()
        );
        assert!(grown_mib < 32.0, "peak RSS grew by {grown_mib} MiB");
    }
}
