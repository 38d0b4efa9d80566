//! A sweep's `results.csv` as `results.parquet` (feature `parquet`): one typed column per CSV column, Snappy
//! compressed, written in row groups so memory stays bounded however many runs there are.
//!
//! Types: `run_id`, `seed` and `steps` are unsigned 64-bit integers (`steps` null when a run failed), `status` and
//! `reason` strings, every other column `f64` when each of its non-empty cells is a number (`inf` included; empty
//! cells are nulls), else a string.

use crate::files::temp_path;
use crate::sweep::each_result;
use crate::ReportError;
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

/// Writes `out` (atomically) from the results table `csv`.
///
/// # Errors
/// [`ReportError`] naming the file when the table cannot be read or the Parquet file cannot be written.
pub fn csv_to_parquet(csv: &Path, out: &Path) -> Result<(), ReportError> {
    // Pass 1: column types.
    let mut header: Vec<String> = Vec::new();
    let mut numeric: Vec<bool> = Vec::new();
    each_result(csv, |cols, f| {
        if header.is_empty() {
            header = cols.to_vec();
            numeric = vec![true; cols.len()];
        }
        for (k, cell) in f.iter().enumerate() {
            if !cell.is_empty() && cell.parse::<f64>().is_err() {
                numeric[k] = false;
            }
        }
    })?;
    if header.is_empty() {
        let text = std::fs::read_to_string(csv).map_err(|source| ReportError::Io {
            path: csv.to_path_buf(),
            source,
        })?;
        header = text
            .lines()
            .next()
            .unwrap_or("")
            .split(',')
            .map(str::to_string)
            .collect();
        numeric = vec![true; header.len()];
    }
    let kind = |name: &str, num: bool| match name {
        "run_id" | "seed" | "steps" => DataType::UInt64,
        "status" | "reason" => DataType::Utf8,
        _ if num => DataType::Float64,
        _ => DataType::Utf8,
    };
    let fields: Vec<Field> = header
        .iter()
        .zip(&numeric)
        .map(|(h, &n)| Field::new(h, kind(h, n), !matches!(h.as_str(), "run_id" | "status")))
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
            if rows % BATCH == 0 {
                if let Err(e) = flush(&mut cols, &mut writer) {
                    failure = Some(e);
                }
            }
        })?;
        if let Some(e) = failure {
            return Err(pq(e));
        }
        if rows % BATCH != 0 || rows == 0 {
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
