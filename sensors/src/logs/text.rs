//! Shared CSV plumbing: opening, record iteration with line numbers, number parsing.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use csv::{ReaderBuilder, StringRecord, Trim};

use super::error::{Location, LogError};

/// A CSV reader that knows whether its format has `#` comment lines.
pub(crate) struct TextReader {
    inner: csv::Reader<Tail<File>>,
    comments: bool,
}

/// A reader that remembers the last byte it passed on: at the end of the file, whether
/// the file ends with a newline.
pub(crate) struct Tail<R> {
    inner: R,
    last: Option<u8>,
}

impl<R: Read> Read for Tail<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        if let Some(&b) = n.checked_sub(1).and_then(|k| buf.get(k)) {
            self.last = Some(b);
        }
        Ok(n)
    }
}

/// Opens a CSV file without header handling (callers read the header as a record so
/// that line numbers stay exact), flexible field counts (checked by the caller with a
/// typed error), fields trimmed. With `comments`, lines whose first field starts with
/// `#` are comments, skipped by [`next_record`], and fields are not quoted (a `"` is an
/// ordinary character, so a comment cannot swallow the lines after it).
///
/// Comments are skipped here rather than by the CSV parser because the parser reports
/// a record that follows comment lines at the line of the first comment.
pub(crate) fn open(path: &Path, comments: bool) -> Result<TextReader, LogError> {
    let file = File::open(path).map_err(|source| LogError::Io {
        location: Location::file(path),
        source,
    })?;
    let inner = ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(Trim::All)
        .quoting(!comments)
        .from_reader(Tail {
            inner: file,
            last: None,
        });
    Ok(TextReader { inner, comments })
}

/// [`open`]s a file and reads its first record, the header: the reader, the record
/// buffer holding the header and its 1-based line number. A file without any record is
/// [`LogError::Empty`].
pub(crate) fn open_with_header(
    path: &Path,
    comments: bool,
) -> Result<(TextReader, StringRecord, u64), LogError> {
    let mut reader = open(path, comments)?;
    let mut record = StringRecord::new();
    let Some(header_line) = next_record(&mut reader, &mut record, path)? else {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    };
    Ok((reader, record, header_line))
}

/// Reads the next record (skipping comment lines if the format has them); returns its
/// 1-based line number, or `None` at the end.
pub(crate) fn next_record(
    reader: &mut TextReader,
    record: &mut StringRecord,
    path: &Path,
) -> Result<Option<u64>, LogError> {
    loop {
        match reader.inner.read_record(record) {
            Ok(true) => {
                if reader.comments && field(record, 0).starts_with('#') {
                    continue;
                }
                return Ok(Some(record.position().map_or(0, |p| p.line())));
            }
            Ok(false) => return Ok(None),
            Err(e) => return Err(csv_error(e, path)),
        }
    }
}

/// Parses a data record with `parse`. A failure on the last line of a file that
/// does not end with a newline — too few fields, a field that is not a number or not a
/// label — is reported as [`LogError::TruncatedLastLine`]: the file was cut inside that
/// line. (A complete last line without a newline is read as any other.)
pub(crate) fn parse_line<T>(
    reader: &mut TextReader,
    record: &StringRecord,
    parse: impl FnOnce(&StringRecord) -> Result<T, LogError>,
) -> Result<T, LogError> {
    parse(record).map_err(|e| truncation(reader, e))
}

fn truncation(reader: &mut TextReader, e: LogError) -> LogError {
    let detail = match &e {
        LogError::ColumnCount { expected, found, .. } if found < expected => {
            format!("{found} of {expected} fields")
        }
        LogError::Parse { field, text, .. } => format!("column `{field}`: {text:?} is not a number"),
        LogError::InvalidLabel { field, text, .. } => {
            format!("column `{field}`: label {text:?} is not 0 or 1")
        }
        _ => return e,
    };
    // The line is the file's last if nothing follows it (not even a comment).
    let mut probe = StringRecord::new();
    if !matches!(reader.inner.read_record(&mut probe), Ok(false)) {
        return e;
    }
    if matches!(reader.inner.get_ref().last, Some(b'\n' | b'\r') | None) {
        return e;
    }
    LogError::TruncatedLastLine {
        location: e.location().clone(),
        detail,
    }
}

