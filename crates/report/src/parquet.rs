//! A sweep's `results.csv` as `results.parquet` (feature `parquet`): one typed column per CSV column, Snappy
//! compressed, written in row groups so memory stays bounded however many runs there are.
//!
//! Types from the table's [`ColumnKind`]s: `run_id`, `seed` and `steps` are unsigned 64-bit integers (`steps` null
//! when a run failed), `status`, `reason` and axes of strings are strings, every other column `f64` (`inf`
//! included; empty cells are nulls).

use crate::files::temp_path;
use crate::sweep::each_result;
use crate::ReportError;
use armctl_scenario::sweep::{ColumnKind, SweepTable, RUN_ID};
use arrow_array::builder::{Float64Builder, StringBuilder, UInt64Builder};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::Path;
use std::sync::Arc;

/// Rows per record batch.
const BATCH: usize = 8192;

enum Col {
    U64(UInt64Builder),
    F64(Float64Builder),
    Str(StringBuilder),
}

/// Writes `out` (atomically) from the results table `csv` with the columns of `table`.
///
/// # Errors
/// [`ReportError`] naming the file when the table cannot be read or the Parquet file cannot be written.
pub fn csv_to_parquet(csv: &Path, table: &SweepTable, out: &Path) -> Result<(), ReportError> {
    let fields: Vec<Field> = table
        .names()
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let (kind, nullable) = match table.kind(k) {
                ColumnKind::Count => (DataType::UInt64, name != RUN_ID),
                ColumnKind::Status => (DataType::Utf8, false),
                ColumnKind::Text => (DataType::Utf8, true),
                ColumnKind::Number => (DataType::Float64, true),
            };
            Field::new(name, kind, nullable)
        })
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let fresh = || -> Vec<Col> {
        schema
            .fields()
            .iter()
            .map(|f| match f.data_type() {
                DataType::UInt64 => Col::U64(UInt64Builder::with_capacity(BATCH)),
                DataType::Float64 => Col::F64(Float64Builder::with_capacity(BATCH)),
                _ => Col::Str(StringBuilder::new()),
            })
            .collect()
    };
    let tmp = temp_path(out, ".parquet");
    let pq = |message: String| ReportError::Plot {
        path: out.to_path_buf(),
        message,
    };
    let result = (|| {
        let file = std::fs::File::create(&tmp).map_err(|source| ReportError::Io {
            path: tmp.clone(),
            source,
        })?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let mut writer = ArrowWriter::try_new(file, schema.clone(), Some(props))
            .map_err(|e| pq(e.to_string()))?;
        let mut cols = fresh();
        let mut rows = 0usize;
        let mut failure: Option<String> = None;
        let flush = |cols: &mut Vec<Col>, writer: &mut ArrowWriter<std::fs::File>| {
            let arrays: Vec<ArrayRef> = cols
                .iter_mut()
                .map(|c| -> ArrayRef {
                    match c {
                        Col::U64(b) => Arc::new(b.finish()),
                        Col::F64(b) => Arc::new(b.finish()),
                        Col::Str(b) => Arc::new(b.finish()),
                    }
                })
                .collect();
            let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| e.to_string())?;
            writer.write(&batch).map_err(|e| e.to_string())
        };
        each_result(csv, |_, f| {
            if failure.is_some() {
                return;
            }
            for (c, cell) in cols.iter_mut().zip(f) {
                match c {
                    Col::U64(b) => b.append_option(cell.parse::<u64>().ok()),
                    Col::F64(b) => b.append_option(cell.parse::<f64>().ok()),
                    Col::Str(b) => b.append_value(cell),
                }
            }
            rows += 1;
            if rows.is_multiple_of(BATCH) {
                if let Err(e) = flush(&mut cols, &mut writer) {
                    failure = Some(e);
                }
            }
        })?;
        if let Some(e) = failure {
            return Err(pq(e));
        }
        if !rows.is_multiple_of(BATCH) || rows == 0 {
            flush(&mut cols, &mut writer).map_err(pq)?;
        }
        writer.close().map_err(|e| pq(e.to_string()))?;
        std::fs::rename(&tmp, out).map_err(|source| ReportError::Io {
            path: out.to_path_buf(),
            source,
        })
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
