//! A reader of the part of the MATLAB level-5 MAT-file format that numeric logs use:
//! real and complex numeric matrices, stored plainly (`miMATRIX`) or zlib-compressed
//! (`miCOMPRESSED`, MATLAB ≥ 7's default), little- or big-endian. Cells, structures,
//! objects, character and sparse arrays are listed by name, class and size but their
//! contents are not read.
//!
//! Format (MathWorks, "MAT-File Format", level 5): a 128-byte header — 116 bytes of
//! text, an 8-byte subsystem offset, the version 0x0100 and the endian indicator `IM`
//! (written as the 16-bit value `MI`, so a little-endian file shows `IM`) — then data
//! elements, each an 8-byte tag (data type u32, byte count u32; or the "small data
//! element" form: byte count in the upper 16 bits of the first word, ≤ 4 bytes of data in
//! the second) followed by the data, padded to a multiple of 8 bytes (compressed
//! elements are not padded). A matrix element holds, in order, the array flags
//! (`miUINT32`, class and complex flag), the dimensions (`miINT32`, ≥ 2 of them), the
//! name (`miINT8`), the real part and, if complex, the imaginary part. A numeric part may
//! be stored in a smaller type than its class (MATLAB compresses a double matrix of small
//! integers as `miUINT8`).
//!
//! The file cannot crash the reader and cannot make it allocate more than its declared
//! sizes allow:
//! - every size is checked against what is left of its enclosing element before anything
//!   is read or allocated, and the element count of a matrix (the product of its
//!   dimensions) and its byte size are computed with checked arithmetic;
//! - a part's byte count must equal its element count × the size of its data type;
//! - a compressed element is inflated incrementally, only as far as the variable's
//!   declared matrix reaches: its inner tag may declare no more than the header read so
//!   far plus the data parts that the declared dimensions and class allow, and a stream
//!   that inflates beyond that is refused ([`LogError::MatInflation`]); variables the
//!   caller does not want are not inflated past their header at all;
//! - a part's byte count must fit in what is left of its element before its data are
//!   read, and data are converted to `f64` as they arrive (a compressed part's buffer
//!   grows with the data actually inflated, not with what a tag claims);
//! - the data read from one file, as `f64`, may not exceed [`MAX_DATA_BYTES`].
//!
//! Every error names the file, the byte offset (for a compressed element: the offset of
//! its tag in the file and the offset inside its inflated data) and, once its name has
//! been read, the variable.

use std::io::Read;
use std::path::Path;

use flate2::read::ZlibDecoder;

use super::error::{Location, LogError};

/// At most this many bytes of data (as `f64`, 8 bytes an element) are read from one file
/// (1 GiB: a 200 Hz six-axis log in doubles fills it after about 30 hours).
pub const MAX_DATA_BYTES: u64 = 1 << 30;

const HEADER_BYTES: usize = 128;
const MI_INT8: u32 = 1;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// More dimensions than this is not a log (MATLAB allows more; no reader here needs them).
const MAX_DIMS: u64 = 32;
/// MATLAB names have at most 63 characters; generous, still small.
const MAX_NAME_BYTES: u64 = 4096;
/// Bytes converted per read.
const CHUNK_ELEMENTS: usize = 8192;

/// The class of a MAT array (the `mxCLASS` code of its array flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Class {
    /// A numeric class (double, single, or an integer class).
    Numeric(&'static str),
    /// Cell, structure, object, character, sparse or another non-numeric class.
    Other(&'static str),
}

impl Class {
    fn from_code(code: u32) -> Self {
        match code {
            1 => Self::Other("cell"),
            2 => Self::Other("struct"),
            3 => Self::Other("object"),
            4 => Self::Other("char"),
            5 => Self::Other("sparse"),
            6 => Self::Numeric("double"),
            7 => Self::Numeric("single"),
            8 => Self::Numeric("int8"),
            9 => Self::Numeric("uint8"),
            10 => Self::Numeric("int16"),
            11 => Self::Numeric("uint16"),
            12 => Self::Numeric("int32"),
            13 => Self::Numeric("uint32"),
            14 => Self::Numeric("int64"),
            15 => Self::Numeric("uint64"),
            _ => Self::Other("unknown class"),
        }
    }

    /// The class name as MATLAB spells it.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Numeric(n) | Self::Other(n) => n,
        }
    }
}

