//! Parquet tables, written so that the same data always gives the same bytes.
//!
//! Every artefact jawkit stores is a Parquet file, and the store addresses files by the hash of
//! their bytes. That only works if writing is deterministic: no timestamps, no writer-version
//! noise (`created_by` is fixed to `"jawkit"`, so upgrading the `parquet` crate does not change
//! every hash), one row group, fixed compression. This crate is the one place that knows how.
//!
//! We use arrow-rs (`arrow-array` + `parquet`) rather than polars: it builds in a fraction of
//! the time (polars was 52% of a 25-minute cold build on 2 cores), and jawkit's tables are
//! small, typed columns that need no query engine.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, Float32Array, Float64Array, Int8Array, Int16Array,
    Int32Array, Int64Array, LargeStringArray, RecordBatch, StringArray, StringViewArray,
    UInt8Array, UInt16Array, UInt32Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::{EnabledStatistics, WriterProperties};

pub use arrow_array::RecordBatch as Batch;

/// Builds a [`RecordBatch`] column by column, in the order the columns are added.
///
/// ```
/// let t = jawkit_table::TableBuilder::new()
///     .i64("frame", vec![0, 1])
///     .f64("x", vec![0.5, 1.5])
///     .build()
///     .unwrap();
/// assert_eq!(t.num_rows(), 2);
/// ```
#[derive(Default)]
pub struct TableBuilder {
    fields: Vec<Field>,
    columns: Vec<ArrayRef>,
    metadata: std::collections::HashMap<String, String>,
}

impl TableBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    fn push(mut self, name: &str, array: ArrayRef) -> Self {
        self.fields
            .push(Field::new(name, array.data_type().clone(), false));
        self.columns.push(array);
        self
    }

    /// Adds a float64 column.
    pub fn f64(self, name: &str, values: Vec<f64>) -> Self {
        self.push(name, Arc::new(Float64Array::from(values)))
    }

    /// Adds an int64 column.
    pub fn i64(self, name: &str, values: Vec<i64>) -> Self {
        self.push(name, Arc::new(Int64Array::from(values)))
    }

    /// Adds a uint32 column.
    pub fn u32(self, name: &str, values: Vec<u32>) -> Self {
        self.push(name, Arc::new(UInt32Array::from(values)))
    }

    /// Adds a boolean column.
    pub fn bool(self, name: &str, values: Vec<bool>) -> Self {
        self.push(name, Arc::new(BooleanArray::from(values)))
    }

    /// Adds a UTF-8 string column.
    pub fn str<S: AsRef<str>>(self, name: &str, values: &[S]) -> Self {
        let v: Vec<&str> = values.iter().map(|s| s.as_ref()).collect();
        self.push(name, Arc::new(StringArray::from(v)))
    }

    /// Adds a binary column.
    pub fn binary<B: AsRef<[u8]>>(self, name: &str, values: &[B]) -> Self {
        let v: Vec<&[u8]> = values.iter().map(|b| b.as_ref()).collect();
        self.push(name, Arc::new(BinaryArray::from(v)))
    }

    /// Adds a key-value entry to the schema metadata (units, conventions, notes).
    pub fn meta(mut self, key: &str, value: &str) -> Self {
        self.metadata.insert(key.to_string(), value.to_string());
        self
    }

    /// Builds the batch; fails if the columns differ in length.
    pub fn build(self) -> Result<RecordBatch> {
        let schema = Schema::new(self.fields).with_metadata(self.metadata);
        RecordBatch::try_new(Arc::new(schema), self.columns).context("building a table")
    }
}

fn writer_properties() -> WriterProperties {
    WriterProperties::builder()
        .set_created_by("jawkit".to_string())
        .set_compression(Compression::SNAPPY)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .build()
}

/// Encodes a batch as Parquet bytes. Equal batches give equal bytes.
pub fn to_parquet_bytes(batch: &RecordBatch) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut out, batch.schema(), Some(writer_properties()))?;
        w.write(batch)?;
        w.close()?;
    }
    Ok(out)
}

