//! The command line's reference, docs/cli.md, rendered from the real `Cli` (with
//! clap-markdown, from the help text itself, so no terminal's width enters it) and
//! held equal to the committed file; and the help's width and length held.

use std::path::Path;

use clap::CommandFactory;

use crate::{Cli, HELP_COLUMNS};

/// The committed reference.
const REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/cli.md");

/// The command that writes the reference again.
const REGENERATE: &str =
    "UPDATE_CLI_REFERENCE=1 cargo test -p tracker-app --bin tracker-app cli_reference";

/// The most lines the top level's help may have.
const TOP_LEVEL_LINES: usize = 60;

/// docs/cli.md as the command line now has it.
fn reference() -> String {
    let options = clap_markdown::MarkdownOptions::new()
        .title("The `tracker-app` command line".to_string())
        .show_footer(false);
    let body = clap_markdown::help_markdown_command_custom(&Cli::command(), &options);
    format!(
        "> Generated from the program's help by `{REGENERATE}`: edit the help, not this file.\n\n{body}"
    )
}

#[test]
fn the_committed_reference_is_the_generated_one() {
    let rendered = reference();
    let path = Path::new(REFERENCE);
    if std::env::var("UPDATE_CLI_REFERENCE").is_ok_and(|value| !value.is_empty() && value != "0") {
        std::fs::write(path, &rendered).expect("docs/cli.md written");
        return;
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    if committed != rendered {
        let line = committed
            .lines()
            .zip(rendered.lines())
            .position(|(old, new)| old != new)
            .unwrap_or_else(|| committed.lines().count().min(rendered.lines().count()));
        panic!(
            "docs/cli.md is not the command line's reference (the help changed?): from line \
             {}, it has\n  {:?}\nwhere the command line has\n  {:?}\nWrite it again with\n  \
             {REGENERATE}\nand commit it.",
            line + 1,
            committed.lines().nth(line).unwrap_or("(the end)"),
            rendered.lines().nth(line).unwrap_or("(the end)"),
        );
    }
}

/// The help `tracker-app ARGS` prints, at the widest it is wrapped to.
fn help(args: &[&str]) -> String {
    let error = Cli::command()
        .term_width(HELP_COLUMNS)
        .try_get_matches_from(std::iter::once("tracker-app").chain(args.iter().copied()))
        .expect_err("a help flag stops the parse");
    assert_eq!(
        error.kind(),
        clap::error::ErrorKind::DisplayHelp,
        "{args:?}"
    );
    error.to_string()
}

/// Every command's path below the top level, subcommands of subcommands too.
fn command_paths(command: &clap::Command, path: &[String], paths: &mut Vec<Vec<String>>) {
    for sub in command.get_subcommands() {
        let mut sub_path = path.to_vec();
        sub_path.push(sub.get_name().to_string());
        command_paths(sub, &sub_path, paths);
        paths.push(sub_path);
    }
}

#[test]
fn every_help_fits_the_columns() {
    let mut paths = vec![Vec::new()];
    command_paths(&Cli::command(), &[], &mut paths);
    assert!(paths.len() > 10, "{paths:?}");
    for path in paths {
        for flag in ["-h", "--help"] {
            let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
            args.push(flag);
            let text = help(&args);
            for line in text.lines() {
                assert!(
                    line.chars().count() <= HELP_COLUMNS,
                    "`tracker-app {}` has a line of {} columns:\n{line}",
                    args.join(" "),
                    line.chars().count()
                );
            }
        }
    }
}

#[test]
fn the_top_level_help_is_short() {
    for flag in ["-h", "--help"] {
        let text = help(&[flag]);
        let lines = text.lines().count();
        assert!(
            lines < TOP_LEVEL_LINES,
            "`tracker-app {flag}` has {lines} lines:\n{text}"
        );
        for needle in [
            "--backend sim",
            "--backend khepera",
            "Exit status: 0",
            "rehearse",
        ] {
            assert!(text.contains(needle), "`tracker-app {flag}` lacks {needle}");
        }
    }
}
