//! Typed errors of the log readers and writers, each naming the file and the place in it.

use std::fmt;
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::imu::ImuLogError;

/// A place inside a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Position {
    /// The file as a whole (cannot be opened, holds no data, …).
    File,
    /// A text line, 1-based, and where it applies a column (1-based field index).
    Line {
        /// Line number, 1-based, as an editor shows it.
        line: u64,
        /// Field (column) number, 1-based.
        column: Option<usize>,
    },
    /// An element of a MAT-file variable, 1-based row and column (MATLAB's indexing). For
    /// a 1 × N vector such as PyShoe's `ts` the row is the sample number.
    Element {
        /// Variable name.
        variable: String,
        /// Row, 1-based (the sample number for per-sample data).
        row: usize,
        /// Column, 1-based.
        column: usize,
    },
    /// A byte offset into a binary file.
    Byte {
        /// Offset from the start of the file.
        offset: u64,
    },
    /// A place in a MAT file: a byte and, once its name is known, the variable. Inside a
    /// compressed element, `offset` is the file offset of the element's tag and `inflated`
    /// the offset into its decompressed data.
    Mat {
        /// The variable, where the problem lies inside one whose name has been read.
        variable: Option<String>,
        /// Offset from the start of the file (of the compressed element, if `inflated`).
        offset: u64,
        /// Offset into the inflated data of a compressed element.
        inflated: Option<u64>,
    },
}

/// A file and a place in it: what every [`LogError`] carries.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub path: PathBuf,
    /// The place in the file.
    pub position: Position,
}

impl Location {
    /// The whole file.
    pub fn file(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            position: Position::File,
        }
    }

    /// A line of a text file, optionally a column (both 1-based).
    pub fn line(path: &Path, line: u64, column: Option<usize>) -> Self {
        Self {
            path: path.to_path_buf(),
            position: Position::Line { line, column },
        }
    }

    /// An element of a MAT-file variable (1-based row, column).
    pub fn element(path: &Path, variable: &str, row: usize, column: usize) -> Self {
        Self {
            path: path.to_path_buf(),
            position: Position::Element {
                variable: variable.to_string(),
                row,
                column,
            },
        }
    }

    /// A byte offset.
    pub fn byte(path: &Path, offset: u64) -> Self {
        Self {
            path: path.to_path_buf(),
            position: Position::Byte { offset },
        }
    }

    /// A place in a MAT file: byte `offset` (with `inflated`, the offset of a compressed
    /// element and the offset into its inflated data), in `variable` where known.
    pub fn mat(path: &Path, variable: Option<&str>, offset: u64, inflated: Option<u64>) -> Self {
        Self {
            path: path.to_path_buf(),
            position: Position::Mat {
                variable: variable.map(str::to_string),
                offset,
                inflated,
            },
        }
    }

    /// The line number, for text positions.
    pub fn line_number(&self) -> Option<u64> {
        match self.position {
            Position::Line { line, .. } => Some(line),
            _ => None,
        }
    }

    /// The column, for text positions that have one and for MAT elements.
    pub fn column(&self) -> Option<usize> {
        match self.position {
            Position::Line { column, .. } => column,
            Position::Element { column, .. } => Some(column),
            _ => None,
        }
    }

    /// The row (sample number), for MAT elements.
    pub fn row(&self) -> Option<usize> {
        match self.position {
            Position::Element { row, .. } => Some(row),
            _ => None,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.path.display();
        match &self.position {
            Position::File => write!(f, "{p}"),
            Position::Line {
                line,
                column: Some(c),
            } => write!(f, "{p}:{line}:{c}"),
            Position::Line { line, column: None } => write!(f, "{p}:{line}"),
            Position::Element {
                variable,
                row,
                column,
            } => {
                write!(f, "{p}: variable `{variable}` row {row} column {column}")
            }
            Position::Byte { offset } => write!(f, "{p}: byte {offset}"),
            Position::Mat {
                variable,
                offset,
                inflated,
            } => {
                write!(f, "{p}: ")?;
                if let Some(v) = variable {
                    write!(f, "variable `{v}`, ")?;
                }
                match inflated {
                    Some(i) => write!(f, "byte {i} of the compressed element at byte {offset}"),
                    None => write!(f, "byte {offset}"),
                }
            }
        }
    }
}

