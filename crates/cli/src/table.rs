//! Plain-text tables for the terminal.

/// A table with a header row; columns are padded to their widest cell.
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column titles.
    pub fn new(header: &[&str]) -> Self {
        Self {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row.
    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    /// The table as text: first column left-aligned, the rest right-aligned. A table wider than [`WIDTH`] wraps the
    /// text of its widest columns onto more lines (at spaces; such a column is left-aligned), so that it never
    /// wraps in a terminal; `--json` outputs keep every cell whole.
    pub fn render(&self) -> String {
        let cols = self.header.len();
        let mut natural = vec![0usize; cols];
        for r in std::iter::once(&self.header).chain(&self.rows) {
            for (c, cell) in r.iter().enumerate().take(cols) {
                natural[c] = natural[c].max(cell.chars().count());
            }
        }
        let mut least = vec![1usize; cols];
        for r in std::iter::once(&self.header).chain(&self.rows) {
            for (c, cell) in r.iter().enumerate().take(cols) {
                let longest = cell
                    .split(' ')
                    .map(|w| w.chars().count())
                    .max()
                    .unwrap_or(0);
                least[c] = least[c].max(longest);
            }
        }
        let width = fit(&natural, &least, 2 * cols.saturating_sub(1));
        // Numbers stay right-aligned under a wrapped header; a column whose cells wrap reads as text.
        let right: Vec<bool> = (0..cols)
            .map(|c| {
                c > 0
                    && self
                        .rows
                        .iter()
                        .all(|r| r.get(c).map_or(0, |x| x.chars().count()) <= width[c])
            })
            .collect();
        let line = |r: &Vec<String>| {
            let cells: Vec<Vec<String>> = (0..cols)
                .map(|c| wrap(r.get(c).map(String::as_str).unwrap_or(""), width[c]))
                .collect();
            let height = cells.iter().map(Vec::len).max().unwrap_or(1);
            (0..height)
                .map(|k| {
                    let parts: Vec<String> = (0..cols)
                        .map(|c| {
                            let cell = cells[c].get(k).map(String::as_str).unwrap_or("");
                            if right[c] {
                                format!("{cell:>w$}", w = width[c])
                            } else {
                                format!("{cell:<w$}", w = width[c])
                            }
                        })
                        .collect();
                    parts.join("  ").trim_end().to_string()
                })
                .collect::<Vec<_>>()
                .join("\n")
        };
        let mut out = line(&self.header);
        out.push('\n');
        out.push_str(
            &width
                .iter()
                .map(|w| "-".repeat(*w))
                .collect::<Vec<_>>()
                .join("  "),
        );
        out.push('\n');
        for r in &self.rows {
            out.push_str(&line(r));
            out.push('\n');
        }
        out
    }
}

/// The widest line armctl's terminal reports write (tables and wrapped paragraphs).
pub const WIDTH: usize = 100;

/// Column widths that fit [`WIDTH`] with `gaps` characters between them, from each column's `natural` width and
/// its narrowest possible one (`least`: its longest word). Every column gives up room in proportion to what it can
/// spare, so a long text column absorbs most of it and a header of several words wraps over a short number column
/// (a table whose words do not fit stays wider than [`WIDTH`]).
fn fit(natural: &[usize], least: &[usize], gaps: usize) -> Vec<usize> {
    let total: usize = natural.iter().sum::<usize>() + gaps;
    if total <= WIDTH {
        return natural.to_vec();
    }
    let excess = total - WIDTH;
    let spare: Vec<usize> = natural
        .iter()
        .zip(least)
        .map(|(n, l)| n.saturating_sub(*l))
        .collect();
    let all: usize = spare.iter().sum();
    natural
        .iter()
        .zip(&spare)
        .map(|(&n, &s)| {
            if all <= excess {
                n - s
            } else {
                n - (s * excess).div_ceil(all)
            }
        })
        .collect()
}

/// `text` broken into lines of at most `width` characters at spaces (a word longer than `width` is cut).
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut lines = Vec::new();
    let mut current = String::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let used = current.chars().count();
            let gap = usize::from(used > 0);
            if used + gap + word.len() <= width {
                if gap == 1 {
                    current.push(' ');
                }
                current.extend(word.iter());
                break;
            }
            if used > 0 {
                lines.push(std::mem::take(&mut current));
                continue;
            }
            let rest = word.split_off(width);
            lines.push(word.iter().collect());
            word = rest;
        }
    }
    if !current.is_empty() || lines.is_empty() {
        lines.push(current);
    }
    lines
}

/// `text` as a paragraph of lines no wider than [`WIDTH`]: the first starts with `first`, the others with `rest`
/// (an indent of the same width, usually), each line ending in a newline.
pub fn paragraph(first: &str, rest: &str, text: &str) -> String {
    let room = WIDTH.saturating_sub(first.chars().count().max(rest.chars().count()));
    wrap(text, room)
        .iter()
        .enumerate()
        .map(|(k, l)| format!("{}{l}\n", if k == 0 { first } else { rest }))
        .collect()
}

/// A number in engineering-friendly form: 4 significant digits, scientific when very small or large.
pub fn num(x: f64) -> String {
    armctl_sim::format::sig(x, 4)
}

/// An optional time, `never` when absent.
pub fn opt_time(x: Option<f64>) -> String {
    x.map_or_else(|| "never".to_string(), |t| format!("{t:.3} s"))
}

/// A list of numbers.
pub fn list(xs: &[f64]) -> String {
    xs.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
}

/// `text` with every line wider than [`WIDTH`] wrapped at spaces: continuation lines keep the line's indent (plus
/// two spaces, or the width of a `- ` bullet), so that a report never wraps in a terminal.
pub fn fit_lines(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let body = line.trim_end_matches('\n');
        if body.chars().count() <= WIDTH {
            out.push_str(line);
            continue;
        }
        let trimmed = body.trim_start();
        let indent = body.len() - trimmed.len();
        let first = &body[..indent];
        let rest = " ".repeat(indent + 2);
        out.push_str(&paragraph(first, &rest, trimmed));
        if !line.ends_with('\n') {
            out.pop();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_tables_wrap_their_text_columns_and_keep_every_word() {
        let long = "word ".repeat(60);
        let mut t = Table::new(&["assumption", "holds", "detail"]);
        t.row(vec![long.trim().into(), "yes".into(), long.trim().into()]);
        t.row(vec!["A1".into(), "NO".into(), "short".into()]);
        let text = t.render();
        assert!(text.lines().all(|l| l.chars().count() <= WIDTH), "{text}");
        assert_eq!(text.matches("word").count(), 120, "{text}");
        // A table that fits is unchanged: one line per row.
        let mut t = Table::new(&["a", "b"]);
        t.row(vec!["x".into(), "1.5".into()]);
        assert_eq!(t.render(), "a    b\n-  ---\nx  1.5\n");
    }

    #[test]
    fn long_lines_wrap_under_their_indent() {
        let text = format!("  - {}\nshort\n", "abc ".repeat(40).trim());
        let fitted = fit_lines(&text);
        let lines: Vec<&str> = fitted.lines().collect();
        assert_eq!(lines.len(), 3, "{fitted}");
        assert!(lines.iter().all(|l| l.chars().count() <= WIDTH), "{fitted}");
        assert!(lines[1].starts_with("    abc"), "{fitted}");
        assert_eq!(*lines.last().unwrap(), "short");
        assert_eq!(fitted.matches("abc").count(), 40);
        assert_eq!(wrap("abcdefgh", 3), ["abc", "def", "gh"]);
    }
}
