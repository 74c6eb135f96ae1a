//! Reading and writing result files: atomic writes (a temporary file in the target's folder,
//! then a rename, through `tempfile`), tables as CSV or Parquet through polars (chosen by the
//! file's extension), JSON through serde, and the one walker over a run directory.

use crate::results::polars::prelude::{
    CsvReadOptions, CsvWriter, DataFrame, ParquetReader, ParquetWriter, SerReader, SerWriter,
};
use serde::Serialize;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Why a result file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// File or folder.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file exists but does not hold what it should.
    #[error("{}: {what}", path.display())]
    Format {
        /// File.
        path: PathBuf,
        /// What is wrong (column, type, value).
        what: String,
    },
}

impl ResultsError {
    /// A format error of `path`.
    pub fn format(path: &Path, what: impl std::fmt::Display) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            what: what.to_string(),
        }
    }

    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Writes `data` to `path` so that readers see either the old file or the whole new one: the
/// bytes go to a uniquely named temporary file beside it, which is then renamed over `path`.
/// Missing parent folders are created.
pub fn write_atomic(path: &Path, data: impl AsRef<[u8]>) -> Result<(), ResultsError> {
    write_atomic_with(path, |f| {
        f.write_all(data.as_ref()).map_err(|e| e.to_string())
    })
}

/// A new, uniquely named temporary file beside `path` (same folder, same extension), the
/// folder created where missing. Dropped without `persist`, it is removed.
fn temp_beside(path: &Path) -> Result<tempfile::NamedTempFile, ResultsError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| ResultsError::io(dir, e))?;
    let suffix = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| format!(".{e}"))
        .unwrap_or_default();
    let mut b = tempfile::Builder::new();
    b.prefix(".tmp-").suffix(&suffix);
    // A temporary file is private (0600); a result file is read by others (a cluster's shared
    // run directory, a web server for the page).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o644));
    }
    b.tempfile_in(dir).map_err(|e| ResultsError::io(dir, e))
}

/// [`write_atomic`] for writers that stream into the file.
fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<(), String>,
) -> Result<(), ResultsError> {
    let mut tmp = temp_beside(path)?;
    write(tmp.as_file_mut()).map_err(|what| ResultsError::format(path, what))?;
    tmp.persist(path)
        .map_err(|e| ResultsError::io(path, e.error))?;
    Ok(())
}

/// Atomic writes for writers that take a path (image encoders): `write` fills a temporary
/// file beside `path`, which is then renamed over `path`.
pub fn write_atomic_via(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), ResultsError> {
    let tmp = temp_beside(path)?;
    write(tmp.path()).map_err(|what| ResultsError::format(path, what))?;
    tmp.persist(path)
        .map_err(|e| ResultsError::io(path, e.error))?;
    Ok(())
}

/// Writes `value` as pretty-printed JSON, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), ResultsError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| ResultsError::format(path, e))?;
    write_atomic(path, text)
}

/// Reads a JSON file into `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ResultsError> {
    let text = std::fs::read_to_string(path).map_err(|e| ResultsError::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| ResultsError::format(path, format!("line {}: {e}", e.line())))
}

/// The table formats, by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Comma-separated values with a header; strings quoted where they hold a comma, a quote
    /// or a line break (RFC 4180), floats at full precision.
    Csv,
    /// Apache Parquet.
    Parquet,
}

impl Format {
    /// The format of `path` (`.csv` or `.parquet`).
    pub fn of(path: &Path) -> Result<Self, ResultsError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("csv") => Ok(Self::Csv),
            Some("parquet") => Ok(Self::Parquet),
            _ => Err(ResultsError::format(
                path,
                "a table file ends in .csv or .parquet",
            )),
        }
    }
}

/// Writes a table atomically in the format its extension names.
pub fn write_frame(path: &Path, df: &mut DataFrame) -> Result<(), ResultsError> {
    let format = Format::of(path)?;
    write_atomic_with(path, |f| match format {
        Format::Csv => CsvWriter::new(f)
            .include_header(true)
            .finish(df)
            .map_err(|e| e.to_string()),
        Format::Parquet => ParquetWriter::new(f)
            .finish(df)
            .map(|_| ())
            .map_err(|e| e.to_string()),
    })
}