/// Everything that can go wrong reading or writing a log. Every variant names the file
/// and the line (or MAT element, or byte) and, where it applies, the column.
#[derive(Debug, Error)]
pub enum LogError {
    /// The file cannot be opened, read or written.
    #[error("{location}: {source}")]
    Io {
        /// The file.
        location: Location,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The CSV layer rejected the text (e.g. invalid UTF-8, unbalanced quotes).
    #[error("{location}: malformed CSV: {message}")]
    Csv {
        /// Where.
        location: Location,
        /// The CSV parser's message.
        message: String,
    },
    /// A line with the wrong number of fields (a last line that the file ends inside is
    /// [`LogError::TruncatedLastLine`] instead).
    #[error("{location}: expected {expected} columns, found {found}")]
    ColumnCount {
        /// The line.
        location: Location,
        /// Columns the format (or header) declares.
        expected: usize,
        /// Columns on this line.
        found: usize,
    },
    /// The last line of a file that ends without a newline and cannot be read (too few
    /// fields, a field cut inside a number): the file was cut inside that line.
    #[error("{location}: truncated last line (the file ends inside it, without a newline): {detail}")]
    TruncatedLastLine {
        /// The line and, where the problem is in one field, its column.
        location: Location,
        /// What is incomplete.
        detail: String,
    },
    /// A finite value that is no longer finite once converted to SI units (e.g. 1e308 g
    /// in m/s²).
    #[error("{location}: column `{field}`: {text} {unit} overflows when converted to SI units")]
    ConversionOverflow {
        /// Line and column.
        location: Location,
        /// Column name.
        field: String,
        /// The value as found.
        text: String,
        /// The column's unit.
        unit: String,
    },
    /// A field that is not a number.
    #[error("{location}: column `{field}`: cannot parse {text:?} as a number")]
    Parse {
        /// Line and column.
        location: Location,
        /// Column name.
        field: String,
        /// The text found.
        text: String,
    },
    /// A NaN or infinite value.
    #[error("{location}: column `{field}`: non-finite value {text}")]
    NonFinite {
        /// Line and column (or MAT element).
        location: Location,
        /// Column or variable name.
        field: String,
        /// The value as found.
        text: String,
    },
    /// A time stamp smaller than its predecessor's.
    #[error("{location}: time {t} s is earlier than the previous sample's {t_prev} s")]
    NonMonotonic {
        /// The offending sample.
        location: Location,
        /// Its time \[s\].
        t: f64,
        /// The previous sample's time \[s\].
        t_prev: f64,
    },
    /// A time stamp equal to its predecessor's (dt = 0). See
    /// [`Repair::DropDuplicateTimestamps`](crate::logs::Repair::DropDuplicateTimestamps).
    #[error(
        "{location}: duplicate time stamp {t} s (dt = 0); \
         opt in to Repair::DropDuplicateTimestamps to drop or merge such rows"
    )]
    DuplicateTimestamp {
        /// The second of the two samples.
        location: Location,
        /// The repeated time \[s\].
        t: f64,
    },
    /// A gap larger than [`ReadOptions::max_gap_s`](crate::logs::ReadOptions::max_gap_s).
    #[error("{location}: gap of {dt} s before this sample exceeds the limit {limit} s")]
    Gap {
        /// The sample after the gap.
        location: Location,
        /// The interval \[s\].
        dt: f64,
        /// The configured limit \[s\].
        limit: f64,
    },
    /// A unit symbol the reader does not know.
    #[error("{location}: column `{column_name}`: unknown unit {unit:?} (known: {known})")]
    UnknownUnit {
        /// Header line and column.
        location: Location,
        /// The column's name.
        column_name: String,
        /// The unit found.
        unit: String,
        /// The units accepted for this column.
        known: &'static str,
    },
    /// A header column without a unit where one is required.
    #[error("{location}: column `{column_name}` has no unit; write it as name[unit]")]
    MissingUnit {
        /// Header line and column.
        location: Location,
        /// The column's header text.
        column_name: String,
    },
    /// A header column name the format does not define.
    #[error("{location}: unknown column `{name}`")]
    UnknownColumn {
        /// Header line and column.
        location: Location,
        /// The name found.
        name: String,
    },
    /// A column the format requires is absent.
    #[error("{location}: required column `{name}` is missing")]
    MissingColumn {
        /// The header line.
        location: Location,
        /// The missing column.
        name: String,
    },
    /// The same quantity declared by two columns.
    #[error("{location}: column `{name}` appears twice")]
    DuplicateColumn {
        /// Header line and the second column.
        location: Location,
        /// The name.
        name: String,
    },
    /// A fixed-format header that differs from what the format defines.
    #[error("{location}: header field {found:?} should be {expected:?}")]
    BadHeader {
        /// Header line and column.
        location: Location,
        /// What the format defines.
        expected: String,
        /// What the file has.
        found: String,
    },
    /// A stance / zero-velocity label that is not 0 or 1.
    #[error("{location}: column `{field}`: label {text:?} is not 0 or 1")]
    InvalidLabel {
        /// Line and column (or MAT element).
        location: Location,
        /// Column or variable name.
        field: String,
        /// The value found.
        text: String,
    },
    /// A value that parses but is outside what the column allows (e.g. a truth
    /// quaternion that is not of unit norm).
    #[error("{location}: column `{field}`: {message}")]
    InvalidValue {
        /// Line and column.
        location: Location,
        /// Column name.
        field: String,
        /// What is wrong with the value.
        message: String,
    },
    /// An increment row whose interval does not end after it starts.
    #[error("{location}: interval end {t_end} s is not after its start {t_start} s")]
    EmptyInterval {
        /// Line and the `t_end` column.
        location: Location,
        /// Start of the interval \[s\].
        t_start: f64,
        /// End of the interval \[s\].
        t_end: f64,
    },
    /// An increment interval that starts before the previous one ends.
    #[error("{location}: interval starts at {t_start} s, before the previous interval's end {t_end_prev} s")]
    OverlappingIntervals {
        /// Line and the `t_start` column.
        location: Location,
        /// Start of this interval \[s\].
        t_start: f64,
        /// End of the previous interval \[s\].
        t_end_prev: f64,
    },
    /// A generic-CSV column of the other form (rate samples vs. increments) than the
    /// reader called reads.
    #[error("{location}: column `{column_name}` belongs to the {form} form of the generic CSV; read it with {reader}")]
    WrongForm {
        /// Header line and column.
        location: Location,
        /// The column's name.
        column_name: String,
        /// The form the column belongs to (`increment`, `rate`).
        form: &'static str,
        /// The reader for that form.
        reader: &'static str,
    },
    /// The file holds a header but no data.
    #[error("{location}: no data rows")]
    Empty {
        /// The file.
        location: Location,
    },
    /// A MAT file that ends inside a data element.
    #[error("{location}: truncated MAT file: element {element} needs {needed} bytes, {available} remain")]
    MatTruncated {
        /// The byte offset of the element's tag.
        location: Location,
        /// Index (0-based) of the top-level element.
        element: usize,
        /// Bytes the element's tag declares (with the tag).
        needed: u64,
        /// Bytes left in the file.
        available: u64,
    },
    /// A compressed MAT element that inflates beyond what its declared matrix can hold
    /// (or beyond the reader's per-file limit): refused before it is inflated further.
    #[error(
        "{location}: the compressed data inflate beyond the {limit} bytes that the declared matrix allows"
    )]
    MatInflation {
        /// The compressed element and the offset in its inflated data.
        location: Location,
        /// Inflated bytes allowed.
        limit: u64,
    },
    /// A file that is not a MAT v5 file, or whose structure is broken.
    #[error("{location}: not a readable MAT v5 file: {message}")]
    Mat {
        /// The file (or byte offset).
        location: Location,
        /// What is wrong.
        message: String,
    },
    /// A required MAT variable is absent.
    #[error("{location}: variable `{name}` is missing")]
    MissingVariable {
        /// The file.
        location: Location,
        /// The variable.
        name: String,
    },
    /// A MAT variable with the wrong dimensions.
    #[error("{location}: variable `{variable}` has size {found:?}, expected {expected}")]
    Shape {
        /// The file.
        location: Location,
        /// The variable.
        variable: String,
        /// What the format needs.
        expected: String,
        /// Its dimensions.
        found: Vec<usize>,
    },
    /// A MAT variable of an unusable class (complex, or not numeric).
    #[error("{location}: variable `{variable}`: {problem}")]
    VariableType {
        /// The file.
        location: Location,
        /// The variable.
        variable: String,
        /// What is wrong.
        problem: String,
    },
    /// A truth file that does not line up with its IMU file.
    #[error("{location}: truth does not match the IMU file: {message}")]
    TruthMismatch {
        /// Where the mismatch is.
        location: Location,
        /// What differs.
        message: String,
    },
    /// A value handed to a writer that it cannot write faithfully (NaN or ±∞).
    #[error("{location}: row {row}: field `{field}` is not finite")]
    NonFiniteOutput {
        /// The output file (or `<writer>`).
        location: Location,
        /// Row index (0-based) of the data handed in.
        row: usize,
        /// The field.
        field: &'static str,
    },
    /// An argument or reader option that cannot be honoured (e.g. a non-positive gap factor).
    #[error("{location}: invalid argument: {message}")]
    InvalidArgument {
        /// The file being read.
        location: Location,
        /// What is wrong.
        message: String,
    },
    /// The samples read do not form a valid [`ImuLog`](crate::imu::ImuLog).
    #[error("{location}: {source}")]
    InvalidLog {
        /// The file.
        location: Location,
        /// Why.
        source: ImuLogError,
    },
}