/// The header of a matrix: what a caller sees to decide whether to read its data.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Header {
    /// The variable name.
    pub name: String,
    /// Its class.
    pub class: Class,
    /// True when it has an imaginary part.
    pub complex: bool,
    /// Its dimensions (≥ 2).
    pub dims: Vec<usize>,
    /// Product of the dimensions (checked: it fits a `u64` and a `usize`).
    pub numel: usize,
    /// File offset of the variable's top-level tag.
    pub offset: u64,
}

/// A variable: its header and, when it was wanted and is real and numeric, its data in
/// column-major order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Variable {
    /// Name, class, size, where it is.
    pub header: Header,
    /// The real data, if read.
    pub data: Option<Vec<f64>>,
}

/// A numeric MAT data type: its size in bytes and how to decode one value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DataType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
    I64,
    U64,
}

impl DataType {
    fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            1 => Self::I8,
            2 => Self::U8,
            3 => Self::I16,
            4 => Self::U16,
            5 => Self::I32,
            6 => Self::U32,
            7 => Self::F32,
            9 => Self::F64,
            12 => Self::I64,
            13 => Self::U64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 | Self::I64 | Self::U64 => 8,
        }
    }

    /// Decodes one value from exactly `size()` bytes.
    fn decode(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                for (d, s) in a.iter_mut().zip(b) {
                    *d = *s;
                }
                if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }
            }};
        }
        match self {
            Self::I8 => f64::from(get!(i8, 1)),
            Self::U8 => f64::from(get!(u8, 1)),
            Self::I16 => f64::from(get!(i16, 2)),
            Self::U16 => f64::from(get!(u16, 2)),
            Self::I32 => f64::from(get!(i32, 4)),
            Self::U32 => f64::from(get!(u32, 4)),
            Self::F32 => f64::from(get!(f32, 4)),
            Self::F64 => get!(f64, 8),
            // Integers beyond 2^53 round to the nearest double, as in MATLAB's double().
            Self::I64 => get!(i64, 8) as f64,
            Self::U64 => get!(u64, 8) as f64,
        }
    }
}

/// Where a problem is, before it becomes a [`Location`].
struct Where<'a> {
    path: &'a Path,
    /// File offset of the top-level element's tag.
    tag_offset: u64,
    /// Whether the element is compressed (offsets then count inflated bytes).
    compressed: bool,
    /// Variable name, once read.
    variable: Option<String>,
}

impl Where<'_> {
    /// The location of `offset`: a file offset in a plain element, an offset into the
    /// inflated data in a compressed one.
    fn at(&self, offset: u64) -> Location {
        let variable = self.variable.as_deref();
        if self.compressed {
            Location::mat(self.path, variable, self.tag_offset, Some(offset))
        } else {
            Location::mat(self.path, variable, offset, None)
        }
    }

    fn error(&self, offset: u64, message: impl Into<String>) -> LogError {
        LogError::Mat {
            location: self.at(offset),
            message: message.into(),
        }
    }
}

/// A byte stream with a position and an end it may not read past: the body of one
/// matrix element, plain or inflating. Offsets reported are `base + pos`.
struct Stream<R: Read> {
    inner: R,
    pos: u64,
    end: u64,
    base: u64,
    little: bool,
}

/// A tag read from a stream.
struct Tag {
    ty: u32,
    bytes: u64,
    /// The data of a small data element (≤ 4 bytes, in the tag's second word).
    small: Option<[u8; 4]>,
    /// Offset of the tag (file or inflated, as [`Where::at`] takes it).
    at: u64,
}

impl<R: Read> Stream<R> {
    fn remaining(&self) -> u64 {
        self.end.saturating_sub(self.pos)
    }

    fn offset(&self) -> u64 {
        self.base.saturating_add(self.pos)
    }