fn csv_error(e: csv::Error, path: &Path) -> LogError {
    let location = match e.position() {
        Some(p) => Location::line(path, p.line(), None),
        None => Location::file(path),
    };
    let message = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(source) => LogError::Io { location, source },
        _ => LogError::Csv { location, message },
    }
}

/// Field `index` (0-based) of a record, with a leading UTF-8 byte-order mark removed.
pub(crate) fn field(record: &StringRecord, index: usize) -> &str {
    let s = record.get(index).unwrap_or("");
    s.strip_prefix('\u{feff}').unwrap_or(s).trim()
}

/// Checks the number of fields on a line.
pub(crate) fn check_count(
    record: &StringRecord,
    expected: usize,
    path: &Path,
    line: u64,
) -> Result<(), LogError> {
    if record.len() == expected {
        Ok(())
    } else {
        Err(LogError::ColumnCount {
            location: Location::line(path, line, None),
            expected,
            found: record.len(),
        })
    }
}

/// Checks a fixed header: the field count, then each field against `expected`
/// ([`LogError::BadHeader`] at the first that differs, 1-based column).
pub(crate) fn check_header(
    record: &StringRecord,
    expected: &[&str],
    path: &Path,
    line: u64,
) -> Result<(), LogError> {
    check_count(record, expected.len(), path, line)?;
    for (k, want) in expected.iter().enumerate() {
        let found = field(record, k);
        if found != *want {
            return Err(LogError::BadHeader {
                location: Location::line(path, line, Some(k + 1)),
                expected: want.to_string(),
                found: found.to_string(),
            });
        }
    }
    Ok(())
}

/// Checks that the time `t` on `line` (column 1) is after `prev`, the time of the row
/// before ([`LogError::DuplicateTimestamp`], [`LogError::NonMonotonic`]).
pub(crate) fn check_increasing(prev: Option<f64>, t: f64, path: &Path, line: u64) -> Result<(), LogError> {
    if let Some(t_prev) = prev {
        if t == t_prev {
            return Err(LogError::DuplicateTimestamp {
                location: Location::line(path, line, Some(1)),
                t,
            });
        }
        if t < t_prev {
            return Err(LogError::NonMonotonic {
                location: Location::line(path, line, Some(1)),
                t,
                t_prev,
            });
        }
    }
    Ok(())
}

/// Parses a finite number; `index` is the 0-based field index (reported 1-based).
pub(crate) fn number(
    record: &StringRecord,
    index: usize,
    name: &str,
    path: &Path,
    line: u64,
) -> Result<f64, LogError> {
    let text = field(record, index);
    let location = || Location::line(path, line, Some(index + 1));
    let value: f64 = text.parse().map_err(|_| LogError::Parse {
        location: location(),
        field: name.to_string(),
        text: text.to_string(),
    })?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(LogError::NonFinite {
            location: location(),
            field: name.to_string(),
            text: text.to_string(),
        })
    }
}

/// Parses a 0/1 label (also `true` / `false`); `index` is the 0-based field index.
pub(crate) fn label(
    record: &StringRecord,
    index: usize,
    name: &str,
    path: &Path,
    line: u64,
) -> Result<bool, LogError> {
    let text = field(record, index);
    match text {
        "1" | "1.0" | "true" => Ok(true),
        "0" | "0.0" | "false" => Ok(false),
        _ => Err(LogError::InvalidLabel {
            location: Location::line(path, line, Some(index + 1)),
            field: name.to_string(),
            text: text.to_string(),
        }),
    }
}
