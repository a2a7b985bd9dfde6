//! Puts the git commit that built the binary in `SPT_VCC_COMMIT` (for `--version`), or
//! "unknown" outside a checkout (a source tarball, `cargo install` from a registry).

use std::path::PathBuf;
use std::process::Command;

/// The package's folder as cargo names it when it runs this script. Not `env!`: that is
/// fixed when the script is compiled, and cargo reuses the compiled script for a checkout of
/// the same package at another path that shares the target folder.
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(|| PathBuf::from("."), PathBuf::from)
}

/// `git ARGS` in the package's folder, its trimmed output if it succeeded.
fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(manifest_dir())
        .output()
        .ok()?;
    let text = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (out.status.success() && !text.is_empty()).then_some(text)
}

fn main() {
    let commit = git(&["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=SPT_VCC_COMMIT={commit}");
    // Rerun when HEAD moves: HEAD itself (a checkout) and the branch it points to (a commit).
    // Only files that exist: cargo reruns every build for a missing one. A worktree's HEAD
    // is not under ./.git, so git names the paths.
    let mut watched = vec!["HEAD".to_string(), "packed-refs".to_string()];
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watched.push(branch);
    }
    for name in watched {
        if let Some(path) = git(&["rev-parse", "--path-format=absolute", "--git-path", &name]) {
            if std::path::Path::new(&path).exists() {
                println!("cargo:rerun-if-changed={path}");
            }
        }
    }
    // A checkout's HEAD is watched even when git failed this time (a lock held by a commit
    // under way), so the next commit reruns this script instead of keeping "unknown".
    let git_dir = manifest_dir().join(".git");
    let head = git_dir.join("HEAD");
    if head.exists() {
        println!("cargo:rerun-if-changed={}", head.display());
        let branch = std::fs::read_to_string(&head)
            .ok()
            .and_then(|t| t.strip_prefix("ref: ").map(|r| git_dir.join(r.trim())));
        if let Some(b) = branch.filter(|b| b.exists()) {
            println!("cargo:rerun-if-changed={}", b.display());
        }
    }
    // Without a git checkout, the build script's own file is the only input.
    println!("cargo:rerun-if-changed=build.rs");
}
