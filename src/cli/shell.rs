//! `spt-vcc completions SHELL` and `spt-vcc man`: generated from the same clap definition
//! the parser uses, so they list exactly the commands and options this binary takes.

use clap::{Args, CommandFactory};
use std::io::Write;
use std::path::PathBuf;

/// `completions`' arguments.
#[derive(Args)]
pub struct CompletionsArgs {
    /// The shell to write the completion script for.
    pub shell: clap_complete::Shell,
}

/// `man`'s arguments.
#[derive(Args)]
pub struct ManArgs {
    /// Write spt-vcc.1 and a page per command (spt-vcc-run.1, …) into this folder instead of
    /// printing spt-vcc.1.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The completion script on stdout (the README says where each shell looks for it).
pub fn completions(a: CompletionsArgs) -> anyhow::Result<()> {
    let mut cmd = super::Cli::command();
    let mut out = std::io::stdout().lock();
    clap_complete::generate(a.shell, &mut cmd, "spt-vcc", &mut out);
    out.flush()?;
    Ok(())
}

/// The manual page (roff) on stdout, or every page into `--out`.
pub fn man(a: ManArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let cmd = super::Cli::command();
    match a.out {
        Some(dir) => {
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("man --out: cannot create {}", dir.display()))?;
            clap_mangen::generate_to(cmd, &dir)
                .with_context(|| format!("man --out: cannot write into {}", dir.display()))?;
        }
        None => {
            let mut out = std::io::stdout().lock();
            clap_mangen::Man::new(cmd).render(&mut out)?;
            out.flush()?;
        }
    }
    Ok(())
}