/// Reads a table in the format its extension names.
pub fn read_frame(path: &Path) -> Result<DataFrame, ResultsError> {
    match Format::of(path)? {
        Format::Parquet => {
            let f = std::fs::File::open(path).map_err(|e| ResultsError::io(path, e))?;
            ParquetReader::new(f).finish().map_err(|e| {
                ResultsError::format(path, format!("not a readable Parquet file: {e}"))
            })
        }
        Format::Csv => CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish())
            .map_err(|e| ResultsError::format(path, format!("not a readable CSV file: {e}"))),
    }
}

/// A table of serialisable records: one column per field, in field order, with the column's
/// type taken from the values (booleans, unsigned or signed integers, floats, strings; `None`
/// is null). The records must be flat (no nested objects or arrays).
pub fn records_frame<T: Serialize>(records: &[T]) -> Result<DataFrame, String> {
    use crate::results::polars::prelude::{Column, NamedFrom, Series};
    use serde_json::Value;
    let values: Vec<serde_json::Map<String, Value>> = records
        .iter()
        .map(|r| match serde_json::to_value(r) {
            Ok(Value::Object(m)) => Ok(m),
            Ok(other) => Err(format!("a record serialises to {other}, not an object")),
            Err(e) => Err(e.to_string()),
        })
        .collect::<Result<_, _>>()?;
    let Some(first) = values.first() else {
        return Ok(DataFrame::empty());
    };
    let mut cols = Vec::new();
    for name in first.keys() {
        let cells: Vec<&Value> = values
            .iter()
            .map(|m| m.get(name).unwrap_or(&Value::Null))
            .collect();
        let present = || cells.iter().filter(|v| !v.is_null());
        let series = if present().all(|v| v.is_boolean()) {
            Series::new(
                name.into(),
                cells.iter().map(|v| v.as_bool()).collect::<Vec<_>>(),
            )
        } else if present().all(|v| v.is_u64()) {
            Series::new(
                name.into(),
                cells.iter().map(|v| v.as_u64()).collect::<Vec<_>>(),
            )
        } else if present().all(|v| v.is_i64() || v.is_u64()) {
            Series::new(
                name.into(),
                cells.iter().map(|v| v.as_i64()).collect::<Vec<_>>(),
            )
        } else if present().all(|v| v.is_number()) {
            Series::new(
                name.into(),
                cells.iter().map(|v| v.as_f64()).collect::<Vec<_>>(),
            )
        } else if present().all(|v| v.is_string()) {
            Series::new(
                name.into(),
                cells.iter().map(|v| v.as_str()).collect::<Vec<_>>(),
            )
        } else {
            return Err(format!("field {name}: not a flat column of one type"));
        };
        cols.push(Column::from(series));
    }
    DataFrame::new_infer_height(cols).map_err(|e| e.to_string())
}

/// The rows of a table as JSON records (the inverse of [`records_frame`]): numbers, booleans
/// and strings as they are, nulls as `null`, any other type as its text.
pub fn frame_records(df: &DataFrame) -> Vec<serde_json::Map<String, serde_json::Value>> {
    use crate::results::polars::prelude::AnyValue;
    use serde_json::Value;
    let cols = df.columns();
    (0..df.height())
        .map(|i| {
            cols.iter()
                .map(|c| {
                    let v = match c.get(i) {
                        Ok(AnyValue::Null) | Err(_) => Value::Null,
                        Ok(AnyValue::Boolean(b)) => Value::Bool(b),
                        Ok(AnyValue::String(s)) => Value::String(s.to_string()),
                        Ok(AnyValue::StringOwned(s)) => Value::String(s.to_string()),
                        Ok(AnyValue::Float64(x)) => serde_json::json!(x),
                        Ok(AnyValue::Float32(x)) => serde_json::json!(x),
                        Ok(AnyValue::Int64(x)) => serde_json::json!(x),
                        Ok(AnyValue::Int32(x)) => serde_json::json!(x),
                        Ok(AnyValue::UInt64(x)) => serde_json::json!(x),
                        Ok(AnyValue::UInt32(x)) => serde_json::json!(x),
                        Ok(other) => Value::String(other.to_string()),
                    };
                    (c.name().to_string(), v)
                })
                .collect()
        })
        .collect()
}

/// Typed access to the columns of a table read from `file`, with errors that name the file
/// and the column. Nulls read as NaN, 0, false or an empty string.
pub struct Columns<'a> {
    df: &'a DataFrame,
    file: &'a Path,
}