/// Decodes Parquet bytes into one batch (all row groups concatenated).
pub fn from_parquet_bytes(bytes: &[u8]) -> Result<RecordBatch> {
    let bytes = bytes::Bytes::copy_from_slice(bytes);
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes)?;
    let schema = builder.schema().clone();
    let reader = builder.build()?;
    let batches: Vec<RecordBatch> = reader.collect::<std::result::Result<_, _>>()?;
    if batches.is_empty() {
        return Ok(RecordBatch::new_empty(schema));
    }
    Ok(arrow_select::concat::concat_batches(&schema, &batches)?)
}

/// Reads a Parquet file into one batch; the error names the file.
pub fn read_parquet(path: &Path) -> Result<RecordBatch> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    from_parquet_bytes(&bytes).with_context(|| format!("decoding Parquet file {}", path.display()))
}

/// Writes a batch to a Parquet file atomically (temporary file, fsync, rename).
pub fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    let bytes = to_parquet_bytes(batch)?;
    write_atomic(path, &bytes)
}

/// Writes bytes to `path` atomically: a temporary file in the same folder, fsync, rename,
/// then fsync of the folder. A crash leaves either the old file or the new one, never half.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let name = path
        .file_name()
        .ok_or_else(|| anyhow!("no file name in {}", path.display()))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        TMP_COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let result = (|| -> Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("writing {}", path.display()))
}

/// Writes a file the user named (`--json PATH`, `--summary-json PATH`): atomically
/// ([`write_atomic`]) where `path` is a regular file or absent; through a symbolic link onto
/// its target, atomically again where the target is a regular file or absent, so the link
/// stays a link; and straight into anything else (a FIFO, `/dev/stdout`, a device), which a
/// rename would replace with a regular file. A folder is refused, naming it.
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let target = resolve_links(path)?;
    match std::fs::metadata(&target) {
        Ok(md) if md.is_dir() => Err(anyhow!(
            "{} is a folder: give a file path to write",
            path.display()
        )),
        Ok(md) if !md.is_file() => std::fs::OpenOptions::new()
            .write(true)
            .open(&target)
            .and_then(|mut f| f.write_all(bytes))
            .with_context(|| format!("writing {}", path.display())),
        _ => write_atomic(&target, bytes),
    }
}

/// `path` with its symbolic links followed (a dangling link gives its target path), at most
/// 40 deep as the kernel allows.
fn resolve_links(path: &Path) -> Result<std::path::PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(md) if md.file_type().is_symlink() => {
                let to = std::fs::read_link(&p)
                    .with_context(|| format!("reading the link {}", p.display()))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(anyhow!(
        "{}: too many levels of symbolic links",
        path.display()
    ))
}

static TMP_COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn column<'a>(batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef> {
    batch.column_by_name(name).ok_or_else(|| {
        let have: Vec<String> = batch
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect();
        anyhow!(
            "the table has no column `{name}` (it has: {})",
            have.join(", ")
        )
    })
}

/// Reads a whole UInt32 column; nulls and other types are errors naming the column.
pub fn col_u32(batch: &RecordBatch, name: &str) -> Result<Vec<u32>> {
    let c = non_null(batch, name)?;
    c.as_any()
        .downcast_ref::<UInt32Array>()
        .map(|a| a.values().to_vec())
        .ok_or_else(|| anyhow!("column `{name}` is {:?}, expected UInt32", c.data_type()))
}

/// Reads a whole float column as f64: Float64, or Float32 widened (numpy and polars write
/// float32 where asked); nulls and other types are errors naming the column.
pub fn col_f64(batch: &RecordBatch, name: &str) -> Result<Vec<f64>> {
    let c = non_null(batch, name)?;
    let any = c.as_any();
    let widened = |a: &Float32Array| a.values().iter().map(|&v| f64::from(v)).collect();
    any.downcast_ref::<Float64Array>()
        .map(|a| a.values().to_vec())
        .or_else(|| any.downcast_ref::<Float32Array>().map(widened))
        .ok_or_else(|| {
            anyhow!(
                "column `{name}` is {:?}, expected Float64 (or Float32)",
                c.data_type()
            )
        })
}