    /// Reads exactly `buf.len()` bytes, within `end`.
    fn read_exact(&mut self, buf: &mut [u8], w: &Where) -> Result<(), LogError> {
        let n = buf.len() as u64;
        if n > self.remaining() {
            return Err(w.error(
                self.offset(),
                format!(
                    "{n} bytes needed but the enclosing element has only {} left",
                    self.remaining()
                ),
            ));
        }
        let mut filled = 0;
        while filled < buf.len() {
            let Some(rest) = buf.get_mut(filled..) else { break };
            let at = self.offset().saturating_add(filled as u64);
            match self.inner.read(rest) {
                Ok(0) => {
                    return Err(w.error(
                        at,
                        if w.compressed {
                            "the compressed data end inside the matrix"
                        } else {
                            "the element ends early"
                        },
                    ))
                }
                Ok(k) => filled += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(w.error(at, format!("corrupt compressed data: {e}"))),
            }
        }
        self.pos = self.pos.saturating_add(n);
        Ok(())
    }

    fn u32(&mut self, w: &Where) -> Result<u32, LogError> {
        let mut b = [0u8; 4];
        self.read_exact(&mut b, w)?;
        Ok(word(b, self.little))
    }

    /// Skips `n` bytes (reading them: an inflating stream cannot seek).
    fn skip(&mut self, n: u64, w: &Where) -> Result<(), LogError> {
        let mut left = n;
        let mut buf = [0u8; 4096];
        while left > 0 {
            let k = usize::try_from(left.min(buf.len() as u64)).unwrap_or(buf.len());
            let Some(part) = buf.get_mut(..k) else { break };
            self.read_exact(part, w)?;
            left -= k as u64;
        }
        Ok(())
    }

    fn tag(&mut self, w: &Where) -> Result<Tag, LogError> {
        let at = self.offset();
        let first = self.u32(w)?;
        let mut second = [0u8; 4];
        self.read_exact(&mut second, w)?;
        if first >> 16 != 0 {
            let bytes = u64::from(first >> 16);
            if bytes > 4 {
                return Err(w.error(
                    at,
                    format!("a small data element declares {bytes} bytes (at most 4 fit)"),
                ));
            }
            Ok(Tag {
                ty: first & 0xffff,
                bytes,
                small: Some(second),
                at,
            })
        } else {
            Ok(Tag {
                ty: first,
                bytes: u64::from(word(second, self.little)),
                small: None,
                at,
            })
        }
    }

    /// The data of a header sub-element of at most `max` bytes, padding skipped.
    fn header_data(&mut self, tag: &Tag, max: u64, what: &str, w: &Where) -> Result<Vec<u8>, LogError> {
        if tag.bytes > max {
            return Err(w.error(
                tag.at,
                format!("{what} declares {} bytes, more than the {max} allowed", tag.bytes),
            ));
        }
        let len = usize::try_from(tag.bytes).unwrap_or(0);
        if let Some(s) = tag.small {
            return Ok(s.get(..len).map(<[u8]>::to_vec).unwrap_or_default());
        }
        let mut v = vec![0u8; len];
        self.read_exact(&mut v, w)?;
        self.skip(padding(tag.bytes), w)?;
        Ok(v)
    }
}

fn word(b: [u8; 4], little: bool) -> u32 {
    if little {
        u32::from_le_bytes(b)
    } else {
        u32::from_be_bytes(b)
    }
}

/// Bytes of padding after `n` data bytes (to a multiple of 8).
fn padding(n: u64) -> u64 {
    (8 - n % 8) % 8
}

/// `n` rounded up to a multiple of 8 (saturating).
fn padded(n: u64) -> u64 {
    n.saturating_add(padding(n))
}