impl LogError {
    /// The file and place the error refers to.
    pub fn location(&self) -> &Location {
        match self {
            Self::Io { location, .. }
            | Self::Csv { location, .. }
            | Self::ColumnCount { location, .. }
            | Self::Parse { location, .. }
            | Self::TruncatedLastLine { location, .. }
            | Self::ConversionOverflow { location, .. }
            | Self::NonFinite { location, .. }
            | Self::NonMonotonic { location, .. }
            | Self::DuplicateTimestamp { location, .. }
            | Self::Gap { location, .. }
            | Self::UnknownUnit { location, .. }
            | Self::MissingUnit { location, .. }
            | Self::UnknownColumn { location, .. }
            | Self::MissingColumn { location, .. }
            | Self::DuplicateColumn { location, .. }
            | Self::BadHeader { location, .. }
            | Self::InvalidLabel { location, .. }
            | Self::InvalidValue { location, .. }
            | Self::EmptyInterval { location, .. }
            | Self::OverlappingIntervals { location, .. }
            | Self::WrongForm { location, .. }
            | Self::Empty { location }
            | Self::MatTruncated { location, .. }
            | Self::MatInflation { location, .. }
            | Self::Mat { location, .. }
            | Self::MissingVariable { location, .. }
            | Self::Shape { location, .. }
            | Self::VariableType { location, .. }
            | Self::TruthMismatch { location, .. }
            | Self::NonFiniteOutput { location, .. }
            | Self::InvalidArgument { location, .. }
            | Self::InvalidLog { location, .. } => location,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn location_display_names_file_line_and_column() {
        let p = Path::new("/data/walk.csv");
        assert_eq!(Location::line(p, 12, Some(3)).to_string(), "/data/walk.csv:12:3");
        assert_eq!(Location::line(p, 12, None).to_string(), "/data/walk.csv:12");
        assert_eq!(
            Location::element(p, "ts", 5, 1).to_string(),
            "/data/walk.csv: variable `ts` row 5 column 1"
        );
        let e = LogError::NonFinite {
            location: Location::line(p, 7, Some(2)),
            field: "gx".into(),
            text: "NaN".into(),
        };
        assert_eq!(
            e.to_string(),
            "/data/walk.csv:7:2: column `gx`: non-finite value NaN"
        );
        assert_eq!(e.location().line_number(), Some(7));
        assert_eq!(e.location().column(), Some(2));
    }
}