impl<'a> Columns<'a> {
    /// The columns of `df`, read from `file`.
    pub fn new(df: &'a DataFrame, file: &'a Path) -> Self {
        Self { df, file }
    }

    /// `name`, or the name the column had in files written before it was renamed
    /// ([`RENAMED_COLUMNS`], and `s{i}_hit_{x,y,z}` for `s{i}_hit_{x,y,z}_m`).
    fn present_name(&self, name: &str) -> String {
        let old = RENAMED_COLUMNS
            .iter()
            .find(|(new, _)| *new == name)
            .map(|(_, old)| old.to_string())
            .or_else(|| {
                let sensor = name.starts_with('s') && name.contains("_hit_");
                sensor
                    .then(|| name.strip_suffix("_m"))
                    .flatten()
                    .map(str::to_string)
            });
        match old {
            Some(old) if self.df.column(name).is_err() && self.df.column(&old).is_ok() => old,
            _ => name.to_string(),
        }
    }

    fn series(&self, name: &str) -> Result<crate::results::polars::prelude::Series, ResultsError> {
        Ok(self
            .df
            .column(&self.present_name(name))
            .map_err(|e| ResultsError::format(self.file, format!("column {name}: {e}")))?
            .as_materialized_series()
            .clone())
    }

    fn typed<T, C>(
        &self,
        name: &str,
        cast: impl Fn(
            &crate::results::polars::prelude::Series,
        ) -> crate::results::polars::prelude::PolarsResult<&C>,
        null: T,
    ) -> Result<Vec<T>, ResultsError>
    where
        for<'c> &'c C: IntoIterator<Item = Option<T>>,
        T: Copy,
    {
        let s = self.series(name)?;
        let ca =
            cast(&s).map_err(|e| ResultsError::format(self.file, format!("column {name}: {e}")))?;
        Ok(ca.into_iter().map(|v| v.unwrap_or(null)).collect())
    }

    /// A float column.
    pub fn f64(&self, name: &str) -> Result<Vec<f64>, ResultsError> {
        self.typed(name, |s| s.f64(), f64::NAN)
    }

    /// An unsigned 64-bit column.
    pub fn u64(&self, name: &str) -> Result<Vec<u64>, ResultsError> {
        self.typed(name, |s| s.u64(), 0)
    }

    /// An unsigned 32-bit column.
    pub fn u32(&self, name: &str) -> Result<Vec<u32>, ResultsError> {
        self.typed(name, |s| s.u32(), 0)
    }

    /// A signed 64-bit column.
    pub fn i64(&self, name: &str) -> Result<Vec<i64>, ResultsError> {
        self.typed(name, |s| s.i64(), 0)
    }

    /// A boolean column.
    pub fn bool(&self, name: &str) -> Result<Vec<bool>, ResultsError> {
        self.typed(name, |s| s.bool(), false)
    }

    /// A string column.
    pub fn str(&self, name: &str) -> Result<Vec<String>, ResultsError> {
        let s = self.series(name)?;
        let ca = s
            .str()
            .map_err(|e| ResultsError::format(self.file, format!("column {name}: {e}")))?;
        Ok(ca
            .into_iter()
            .map(|v| v.unwrap_or("").to_string())
            .collect())
    }

    /// Whether the table has the column (under its name or the one it had before).
    pub fn has(&self, name: &str) -> bool {
        self.df.column(&self.present_name(name)).is_ok()
    }
}

/// Columns renamed on 2026-12-24 to carry their unit (or, `clearance_m`, the glossary's word),
/// as (new name, old name): result files written before still read. The sensor columns
/// `s{i}_hit_{x,y,z}` became `…_m` too.
const RENAMED_COLUMNS: &[(&str, &str)] = &[
    ("start_x_m", "start_x"),
    ("start_y_m", "start_y"),
    ("start_z_m", "start_z"),
    ("goal_x_m", "goal_x"),
    ("goal_y_m", "goal_y"),
    ("goal_z_m", "goal_z"),
    ("obstacle_x_m", "obstacle_x"),
    ("obstacle_y_m", "obstacle_y"),
    ("obstacle_z_m", "obstacle_z"),
    ("final_x_m", "final_x"),
    ("final_y_m", "final_y"),
    ("final_z_m", "final_z"),
    ("tcp_x_m", "tcp_x"),
    ("tcp_y_m", "tcp_y"),
    ("tcp_z_m", "tcp_z"),
    ("clearance_m", "min_link_dist_m"),
];