/// Reads the variables of a MAT file held in `bytes`. `want(header)` says whether a
/// real numeric variable's data are to be read; other variables are listed with their
/// header only. Two variables of one name are an error.
pub(crate) fn read_variables(
    bytes: &[u8],
    path: &Path,
    want: &dyn Fn(&Header) -> bool,
) -> Result<Vec<Variable>, LogError> {
    let little = check_header(bytes, path)?;
    let mut variables: Vec<Variable> = Vec::new();
    let mut pos = HEADER_BYTES;
    let mut element = 0usize;
    let mut budget = MAX_DATA_BYTES;
    while pos < bytes.len() {
        let tag_offset = pos as u64;
        let available = (bytes.len() - pos) as u64;
        let truncated = |needed: u64| LogError::MatTruncated {
            location: Location::mat(path, None, tag_offset, None),
            element,
            needed,
            available,
        };
        let (Some(first), Some(second)) = (
            word_at(bytes, pos, little),
            word_at(bytes, pos.saturating_add(4), little),
        ) else {
            return Err(truncated(8));
        };
        if first >> 16 != 0 {
            // A small data element at the top level holds no variable.
            pos = pos.saturating_add(8);
            element += 1;
            continue;
        }
        let n = u64::from(second);
        let total = 8 + n;
        if total > available {
            return Err(truncated(total));
        }
        let body_start = pos.saturating_add(8);
        let body_end = body_start.saturating_add(usize::try_from(n).unwrap_or(usize::MAX));
        let body = bytes.get(body_start..body_end).unwrap_or(&[]);
        let w = Where {
            path,
            tag_offset,
            compressed: first == MI_COMPRESSED,
            variable: None,
        };
        let variable = match first {
            MI_MATRIX => {
                let mut s = Stream {
                    inner: body,
                    pos: 0,
                    end: n,
                    base: tag_offset + 8,
                    little,
                };
                Some(read_matrix(&mut s, w, want, &mut budget)?)
            }
            MI_COMPRESSED => Some(read_compressed(body, w, little, want, &mut budget)?),
            // Any other top-level element holds no variable.
            _ => None,
        };
        if let Some(v) = variable {
            if let Some(earlier) = variables.iter().find(|u| u.header.name == v.header.name) {
                return Err(LogError::Mat {
                    location: Location::mat(path, Some(&v.header.name), v.header.offset, None),
                    message: format!(
                        "variable `{}` appears twice (first at byte {})",
                        v.header.name, earlier.header.offset
                    ),
                });
            }
            variables.push(v);
        }
        let next = if first == MI_COMPRESSED {
            total
        } else {
            padded(n).saturating_add(8)
        };
        pos = pos.saturating_add(usize::try_from(next.min(available)).unwrap_or(usize::MAX));
        element += 1;
    }
    Ok(variables)
}

fn word_at(bytes: &[u8], pos: usize, little: bool) -> Option<u32> {
    let b: [u8; 4] = bytes.get(pos..pos.checked_add(4)?)?.try_into().ok()?;
    Some(word(b, little))
}

/// Checks the 128-byte header; returns whether the file is little-endian.
fn check_header(bytes: &[u8], path: &Path) -> Result<bool, LogError> {
    let Some(header) = bytes.get(..HEADER_BYTES) else {
        return Err(LogError::Mat {
            location: Location::mat(path, None, 0, None),
            message: format!("{} bytes is shorter than the 128-byte MAT v5 header", bytes.len()),
        });
    };
    let little = match header.get(126..128) {
        Some(b"IM") => true,
        Some(b"MI") => false,
        _ => {
            let message = if header.starts_with(b"MATLAB 7.3") {
                "a MAT v7.3 file (HDF5) is not supported; save it with -v7 or -v6"
            } else {
                "no MAT v5 endian indicator (`IM` / `MI`) at bytes 126–127"
            };
            return Err(LogError::Mat {
                location: Location::mat(path, None, 126, None),
                message: message.to_string(),
            });
        }
    };
    let version = match header.get(124..126) {
        Some(&[a, b]) if little => u16::from_le_bytes([a, b]),
        Some(&[a, b]) => u16::from_be_bytes([a, b]),
        _ => 0,
    };
    if version != 0x0100 {
        return Err(LogError::Mat {
            location: Location::mat(path, None, 124, None),
            message: format!("MAT version {version:#06x}, expected 0x0100 (level 5)"),
        });
    }
    Ok(little)
}

