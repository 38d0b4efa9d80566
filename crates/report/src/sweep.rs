//! The files of a sweep: crash-safe journals, the sorted results table, shard merging.
//!
//! Layout of a sweep folder:
//! * `sweep.json`: the manifest (sweep name, fingerprint, run count, shard, columns, summary);
//! * `chunks/part-K-of-N-<pid>-<time>.csv`: one journal per invocation; a header line, then one complete line per
//!   finished run, appended with one `write` each (so a killed process leaves at most a torn last line, which
//!   every reader ignores) and flushed to disk about once a second;
//! * `results.csv`: every run of the shard exactly once, sorted by `run_id`, written atomically at the end. Once
//!   it holds every run of the shard, the journals are removed ([`remove_journals`]): a resumed sweep reads the
//!   finished runs back from `results.csv` itself.
//!
//! Reading journals and merging shards goes through [`assemble`], which sorts in passes over buckets of
//! [`BUCKET`] run ids, so memory stays bounded by one bucket however many runs a sweep holds.

use crate::files::temp_path;
use crate::ReportError;
use armctl_scenario::sweep::{split_csv, SweepTable, STATUS};
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Run ids sorted per pass of [`assemble`].
pub const BUCKET: u64 = 1 << 14;

/// The folder of the journals inside a sweep folder.
pub fn chunks_dir(dir: &Path) -> PathBuf {
    dir.join("chunks")
}

/// Refuses a `chunks` folder (or a journal in it) that is a symbolic link: journals stay inside the sweep folder.
fn no_symlink(path: &Path) -> Result<(), ReportError> {
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(ReportError::Refused {
            path: path.to_path_buf(),
            message: "is a symbolic link: armctl keeps a sweep's journals inside its folder and does not follow \
                      links out of it (replace the link by a real folder)"
                .into(),
        });
    }
    Ok(())
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn bad(path: &Path, message: String) -> ReportError {
    ReportError::Inconsistent {
        path: path.to_path_buf(),
        message,
    }
}

/// An append-only journal of finished runs.
pub struct Journal {
    file: File,
    path: PathBuf,
    last_sync: Instant,
    line: Vec<u8>,
}

impl Journal {
    /// Creates a new journal in `dir/chunks/` for shard `k` of `n`, with `header` as its first line.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the file.
    pub fn create(dir: &Path, k: u64, n: u64, header: &str) -> Result<Self, ReportError> {
        let chunks = chunks_dir(dir);
        no_symlink(&chunks)?;
        std::fs::create_dir_all(&chunks).map_err(io_err(&chunks))?;
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let path = chunks.join(format!(
            "part-{k}-of-{n}-{}-{stamp}.csv",
            std::process::id()
        ));
        let mut file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(io_err(&path))?;
        file.write_all(format!("{header}\n").as_bytes())
            .and_then(|_| file.sync_data())
            .map_err(io_err(&path))?;
        Ok(Self {
            file,
            path,
            last_sync: Instant::now(),
            line: Vec::with_capacity(512),
        })
    }

    /// Appends one row (no line break in `row`) with a single write; syncs to disk at most once a second.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the journal.
    pub fn append(&mut self, row: &str) -> Result<(), ReportError> {
        self.line.clear();
        self.line.extend_from_slice(row.as_bytes());
        self.line.push(b'\n');
        self.file
            .write_all(&self.line)
            .map_err(io_err(&self.path))?;
        if self.last_sync.elapsed() > Duration::from_secs(1) {
            self.sync()?;
        }
        Ok(())
    }

