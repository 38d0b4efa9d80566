//! The README's code blocks, run as written (doc-test style), so that none can drift:
//! - every ```toml block is pasted into the built-in thesis scenario (its tables replace the scenario's) and run: it
//!   must be accepted, run, and raise no health warning;
//! - every `armctl ...` line of a ```sh block: a synopsis line (with `[...]`, `..` or `|`) must name only flags the
//!   subcommand's `--help` lists; a concrete line is run from the repository root (outputs redirected to a temporary
//!   folder) and must succeed;
//! - every `python3 scripts/X` and `bash scripts/X` the README mentions must exist.

mod common;

use common::{armctl, stderr};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

/// The bodies of the fenced blocks of language `lang`, with the README line each starts on.
fn blocks(text: &str, lang: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        if let Some(body) = current.as_mut() {
            if line.starts_with("```") {
                out.push(current.take().unwrap());
            } else {
                body.1.push_str(line);
                body.1.push('\n');
            }
        } else if line.trim_end() == format!("```{lang}") {
            current = Some((i + 2, String::new()));
        } else if line.starts_with("```") && line.len() > 3 {
            // Another language: skip its body by opening a block we then drop.
            current = None;
        }
    }
    out
}

/// The table names (`[name]`) a TOML fragment defines.
fn tables(fragment: &str) -> Vec<String> {
    fragment
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            (l.starts_with('[') && !l.starts_with("[[") && l.ends_with(']'))
                .then(|| l[1..l.len() - 1].trim().to_string())
        })
        .collect()
}

#[test]
fn every_toml_block_runs_in_the_thesis_scenario() {
    let text = readme();
    let found = blocks(&text, "toml");
    assert!(!found.is_empty(), "the README has TOML blocks");
    let dir = common::temp_dir("readme", "toml");
    let base = std::fs::read_to_string(root().join("scenarios/thesis.toml")).unwrap();
    for (line, fragment) in found {
        let replaced = tables(&fragment);
        let mut kept = String::new();
        let mut skip = false;
        for l in base.lines() {
            let t = l.trim();
            if t.starts_with('[') && t.ends_with(']') {
                skip = replaced.iter().any(|r| t == format!("[{r}]"));
            }
            if !skip {
                kept.push_str(l);
                kept.push('\n');
            }
        }
        let file = dir.join(format!("block-{line}.toml"));
        std::fs::write(&file, format!("{kept}\n{fragment}")).unwrap();
        let o = armctl(
            &["run", file.to_str().unwrap(), "--no-figures", "--out", "o"],
            &dir,
        );
        assert!(
            o.status.success(),
            "README line {line}: the TOML block does not run: {}",
            stderr(&o)
        );
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("o/metrics.json")).unwrap())
                .unwrap();
        assert_eq!(
            m["health"],
            serde_json::json!([]),
            "README line {line}: the TOML block runs but {}",
            m["health"]
        );
    }
}

/// The flags `armctl <sub...> --help` lists.
fn help_flags(sub: &[&str]) -> String {
    let mut args: Vec<&str> = sub.to_vec();
    args.push("--help");
    let o = armctl(&args, &root());
    assert!(
        o.status.success(),
        "armctl {} --help: {}",
        sub.join(" "),
        stderr(&o)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn every_armctl_line_of_the_shell_blocks_is_valid_and_the_concrete_ones_run() {
    let text = readme();
    let dir = common::temp_dir("readme", "sh");
    let mut ran = 0;
    for (start, body) in blocks(&text, "sh") {
        for (k, raw) in body.lines().enumerate() {
            let line = raw.split(" #").next().unwrap().trim();
            let Some(rest) = line.strip_prefix("armctl ") else {
                continue;
            };
            let at = start + k;
            let words: Vec<&str> = rest.split_whitespace().collect();
            let sub: Vec<&str> = match words.first() {
                Some(&"bench") | Some(&"sweep") if words.len() > 1 && !words[1].contains('.') => {
                    words[..2].to_vec()
                }
                Some(w) => vec![*w],
                None => continue,
            };
            let help = help_flags(&sub);
            for w in &words {
                let flag = w.trim_start_matches('[').trim_end_matches(']');
                let flag = flag.split('=').next().unwrap();
                if flag.starts_with("--") && flag.len() > 2 {
                    assert!(
                        help.contains(flag),
                        "README line {at}: `armctl {}` has no flag `{flag}`",
                        sub.join(" ")
                    );
                }
            }
            let synopsis = rest.contains('[') || rest.contains("..") || rest.contains('|');
            if synopsis {
                continue;
            }
            let mut args: Vec<String> = words.iter().map(|s| s.to_string()).collect();
            let out = dir.join(format!("line-{at}"));
            if ["run", "compare", "certify", "sweep"].contains(&sub[0]) && sub.len() == 1 {
                args.extend([
                    "--out".into(),
                    out.display().to_string(),
                    "--no-figures".into(),
                    "-q".into(),
                ]);
            }
            if sub == ["bench", "dynamics"] {
                args.extend([
                    "--batches".into(),
                    "3".into(),
                    "--states".into(),
                    "100".into(),
                ]);
            }
            let refs: Vec<&str> = args.iter().map(String::as_str).collect();
            let o = armctl(&refs, &root());
            assert!(
                o.status.success(),
                "README line {at}: `armctl {rest}` fails: {}",
                stderr(&o)
            );
            ran += 1;
        }
    }
    assert!(ran >= 5, "only {ran} concrete armctl lines ran");
}

#[test]
fn every_script_the_readme_names_exists() {
    let text = readme();
    let mut seen = 0;
    for word in text.split(|c: char| c.is_whitespace() || c == '`' || c == '(' || c == ')') {
        if let Some(path) = word.strip_prefix("scripts/") {
            let path = path.trim_end_matches([',', '.', ';', ':']);
            if path.ends_with(".py") || path.ends_with(".sh") || path.ends_with(".cpp") {
                assert!(
                    root().join("scripts").join(path).is_file(),
                    "the README names scripts/{path}, which does not exist"
                );
                seen += 1;
            }
        }
    }
    assert!(seen > 3, "{seen}");
}
