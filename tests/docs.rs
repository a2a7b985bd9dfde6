//! The README and docs/ stay true to the repository: every results table marked as coming
//! from `spt-vcc report` is exactly what the command prints on the committed results, every
//! relative link resolves, and the text carries no work history.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

mod common;
use common::{root, spt_vcc};

/// README.md and every page under docs/.
fn pages() -> Vec<PathBuf> {
    let mut v = vec![root().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    v.extend(docs);
    v
}

const OPEN: &str = "<!-- report ";
const CLOSE: &str = "<!-- /report -->";

/// (the `report` arguments, the text between the markers) for each marked table of a page.
fn marked_tables(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(a) = rest.find(OPEN) {
        let after = &rest[a + OPEN.len()..];
        let end_tag = after.find("-->").expect("an unclosed report marker");
        let dir = after[..end_tag].trim().to_string();
        let body_start = &after[end_tag + 3..];
        let b = body_start
            .find(CLOSE)
            .expect("a report marker without its close");
        out.push((dir, body_start[..b].trim().to_string()));
        rest = &body_start[b + CLOSE.len()..];
    }
    out
}

#[test]
fn committed_tables_are_what_report_prints() {
    let mut seen = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for (dir, body) in marked_tables(&text) {
            let out = spt_vcc()
                .current_dir(root())
                .arg("report")
                .args(dir.split_whitespace())
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "spt-vcc report {dir} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let printed = String::from_utf8(out.stdout).unwrap();
            assert_eq!(
                body,
                printed.trim(),
                "{}: the table from {dir} differs from `spt-vcc report {dir}`; paste its output",
                page.display()
            );
            seen += 1;
        }
    }
    assert!(
        seen >= 2,
        "expected the README's and docs/results.md's tables"
    );
}

#[test]
fn relative_links_resolve() {
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let base = page.parent().unwrap();
        let mut rest = text.as_str();
        while let Some(a) = rest.find("](") {
            let after = &rest[a + 2..];
            let b = after.find(')').unwrap_or(after.len());
            let target = after[..b].split('#').next().unwrap().trim();
            rest = &after[b..];
            if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            assert!(
                !target.contains("shared/"),
                "{} links {target}: a clone does not have ../shared",
                page.display()
            );
            assert!(
                base.join(target).exists(),
                "{} links {target}, which does not exist",
                page.display()
            );
        }
    }
}

#[test]
fn readme_is_short() {
    let n = std::fs::read_to_string(root().join("README.md"))
        .unwrap()
        .lines()
        .count();
    assert!(
        n <= 300,
        "README.md has {n} lines; the rest belongs in docs/"
    );
}

/// Work-history markers: a numbered work period, an issue number, a date, a clock time in UTC.
fn history_marker(line: &str) -> Option<&'static str> {
    let lower = line.to_lowercase();
    let words: Vec<&str> = lower
        .split(|c: char| !c.is_alphanumeric() && c != '-')
        .collect();
    // A word followed by a number: "session 4", "issues 28".
    let numbered = [
        ("session", "a numbered work period"),
        ("issue", "an issue number"),
    ];
    for w in words.windows(2) {
        let is_number = !w[1].is_empty() && w[1].chars().all(|c| c.is_ascii_digit());
        for (word, marker) in numbered {
            if is_number && w[0].strip_suffix('s').unwrap_or(w[0]) == word {
                return Some(marker);
            }
        }
    }
    let bytes = line.as_bytes();
    for i in 0..bytes.len().saturating_sub(9) {
        let d = |k: usize| bytes[i + k].is_ascii_digit();
        if d(0)
            && d(1)
            && d(2)
            && d(3)
            && bytes[i + 4] == b'-'
            && d(5)
            && d(6)
            && bytes[i + 7] == b'-'
            && d(8)
            && d(9)
        {
            return Some("a date");
        }
    }
    if line.contains(" UTC") {
        return Some("a clock time");
    }
    None
}

fn files_under(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files_under(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

#[test]
fn text_carries_no_work_history() {
    let mut files = pages();
    files_under(&root().join("presets"), "toml", &mut files);
    files_under(&root().join("src"), "rs", &mut files);
    let mut found = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for (k, line) in text.lines().enumerate() {
            if let Some(what) = history_marker(line) {
                found.push(format!(
                    "{}:{}: {what}: {}",
                    f.display(),
                    k + 1,
                    line.trim()
                ));
            }
        }
    }
    assert!(
        found.is_empty(),
        "work history in the text:\n{}",
        found.join("\n")
    );
}

#[test]
fn history_markers_are_recognised() {
    assert!(history_marker("measured in session 12 on the host").is_some());
    assert!(history_marker("**Session 4 (x)**").is_some());
    assert!(history_marker("on 2026-12-12 it ran").is_some());
    assert!(history_marker("at 14:25 UTC").is_some());
    assert!(history_marker("# Cross-check against LIGGGHTS (issue 28)").is_some());
    assert!(history_marker("a session of the TUI").is_none());
    assert!(history_marker("an open issue, 28 cases").is_none());
    assert!(history_marker("seeds 1-3, 0.30 m").is_none());
}