/// Inflates one compressed element (`body`, the bytes after its tag) and reads the
/// matrix in it.
fn read_compressed(
    body: &[u8],
    w: Where,
    little: bool,
    want: &dyn Fn(&Header) -> bool,
    budget: &mut u64,
) -> Result<Variable, LogError> {
    let mut s = Stream {
        inner: ZlibDecoder::new(body),
        pos: 0,
        end: 8,
        base: 0,
        little,
    };
    // The inflated data are one data element: the matrix.
    let tag = s.tag(&w)?;
    if tag.ty != MI_MATRIX || tag.small.is_some() {
        return Err(w.error(
            0,
            format!(
                "a compressed element holds data type {}, not a matrix (14)",
                tag.ty
            ),
        ));
    }
    let mut m = Stream {
        inner: s.inner,
        pos: 0,
        end: tag.bytes,
        base: 8,
        little,
    };
    let (var, w) = read_matrix_in(&mut m, w, want, budget)?;
    if var.data.is_some() {
        // A fully read matrix: the inflated data must end with it (padding aside).
        let mut extra = [0u8; 16];
        let mut got = 0usize;
        while let Some(rest) = extra.get_mut(got..).filter(|r| !r.is_empty()) {
            match m.inner.read(rest) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(w.error(
                        m.offset(),
                        format!("corrupt compressed data after the matrix: {e}"),
                    ))
                }
            }
        }
        if got > 7 {
            return Err(LogError::MatInflation {
                location: w.at(m.offset()),
                limit: m.offset().saturating_add(7),
            });
        }
    }
    Ok(var)
}

/// Reads a plain matrix element's body.
fn read_matrix(
    s: &mut Stream<&[u8]>,
    w: Where,
    want: &dyn Fn(&Header) -> bool,
    budget: &mut u64,
) -> Result<Variable, LogError> {
    read_matrix_in(s, w, want, budget).map(|(v, _)| v)
}