/// Every file below `dir` (itself included) whose name satisfies `wanted`, depth first in
/// name order: the one walk over a run directory that reports, checks and figures share.
pub fn files_where(
    dir: &Path,
    wanted: &dyn Fn(&str) -> bool,
) -> Result<Vec<PathBuf>, ResultsError> {
    fn walk(
        dir: &Path,
        wanted: &dyn Fn(&str) -> bool,
        out: &mut Vec<PathBuf>,
    ) -> Result<(), ResultsError> {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| ResultsError::io(dir, e))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(|e| ResultsError::io(dir, e))?;
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, wanted, out)?;
            } else if p.file_name().and_then(|n| n.to_str()).is_some_and(wanted) {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, wanted, &mut out)?;
    Ok(out)
}

/// Every file called `name` below `dir`, in walk order.
pub fn files_named(dir: &Path, name: &str) -> Result<Vec<PathBuf>, ResultsError> {
    files_where(dir, &|n| n == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: two train jobs of one seed wrote `config.toml` through the same temp name and
    /// one of them failed with "No such file or directory" on rename.
    #[test]
    fn concurrent_atomic_writes_to_one_path_all_succeed_and_leave_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.toml");
        std::thread::scope(|s| {
            for t in 0..8 {
                let path = path.clone();
                s.spawn(move || {
                    for i in 0..50 {
                        write_atomic(&path, format!("writer {t} round {i}\n")).unwrap();
                    }
                });
            }
        });
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("writer "), "{text}");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "temp files left behind");
    }

    /// Regression: result files written through a temporary file kept its private mode 0600.
    #[cfg(unix)]
    #[test]
    fn atomically_written_files_are_readable_by_others() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.json");
        write_atomic(&path, "[]").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & 0o044, 0o044, "mode {mode:o}");
    }

    #[derive(Serialize)]
    struct Rec {
        name: String,
        n: u64,
        x: f64,
        ok: bool,
        maybe: Option<f64>,
    }

    #[test]
    fn a_csv_table_quotes_commas_and_reads_back_with_one_field_count_per_row() {
        let dir = tempfile::tempdir().unwrap();
        let recs = vec![
            Rec {
                name: "two_agent:avoid,reach".into(),
                n: 1,
                x: 0.1,
                ok: true,
                maybe: None,
            },
            Rec {
                name: "say \"hi\"".into(),
                n: 2,
                x: 1e-9,
                ok: false,
                maybe: Some(2.5),
            },
        ];
        let mut df = records_frame(&recs).unwrap();
        let path = dir.path().join("t.csv");
        write_frame(&path, &mut df).unwrap();
        let back = read_frame(&path).unwrap();
        assert_eq!(back.shape(), (2, 5));
        let names = back.column("name").unwrap().str().unwrap().clone();
        assert_eq!(names.get(0), Some("two_agent:avoid,reach"));
        assert_eq!(names.get(1), Some("say \"hi\""));
        let x = back.column("x").unwrap().f64().unwrap().clone();
        assert_eq!(x.get(1), Some(1e-9), "floats round-trip");
        let pq = dir.path().join("t.parquet");
        write_frame(&pq, &mut df).unwrap();
        assert_eq!(read_frame(&pq).unwrap(), df);
    }

    #[test]
    fn columns_renamed_to_carry_their_unit_still_read_from_older_files() {
        use crate::results::polars::prelude::{Column, DataFrame};
        let df = DataFrame::new_infer_height(vec![
            Column::new("start_x".into(), vec![0.5f64]),
            Column::new("s3_hit_y".into(), vec![0.25f64]),
            Column::new("tcp_z_m".into(), vec![1.0f64]),
        ])
        .unwrap();
        let file = Path::new("old/episodes.parquet");
        let c = Columns::new(&df, file);
        assert_eq!(c.f64("start_x_m").unwrap(), vec![0.5]);
        assert_eq!(c.f64("s3_hit_y_m").unwrap(), vec![0.25]);
        assert!(c.has("s3_hit_y_m") && !c.has("s3_hit_x_m"));
        assert_eq!(c.f64("tcp_z_m").unwrap(), vec![1.0]);
        let err = c.f64("goal_x_m").unwrap_err().to_string();
        assert!(
            err.contains("old/episodes.parquet") && err.contains("goal_x_m"),
            "{err}"
        );
    }
}