/// Reads a whole integer column as i64: Int64, or a narrower integer type widened (Int8 to
/// Int32, UInt8 to UInt32); nulls and other types are errors naming the column.
pub fn col_i64(batch: &RecordBatch, name: &str) -> Result<Vec<i64>> {
    let c = non_null(batch, name)?;
    let any = c.as_any();
    macro_rules! widen {
        ($($arr:ty),*) => {
            None$(.or_else(|| {
                any.downcast_ref::<$arr>()
                    .map(|a| a.values().iter().map(|&v| i64::from(v)).collect())
            }))*
        };
    }
    let values: Option<Vec<i64>> = widen!(
        Int64Array,
        Int32Array,
        Int16Array,
        Int8Array,
        UInt32Array,
        UInt16Array,
        UInt8Array
    );
    values.ok_or_else(|| {
        anyhow!(
            "column `{name}` is {:?}, expected Int64 (or a narrower integer type)",
            c.data_type()
        )
    })
}

/// The column, where it has no nulls (an error naming it otherwise).
fn non_null<'b>(batch: &'b RecordBatch, name: &str) -> Result<&'b ArrayRef> {
    let c = column(batch, name)?;
    if c.null_count() > 0 {
        bail!("column `{name}` has {} null values", c.null_count());
    }
    Ok(c)
}

/// Reads a boolean column.
pub fn col_bool(batch: &RecordBatch, name: &str) -> Result<Vec<bool>> {
    let c = column(batch, name)?;
    let a = c
        .as_any()
        .downcast_ref::<BooleanArray>()
        .ok_or_else(|| anyhow!("column `{name}` is {:?}, expected Boolean", c.data_type()))?;
    Ok((0..a.len()).map(|i| a.value(i)).collect())
}

/// Reads a UTF-8 column (Utf8, LargeUtf8 or Utf8View); nulls are an error naming the column.
pub fn col_str(batch: &RecordBatch, name: &str) -> Result<Vec<String>> {
    let c = non_null(batch, name)?;
    let any = c.as_any();
    // Pandas and Polars write their strings as LargeUtf8 or Utf8View: a user's table may
    // come in any of the three.
    let values = any
        .downcast_ref::<StringArray>()
        .map(|a| owned(a.iter()))
        .or_else(|| {
            any.downcast_ref::<LargeStringArray>()
                .map(|a| owned(a.iter()))
        })
        .or_else(|| {
            any.downcast_ref::<StringViewArray>()
                .map(|a| owned(a.iter()))
        });
    values.ok_or_else(|| {
        anyhow!(
            "column `{name}` is {:?}, expected a string column (Utf8, LargeUtf8 or Utf8View)",
            c.data_type()
        )
    })
}

/// The strings of a string column without nulls.
fn owned<'a>(values: impl Iterator<Item = Option<&'a str>>) -> Vec<String> {
    values.map(|v| v.unwrap_or_default().to_string()).collect()
}

/// Reads a binary column.
pub fn col_binary(batch: &RecordBatch, name: &str) -> Result<Vec<Vec<u8>>> {
    let c = column(batch, name)?;
    let a = c
        .as_any()
        .downcast_ref::<BinaryArray>()
        .ok_or_else(|| anyhow!("column `{name}` is {:?}, expected Binary", c.data_type()))?;
    Ok((0..a.len()).map(|i| a.value(i).to_vec()).collect())
}

/// A schema-metadata value, if present.
pub fn meta(batch: &RecordBatch, key: &str) -> Option<String> {
    batch.schema().metadata().get(key).cloned()
}