/// Reads a matrix body from `s`; gives back `w` with the variable's name.
fn read_matrix_in<'a, R: Read>(
    s: &mut Stream<R>,
    mut w: Where<'a>,
    want: &dyn Fn(&Header) -> bool,
    budget: &mut u64,
) -> Result<(Variable, Where<'a>), LogError> {
    // Array flags.
    let flags_tag = s.tag(&w)?;
    if flags_tag.ty != MI_UINT32 || flags_tag.bytes != 8 || flags_tag.small.is_some() {
        return Err(w.error(
            flags_tag.at,
            format!(
                "the array flags should be miUINT32 (6) of 8 bytes, found type {} of {} bytes",
                flags_tag.ty, flags_tag.bytes
            ),
        ));
    }
    let flags = s.u32(&w)?;
    let _nzmax = s.u32(&w)?;
    let class = Class::from_code(flags & 0xff);
    let complex = flags & 0x0800 != 0;
    // Dimensions.
    let dims_tag = s.tag(&w)?;
    if dims_tag.ty != MI_INT32 || dims_tag.bytes % 4 != 0 || dims_tag.bytes < 8 {
        return Err(w.error(
            dims_tag.at,
            format!(
                "the dimensions should be miINT32 (5), at least 2 of them, found type {} of {} bytes",
                dims_tag.ty, dims_tag.bytes
            ),
        ));
    }
    let raw = s.header_data(&dims_tag, 4 * MAX_DIMS, "the dimensions element", &w)?;
    let mut dims = Vec::with_capacity(raw.len() / 4);
    let mut numel: u64 = 1;
    for (k, c) in raw.chunks_exact(4).enumerate() {
        let at = dims_tag.at.saturating_add(8 + 4 * k as u64);
        let d = word([c[0], c[1], c[2], c[3]], s.little) as i32;
        let Ok(d) = u32::try_from(d) else {
            return Err(w.error(at, format!("dimension {} is negative ({d})", k + 1)));
        };
        numel = numel
            .checked_mul(u64::from(d))
            .ok_or_else(|| w.error(at, "the product of the dimensions overflows"))?;
        dims.push(usize::try_from(d).unwrap_or(usize::MAX));
    }
    // Name.
    let name_tag = s.tag(&w)?;
    if name_tag.ty != MI_INT8 {
        return Err(w.error(
            name_tag.at,
            format!("the array name should be miINT8 (1), found type {}", name_tag.ty),
        ));
    }
    let raw_name = s.header_data(&name_tag, MAX_NAME_BYTES, "the array name", &w)?;
    let name = String::from_utf8_lossy(&raw_name).into_owned();
    w.variable = Some(name.clone());
    let Ok(numel_usize) = usize::try_from(numel) else {
        return Err(w.error(dims_tag.at, format!("{numel} elements do not fit in memory")));
    };
    let header = Header {
        name,
        class,
        complex,
        dims,
        numel: numel_usize,
        offset: w.tag_offset,
    };
    if !matches!(class, Class::Numeric(_)) {
        return Ok((Variable { header, data: None }, w));
    }
    // The declared body may hold no more than the header read so far and the parts that
    // the declared size allows (elements of at most 8 bytes, padded): the inflation cap.
    let part_max = numel
        .checked_mul(8)
        .map_or(u64::MAX, |b| padded(b).saturating_add(8));
    let limit = s
        .pos
        .saturating_add(part_max.saturating_mul(if complex { 2 } else { 1 }));
    if s.end > limit {
        let what = format!(
            "a {} {} array of {numel} elements",
            if complex { "complex" } else { "real" },
            class.name()
        );
        return Err(if w.compressed {
            LogError::MatInflation {
                location: w.at(s.base.saturating_sub(8)),
                limit: limit.saturating_add(8),
            }
        } else {
            w.error(
                s.base.saturating_sub(8),
                format!(
                    "the matrix element declares {} bytes, more than the {limit} that {what} can fill",
                    s.end
                ),
            )
        });
    }
    if complex || !want(&header) {
        return Ok((Variable { header, data: None }, w));
    }
    // Real part.
    let real_tag = s.tag(&w)?;
    let Some(ty) = DataType::from_code(real_tag.ty) else {
        return Err(w.error(
            real_tag.at,
            format!(
                "the real part has data type {}, which is not numeric",
                real_tag.ty
            ),
        ));
    };
    let size = ty.size();
    let expected = numel.saturating_mul(size as u64);
    if real_tag.bytes != expected {
        return Err(w.error(
            real_tag.at,
            format!(
                "the real part holds {} bytes; {numel} elements of {size} bytes need {expected}",
                real_tag.bytes
            ),
        ));
    }
    if real_tag.small.is_none() && real_tag.bytes > s.remaining() {
        return Err(w.error(
            real_tag.at,
            format!(
                "the real part declares {} bytes, more than the {} left in its element",
                real_tag.bytes,
                s.remaining()
            ),
        ));
    }
    let as_f64 = numel.saturating_mul(8);
    if as_f64 > *budget {
        return Err(w.error(
            real_tag.at,
            format!("{numel} elements would bring the data read from this file above {MAX_DATA_BYTES} bytes"),
        ));
    }
    *budget -= as_f64;
    let data: Vec<f64> = if let Some(small) = real_tag.small {
        small
            .chunks_exact(size)
            .take(numel_usize)
            .map(|c| ty.decode(c, s.little))
            .collect()
    } else {
        // A compressed stream may end early: grow with the data actually inflated.
        let mut data = Vec::with_capacity(if w.compressed {
            numel_usize.min(CHUNK_ELEMENTS)
        } else {
            numel_usize
        });
        let mut buf = vec![0u8; CHUNK_ELEMENTS * size];
        let mut left = numel_usize;
        while left > 0 {
            let k = left.min(CHUNK_ELEMENTS);
            let Some(part) = buf.get_mut(..k * size) else {
                break;
            };
            s.read_exact(part, &w)?;
            data.extend(part.chunks_exact(size).map(|c| ty.decode(c, s.little)));
            left -= k;
        }
        s.skip(padding(expected), &w)?;
        data
    };
    if s.remaining() > 7 {
        return Err(w.error(
            s.offset(),
            format!(
                "{} bytes follow the data of a real matrix (at most 7 of padding)",
                s.remaining()
            ),
        ));
    }
    Ok((
        Variable {
            header,
            data: Some(data),
        },
        w,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    use flate2::write::ZlibEncoder;
    use flate2::Compression;

    use super::super::Position;

    const PATH: &str = "x.mat";

    fn header(little: bool) -> Vec<u8> {
        let mut h = b"MATLAB 5.0 MAT-file, estim-sensors unit test".to_vec();
        h.resize(116, b' ');
        h.extend_from_slice(&[0; 8]);
        if little {
            h.extend_from_slice(&0x0100u16.to_le_bytes());
            h.extend_from_slice(b"IM");
        } else {
            h.extend_from_slice(&0x0100u16.to_be_bytes());
            h.extend_from_slice(b"MI");
        }
        h
    }

    fn put(out: &mut Vec<u8>, x: u32, little: bool) {
        out.extend_from_slice(&if little { x.to_le_bytes() } else { x.to_be_bytes() });
    }

    fn pad(out: &mut Vec<u8>) {
        while out.len() % 8 != 0 {
            out.push(0);
        }
    }

    /// A double matrix element (tag and body); `declared` overrides the body size in
    /// the tag.
    fn matrix(name: &str, dims: &[i32], data: &[f64], little: bool, declared: Option<u32>) -> Vec<u8> {
        let mut body = Vec::new();
        put(&mut body, MI_UINT32, little);
        put(&mut body, 8, little);
        put(&mut body, 6, little);
        put(&mut body, 0, little);
        put(&mut body, MI_INT32, little);
        put(&mut body, 4 * dims.len() as u32, little);
        for d in dims {
            put(&mut body, *d as u32, little);
        }
        pad(&mut body);
        put(&mut body, MI_INT8, little);
        put(&mut body, name.len() as u32, little);
        body.extend_from_slice(name.as_bytes());
        pad(&mut body);
        put(&mut body, 9, little);
        put(&mut body, 8 * data.len() as u32, little);
        for x in data {
            body.extend_from_slice(&if little { x.to_le_bytes() } else { x.to_be_bytes() });
        }
        pad(&mut body);
        let mut out = Vec::new();
        put(&mut out, MI_MATRIX, little);
        put(&mut out, declared.unwrap_or(body.len() as u32), little);
        out.extend_from_slice(&body);
        out
    }

    fn compressed(inner: &[u8], trailing_zeros: usize) -> Vec<u8> {
        let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
        z.write_all(inner).unwrap();
        let chunk = vec![0u8; 1 << 16];
        let mut left = trailing_zeros;
        while left > 0 {
            let k = left.min(chunk.len());
            z.write_all(&chunk[..k]).unwrap();
            left -= k;
        }
        let z = z.finish().unwrap();
        let mut out = Vec::new();
        put(&mut out, MI_COMPRESSED, true);
        put(&mut out, z.len() as u32, true);
        out.extend_from_slice(&z);
        out
    }

    fn read(bytes: &[u8]) -> Result<Vec<Variable>, LogError> {
        read_variables(bytes, Path::new(PATH), &|_| true)
    }

    #[test]
    fn plain_compressed_and_big_endian_matrices_read_back() {
        let data = [1.0, -2.5, 3.25, 1e300, -0.0, 7.0];
        for little in [true, false] {
            let mut f = header(little);
            f.extend(matrix("a", &[2, 3], &data, little, None));
            let v = read(&f).unwrap();
            assert_eq!(v.len(), 1);
            assert_eq!(v[0].header.name, "a");
            assert_eq!(v[0].header.dims, vec![2, 3]);
            assert_eq!(v[0].header.class, Class::Numeric("double"));
            assert_eq!(v[0].data.as_deref(), Some(&data[..]));
        }
        let mut f = header(true);
        f.extend(compressed(&matrix("b", &[1, 6], &data, true, None), 0));
        f.extend(matrix("c", &[1, 1], &[4.0], true, None));
        let v = read(&f).unwrap();
        assert_eq!(v[0].data.as_deref(), Some(&data[..]));
        assert_eq!(v[1].data.as_deref(), Some(&[4.0][..]));
        assert_eq!(v[1].header.offset, f.len() as u64 - 72);
    }

    #[test]
    fn truncation_and_bad_headers_name_the_byte() {
        let mut f = header(true);
        f.extend(matrix("a", &[1, 2], &[1.0, 2.0], true, None));
        let cut = &f[..f.len() - 3];
        match read(cut) {
            Err(LogError::MatTruncated {
                location,
                element,
                needed,
                available,
            }) => {
                assert_eq!(
                    location.position,
                    Position::Mat {
                        variable: None,
                        offset: 128,
                        inflated: None
                    }
                );
                assert_eq!(element, 0);
                assert_eq!(needed, f.len() as u64 - 128);
                assert_eq!(available, needed - 3);
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            read(&f[..132]),
            Err(LogError::MatTruncated { needed: 8, .. })
        ));
        assert!(matches!(read(&f[..100]), Err(LogError::Mat { .. })));
        let mut bad = f.clone();
        bad[126] = b'X';
        assert!(matches!(read(&bad), Err(LogError::Mat { .. })));
        let mut v2 = f.clone();
        v2[125] = 2;
        let e = read(&v2).unwrap_err();
        assert!(e.to_string().contains("version"), "{e}");
    }

    #[test]
    fn overflowing_and_negative_dimensions_are_errors() {
        let mut f = header(true);
        f.extend(matrix("big", &[i32::MAX, i32::MAX, i32::MAX], &[], true, None));
        let e = read(&f).unwrap_err();
        assert!(
            e.to_string().contains("product of the dimensions overflows"),
            "{e}"
        );
        let mut f = header(true);
        f.extend(matrix("neg", &[-1, 2], &[], true, None));
        let e = read(&f).unwrap_err();
        assert!(e.to_string().contains("negative"), "{e}");
        // Dimensions that disagree with the data: byte offset of the real part's tag.
        let mut f = header(true);
        f.extend(matrix("short", &[1, 3], &[1.0, 2.0], true, None));
        match read(&f) {
            Err(LogError::Mat { location, message }) => {
                assert!(message.contains("real part holds 16 bytes"), "{message}");
                assert_eq!(
                    location.position,
                    Position::Mat {
                        variable: Some("short".into()),
                        offset: 128 + 8 + 16 + 16 + 16,
                        inflated: None
                    }
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_part_larger_than_its_element_is_refused_before_allocating() {
        // 2 × (2^31 − 1) uint8 elements: 4 GiB declared (32 GiB as f64) in a tiny file.
        let mut f = header(true);
        f.extend(matrix("x", &[2, i32::MAX], &[], true, None));
        let real_tag = 128 + 8 + 16 + 16 + 16;
        f[real_tag..real_tag + 4].copy_from_slice(&2u32.to_le_bytes());
        f[real_tag + 4..real_tag + 8].copy_from_slice(&(u32::MAX - 1).to_le_bytes());
        match read(&f) {
            Err(LogError::Mat { location, message }) => {
                assert!(message.contains("more than the 0 left"), "{message}");
                assert!(
                    matches!(location.position, Position::Mat { offset, .. } if offset == real_tag as u64)
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_decompression_bomb_is_refused_without_inflating_it() {
        // Honest tag, 50 MB of zeros after the matrix.
        let inner = matrix("imu", &[1, 6], &[0.0; 6], true, None);
        let mut f = header(true);
        f.extend(compressed(&inner, 50 << 20));
        assert!(f.len() < 100_000, "{}", f.len());
        match read(&f) {
            Err(LogError::MatInflation { location, limit }) => {
                assert_eq!(limit, inner.len() as u64 + 7);
                assert!(matches!(location.position, Position::Mat { offset: 128, .. }));
            }
            other => panic!("{other:?}"),
        }
        // A tag that declares far more than 1 × 6 doubles.
        let inner = matrix("imu", &[1, 6], &[0.0; 6], true, Some(200 << 20));
        let mut f = header(true);
        f.extend(compressed(&inner, 1 << 20));
        assert!(matches!(read(&f), Err(LogError::MatInflation { .. })));
        // Not wanted: the header is read, the data are not inflated.
        let v = read_variables(&f[..], Path::new(PATH), &|_| false);
        assert!(matches!(v, Err(LogError::MatInflation { .. })));
    }
}