    /// Flushes the journal to disk.
    ///
    /// # Errors
    /// [`ReportError::Io`] naming the journal.
    pub fn sync(&mut self) -> Result<(), ReportError> {
        self.last_sync = Instant::now();
        self.file.sync_data().map_err(io_err(&self.path))
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The journals in `dir/chunks/` (sorted by name; empty when there are none).
///
/// # Errors
/// [`ReportError::Io`] when the folder exists but cannot be read; [`ReportError::Refused`] when `chunks` or a
/// journal is a symbolic link.
pub fn journals(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let chunks = chunks_dir(dir);
    no_symlink(&chunks)?;
    if !chunks.exists() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for e in std::fs::read_dir(&chunks).map_err(io_err(&chunks))? {
        let p = e.map_err(io_err(&chunks))?.path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(name) = name {
            if name.starts_with("part-") && name.ends_with(".csv") {
                no_symlink(&p)?;
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Reads the complete rows of one file (journal or results table), calling `row(id, line)` for each; a file whose
/// header differs from the table's is an error, a last line without its line break (a torn write) is skipped.
fn each_row(
    path: &Path,
    table: &SweepTable,
    mut row: impl FnMut(u64, &str) -> Result<(), ReportError>,
) -> Result<(), ReportError> {
    let header = table.header();
    let f = File::open(path).map_err(io_err(path))?;
    let mut r = BufReader::with_capacity(1 << 16, f);
    let mut line = String::new();
    let mut first = true;
    let mut lineno = 0usize;
    loop {
        line.clear();
        let got = r.read_line(&mut line).map_err(io_err(path))?;
        if got == 0 {
            break;
        }
        lineno += 1;
        if !line.ends_with('\n') {
            // Torn last line: the run was in flight when the writer stopped.
            break;
        }
        let text = line.trim_end_matches(['\n', '\r']);
        if first {
            first = false;
            if text != header {
                return Err(bad(
                    path,
                    "its header differs from this sweep's columns: it was written by another sweep"
                        .into(),
                ));
            }
            continue;
        }
        if text.is_empty() {
            continue;
        }
        let fields = table.fields(text).map_err(|e| {
            bad(
                path,
                format!(
                    "line {lineno}: {e}; remove that line (the run is then missing) and run the sweep again with \
                     --resume, which runs it anew"
                ),
            )
        })?;
        let id: u64 = fields[0]
            .parse()
            .map_err(|_| bad(path, format!("line {lineno}: the run_id is not a number")))?;
        row(id, text)?;
    }
    Ok(())
}

/// Removes the journals of `dir` and its `chunks` folder, once `results.csv` holds every run they held.
///
/// # Errors
/// [`ReportError::Io`] naming the file that cannot be removed.
pub fn remove_journals(dir: &Path) -> Result<(), ReportError> {
    for j in journals(dir)? {
        std::fs::remove_file(&j).map_err(io_err(&j))?;
    }
    let chunks = chunks_dir(dir);
    if chunks.exists() {
        // Only an empty folder goes (anything else a user put there stays).
        let _ = std::fs::remove_dir(&chunks);
    }
    Ok(())
}

/// Which runs are already in `sources` (journals, and the results table of a sweep being resumed): a bit per run id
/// below `total`.
///
/// # Errors
/// [`ReportError`] when a file cannot be read, belongs to another sweep, or holds an id outside the sweep.
pub fn done_runs(
    sources: &[PathBuf],
    table: &SweepTable,
    total: u64,
) -> Result<Vec<u64>, ReportError> {
    let mut bits = vec![0u64; total.div_ceil(64) as usize];
    for j in sources {
        each_row(j, table, |id, _| {
            if id >= total {
                return Err(bad(
                    j,
                    format!("run {id} is outside this sweep (0 to {})", total - 1),
                ));
            }
            bits[(id / 64) as usize] |= 1 << (id % 64);
            Ok(())
        })?;
    }
    Ok(bits)
}

/// Whether bit `id` is set.
pub fn is_done(bits: &[u64], id: u64) -> bool {
    bits.get((id / 64) as usize)
        .is_some_and(|w| w & (1 << (id % 64)) != 0)
}

/// What to do when a run id appears twice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Duplicates {
    /// Identical copies are one run (a journal re-read); different copies are an error.
    IdenticalAreOne,
    /// Any second copy is an error (merging shards: each run must come from exactly one shard).
    Error,
}

/// Counts of an assembled table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Assembled {
    /// Rows written.
    pub rows: u64,
    /// Rows with status `ok`.
    pub ok: u64,
    /// Rows with status `diverged`.
    pub diverged: u64,
    /// Rows with status `error`.
    pub error: u64,
}

/// Writes `out` (atomically): the header and every row of `sources` whose id satisfies `wanted`, sorted by id,
/// each id exactly once; checks that every wanted id below `total` is present.
///
/// # Errors
/// [`ReportError::Inconsistent`] naming the file and the run on a foreign header, a duplicate (per `dups`) or a
/// missing run; [`ReportError::Io`] on I/O.
pub fn assemble(
    sources: &[PathBuf],
    table: &SweepTable,
    total: u64,
    wanted: impl Fn(u64) -> bool,
    dups: Duplicates,
    out: &Path,
) -> Result<Assembled, ReportError> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let tmp = temp_path(out, "");
    let result = (|| {
        let f = File::create(&tmp).map_err(io_err(&tmp))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        writeln!(w, "{}", table.header()).map_err(io_err(&tmp))?;
        let mut counts = Assembled::default();
        let mut missing: Vec<u64> = Vec::new();
        let mut missing_count = 0u64;
        let status_col = table
            .index(STATUS)
            .expect("every table has a status column");
        let mut start = 0u64;
        while start < total.max(1) {
            let end = (start + BUCKET).min(total);
            let mut rows: Vec<(u64, usize, String)> = Vec::new();
            for (si, src) in sources.iter().enumerate() {
                each_row(src, table, |id, line| {
                    if id >= total {
                        return Err(bad(
                            src,
                            format!("run {id} is outside this sweep (0 to {})", total - 1),
                        ));
                    }
                    if id >= start && id < end {
                        if !wanted(id) {
                            return Err(bad(src, format!("run {id} does not belong here")));
                        }
                        rows.push((id, si, line.to_string()));
                    }
                    Ok(())
                })?;
            }
            rows.sort_by_key(|r| (r.0, r.1));
            let mut next = start;
            let mut i = 0;
            while i < rows.len() {
                let (id, si, ref line) = rows[i];
                let mut j = i + 1;
                while j < rows.len() && rows[j].0 == id {
                    let (_, sj, ref other) = rows[j];
                    if dups == Duplicates::Error {
                        return Err(bad(
                            &sources[sj],
                            format!(
                                "run {id} is also in `{}`: each run must be present exactly once",
                                sources[si].display()
                            ),
                        ));
                    }
                    if other != line {
                        return Err(bad(
                            &sources[sj],
                            format!(
                                "run {id} differs from its copy in `{}`",
                                sources[si].display()
                            ),
                        ));
                    }
                    j += 1;
                }
                for m in next..id {
                    if wanted(m) {
                        missing_count += 1;
                        if missing.len() < 10 {
                            missing.push(m);
                        }
                    }
                }
                next = id + 1;
                w.write_all(line.as_bytes())
                    .and_then(|_| w.write_all(b"\n"))
                    .map_err(io_err(&tmp))?;
                counts.rows += 1;
                let status = split_csv(line).and_then(|f| f.get(status_col).cloned());
                match status.as_deref() {
                    Some("ok") => counts.ok += 1,
                    Some("diverged") => counts.diverged += 1,
                    _ => counts.error += 1,
                }
                i = j;
            }
            for m in next..end {
                if wanted(m) {
                    missing_count += 1;
                    if missing.len() < 10 {
                        missing.push(m);
                    }
                }
            }
            start = end;
            if total == 0 {
                break;
            }
        }
        if missing_count > 0 {
            let list: Vec<String> = missing.iter().map(u64::to_string).collect();
            return Err(bad(
                out,
                format!(
                    "{missing_count} run(s) missing (first: {}{})",
                    list.join(", "),
                    if missing_count > 10 { ", ..." } else { "" }
                ),
            ));
        }
        let f = w.into_inner().map_err(|e| io_err(&tmp)(e.into_error()))?;
        f.sync_all().map_err(io_err(&tmp))?;
        std::fs::rename(&tmp, out).map_err(io_err(out))?;
        Ok(counts)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Reads a results table row by row: `f(header, fields)` for every row.
///
/// # Errors
/// [`ReportError`] when the file cannot be read or a row does not parse.
pub fn each_result(
    path: &Path,
    mut f: impl FnMut(&[String], &[String]),
) -> Result<(), ReportError> {
    let file = File::open(path).map_err(io_err(path))?;
    let mut r = BufReader::new(file);
    let mut header = String::new();
    r.read_line(&mut header).map_err(io_err(path))?;
    let cols: Vec<String> = header.trim_end().split(',').map(str::to_string).collect();
    for (i, line) in r.lines().enumerate() {
        let line = line.map_err(io_err(path))?;
        let fields = split_csv(&line)
            .filter(|v| v.len() == cols.len())
            .ok_or_else(|| bad(path, format!("line {} does not parse", i + 2)))?;
        f(&cols, &fields);
    }
    Ok(())
}