/// Checks that a column exists with the given type (for validating user-supplied tables).
pub fn require_column(batch: &RecordBatch, name: &str, dt: &DataType) -> Result<()> {
    let c = column(batch, name)?;
    if c.data_type() != dt {
        bail!("column `{name}` is {:?}, expected {:?}", c.data_type(), dt);
    }
    Ok(())
}

/// The first `rows` rows of a table as tab-separated text with a header line: floats with six
/// decimals, strings cut to 40 characters, other columns as their size in bytes per row (for
/// `jawkit show`).
pub fn to_text(batch: &RecordBatch, rows: usize) -> String {
    let t = batch.slice(0, rows.min(batch.num_rows()));
    let mut out = String::new();
    let names: Vec<String> = t
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    out.push_str(&names.join("\t"));
    out.push('\n');
    for r in 0..t.num_rows() {
        let cells: Vec<String> = t.columns().iter().map(|c| cell_text(c, r)).collect();
        out.push_str(&cells.join("\t"));
        out.push('\n');
    }
    out
}

/// One cell of [`to_text`].
fn cell_text(c: &ArrayRef, r: usize) -> String {
    let any = c.as_any();
    if let Some(a) = any.downcast_ref::<Float64Array>() {
        format!("{:.6}", a.value(r))
    } else if let Some(a) = any.downcast_ref::<Int64Array>() {
        a.value(r).to_string()
    } else if let Some(a) = any.downcast_ref::<UInt32Array>() {
        a.value(r).to_string()
    } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
        a.value(r).to_string()
    } else if let Some(a) = any.downcast_ref::<StringArray>() {
        let v = a.value(r);
        if v.len() > 40 {
            format!(
                "{}…",
                &v[..v.char_indices().nth(40).map_or(v.len(), |x| x.0)]
            )
        } else {
            v.to_string()
        }
    } else {
        format!("<{} bytes>", c.get_array_memory_size() / c.len().max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_output_keeps_links_and_writes_through_fifos() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.json");
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink("real.json", &link).unwrap();
        write_output(&link, b"one").unwrap(); // a dangling link: its target is created
        write_output(&link, b"two").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success(), "mkfifo (coreutils) is needed");
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read(&fifo).unwrap())
        };
        write_output(&fifo, b"through").unwrap();
        assert_eq!(reader.join().unwrap(), b"through");
        use std::os::unix::fs::FileTypeExt;
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        write_output(Path::new("/dev/null"), b"x").unwrap();
        assert!(
            std::fs::metadata("/dev/null")
                .unwrap()
                .file_type()
                .is_char_device()
        );
        let e = write_output(dir.path(), b"x").unwrap_err().to_string();
        assert!(e.contains("is a folder"), "{e}");
    }

    /// A batch of the columns as given, each nullable (as other tools write them).
    fn batch(columns: Vec<(&str, ArrayRef)>) -> RecordBatch {
        RecordBatch::try_from_iter(columns).unwrap()
    }

    #[test]
    fn strings_are_read_from_any_of_arrows_three_string_types_and_nulls_are_named() {
        let b = batch(vec![
            ("a", Arc::new(StringArray::from(vec!["upper", "lower"]))),
            (
                "b",
                Arc::new(LargeStringArray::from(vec!["upper", "lower"])),
            ),
            ("c", Arc::new(StringViewArray::from(vec!["upper", "lower"]))),
            ("d", Arc::new(StringArray::from(vec![Some("upper"), None]))),
        ]);
        for name in ["a", "b", "c"] {
            assert_eq!(col_str(&b, name).unwrap(), ["upper", "lower"], "{name}");
        }
        let e = col_str(&b, "d").unwrap_err().to_string();
        assert!(e.contains("`d` has 1 null values"), "{e}");
        let e = col_f64(&b, "a").unwrap_err().to_string();
        assert!(e.contains("expected Float64"), "{e}");
        let numbers = TableBuilder::new().f64("x", vec![1.0]).build().unwrap();
        let e = col_str(&numbers, "x").unwrap_err().to_string();
        assert!(e.contains("expected a string column"), "{e}");
    }

    #[test]
    fn narrower_numbers_are_widened_and_nulls_are_named() {
        let b = batch(vec![
            ("f32", Arc::new(Float32Array::from(vec![0.25f32, -1.5]))),
            ("i32", Arc::new(Int32Array::from(vec![-7, 2_000_000_000]))),
            ("u8", Arc::new(UInt8Array::from(vec![0u8, 255]))),
            ("nan", Arc::new(Float64Array::from(vec![Some(1.0), None]))),
        ]);
        assert_eq!(col_f64(&b, "f32").unwrap(), [0.25, -1.5]);
        assert_eq!(col_i64(&b, "i32").unwrap(), [-7, 2_000_000_000]);
        assert_eq!(col_i64(&b, "u8").unwrap(), [0, 255]);
        let e = col_f64(&b, "nan").unwrap_err().to_string();
        assert!(e.contains("`nan` has 1 null values"), "{e}");
        let e = col_i64(&b, "f32").unwrap_err().to_string();
        assert!(e.contains("`f32` is Float32, expected Int64"), "{e}");
        let e = col_f64(&b, "i32").unwrap_err().to_string();
        assert!(e.contains("`i32` is Int32, expected Float64"), "{e}");
    }

    fn sample() -> RecordBatch {
        TableBuilder::new()
            .i64("frame", vec![0, 1, 2])
            .str("jaw", &["upper", "lower", "upper"])
            .f64("x", vec![0.25, -1.0, 1e-300])
            .bool("ok", vec![true, false, true])
            .binary("blob", &[b"a".as_slice(), b"", b"xyz"])
            .meta("units", "mm")
            .build()
            .unwrap()
    }

    #[test]
    fn round_trip_keeps_values_and_metadata() {
        let b = sample();
        let back = from_parquet_bytes(&to_parquet_bytes(&b).unwrap()).unwrap();
        assert_eq!(col_i64(&back, "frame").unwrap(), vec![0, 1, 2]);
        assert_eq!(
            col_str(&back, "jaw").unwrap(),
            vec!["upper", "lower", "upper"]
        );
        assert_eq!(col_f64(&back, "x").unwrap(), vec![0.25, -1.0, 1e-300]);
        assert_eq!(col_bool(&back, "ok").unwrap(), vec![true, false, true]);
        assert_eq!(col_binary(&back, "blob").unwrap()[2], b"xyz");
        assert_eq!(meta(&back, "units").as_deref(), Some("mm"));
    }

    #[test]
    fn same_data_gives_same_bytes() {
        assert_eq!(
            to_parquet_bytes(&sample()).unwrap(),
            to_parquet_bytes(&sample()).unwrap()
        );
        let bytes = to_parquet_bytes(&sample()).unwrap();
        // No writer-version noise: the crate version must not appear in the file.
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("jawkit") && !text.contains("parquet-rs version"));
    }

    #[test]
    fn missing_or_mistyped_column_is_named() {
        let b = sample();
        let e = col_f64(&b, "y").unwrap_err().to_string();
        assert!(e.contains("`y`") && e.contains("frame"), "{e}");
        let e = col_f64(&b, "frame").unwrap_err().to_string();
        assert!(e.contains("Int64"), "{e}");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        write_parquet(&p, &sample()).unwrap();
        write_parquet(&p, &sample()).unwrap();
        assert_eq!(read_parquet(&p).unwrap().num_rows(), 3);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn to_text_prints_a_header_and_the_first_rows() {
        let t = TableBuilder::new()
            .i64("frame", vec![1, 2, 3])
            .f64("x", vec![0.5, 1.0, 2.0])
            .str("name", &["a", &"b".repeat(50), "c"])
            .build()
            .unwrap();
        let text = to_text(&t, 2);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "frame\tx\tname");
        assert_eq!(lines[1], "1\t0.500000\ta");
        assert_eq!(lines[2], format!("2\t1.000000\t{}…", "b".repeat(40)));
        assert_eq!(lines.len(), 3);
    }
}
