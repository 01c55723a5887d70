//! A guide's runnable blocks: each shell block after a `<!-- ci: run -->` line, run
//! in order with bash in one scratch directory (where the repository's `config/` is
//! linked, as at the repository's root), the release binaries first on PATH, as a
//! user has them after the install step.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};

const MARK: &str = "<!-- ci: run -->";

/// The blocks marked to run, each with the line its code starts on.
pub fn marked_blocks(text: &str) -> Result<Vec<(usize, String)>> {
    let lines: Vec<&str> = text.lines().collect();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim() != MARK {
            i += 1;
            continue;
        }
        let fence = i + 1;
        if lines.get(fence).is_none_or(|l| l.trim() != "```sh") {
            bail!("line {}: `{MARK}` is not followed by a ```sh block", i + 1);
        }
        let Some(end) = lines[fence + 1..].iter().position(|l| l.trim() == "```") else {
            bail!("line {}: the block is never closed", fence + 1);
        };
        let code = lines[fence + 1..fence + 1 + end].join("\n");
        blocks.push((fence + 2, code + "\n"));
        i = fence + 1 + end + 1;
    }
    Ok(blocks)
}

pub fn run(root: &Path, guide: &Path) -> Result<()> {
    let path = root.join(guide);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let blocks = marked_blocks(&text).with_context(|| guide.display().to_string())?;
    if blocks.is_empty() {
        bail!("{}: no block is marked `{MARK}`", guide.display());
    }
    crate::build_release(root, &["tracker-app", "khepera-emu"])?;
    let scratch = root.join("target/xtask-guide");
    if scratch.exists() {
        std::fs::remove_dir_all(&scratch)
            .with_context(|| format!("cannot empty {}", scratch.display()))?;
    }
    std::fs::create_dir_all(&scratch)?;
    std::os::unix::fs::symlink(root.join("config"), scratch.join("config"))
        .context("cannot link config/ into the scratch directory")?;
    let bin = crate::runs::release_dir(root);
    let path_var = match std::env::var_os("PATH") {
        Some(path) => {
            let mut dirs = vec![bin];
            dirs.extend(std::env::split_paths(&path));
            std::env::join_paths(dirs)?
        }
        None => bin.into_os_string(),
    };
    for (line, code) in &blocks {
        eprintln!("xtask: {} line {line}:\n{code}", guide.display());
        let status = Command::new("bash")
            .args(["-euo", "pipefail", "-c", code])
            .current_dir(&scratch)
            .env("PATH", &path_var)
            .status()
            .context("cannot run bash")?;
        if !status.success() {
            bail!(
                "{} line {line}: the block failed ({status})",
                guide.display()
            );
        }
    }
    eprintln!("xtask: {} blocks of {} ran", blocks.len(), guide.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_marked_shell_blocks_are_taken_with_their_lines() {
        let text =
            "intro\n```sh\nnot marked\n```\n<!-- ci: run -->\n```sh\necho one\necho two\n```\n";
        let blocks = marked_blocks(text).expect("well formed");
        assert_eq!(blocks, vec![(7, "echo one\necho two\n".to_string())]);
        let unfenced = "<!-- ci: run -->\ntext\n";
        assert!(marked_blocks(unfenced).is_err());
        let unclosed = "<!-- ci: run -->\n```sh\necho\n";
        assert!(marked_blocks(unclosed).is_err());
    }
}
