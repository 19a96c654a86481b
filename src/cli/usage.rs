//! The usage guide, `docs/guides/usage.md`, generated from the clap
//! definitions so that it cannot drift from them: every subcommand's about
//! line and long help (`moment-servo SUBCOMMAND --help`), with the prose of
//! `src/cli/usage/*.md` that the help does not carry. `tests/usage_doc.rs`
//! checks the file against [`usage_markdown`];
//! `MS_BLESS=1 cargo test --test usage_doc` rewrites it.

use super::Cli;
use clap::CommandFactory;

/// The width the help is wrapped to.
const WIDTH: usize = 100;

/// Before the subcommands: building, the shipped data, the builds, the
/// image sources.
const INTRO: &str = include_str!("usage/intro.md");

/// After the subcommands: bad input.
const OUTRO: &str = include_str!("usage/outro.md");

/// Each subcommand's prose and examples, between its about line and its help.
const NOTES: &[(&str, &str)] = &[
    ("inspect", include_str!("usage/inspect.md")),
    ("render", include_str!("usage/render.md")),
    ("grid", include_str!("usage/grid.md")),
    ("train", include_str!("usage/train.md")),
    ("tabulate", include_str!("usage/tabulate.md")),
    ("eval", include_str!("usage/eval.md")),
    ("run", include_str!("usage/run.md")),
    ("compare", include_str!("usage/compare.md")),
    ("serve-sim", include_str!("usage/serve_sim.md")),
    ("ros2", include_str!("usage/ros2.md")),
    ("sweep", include_str!("usage/sweep.md")),
    ("merge", include_str!("usage/merge.md")),
    ("keygen", include_str!("usage/keygen.md")),
];

/// The usage guide in Markdown: the subcommands of this build (the default
/// build, feature `sim`, has them all; the `hardware` feature adds none, its
/// options parse in every build).
pub fn usage_markdown() -> String {
    let mut cli = Cli::command().bin_name("moment-servo").color(clap::ColorChoice::Never).term_width(0);
    cli.build();
    let mut md = String::from(
        "<!-- Generated from the command line's definitions (src/cli/) and the prose of src/cli/usage/*.md:\n     \
         edit those, then `MS_BLESS=1 cargo test --test usage_doc` rewrites this file. -->\n\n",
    );
    md.push_str(INTRO.trim_end());
    md.push_str("\n\n## Subcommands\n\n`moment-servo --help`:\n\n");
    md.push_str(&help_block(&cli));
    sections(&mut md, &cli, "", 3);
    md.push('\n');
    md.push_str(OUTRO.trim_end());
    md.push('\n');
    md
}

/// A section per subcommand of `cmd` (shown, other than `help`), and below
/// it one per nested subcommand, a heading level down.
fn sections(md: &mut String, cmd: &clap::Command, parent: &str, level: usize) {
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help" && !s.is_hide_set()) {
        let name = if parent.is_empty() { sub.get_name().to_string() } else { format!("{parent} {}", sub.get_name()) };
        md.push_str(&format!("\n{} {name}\n\n", "#".repeat(level.min(6))));
        if let Some(about) = sub.get_long_about().or(sub.get_about()) {
            // clap drops a one-line doc comment's final period; prose has one.
            let about = about.to_string();
            let about = about.trim();
            md.push_str(about);
            md.push_str(if about.ends_with(['.', '!', '?', ':']) { "\n\n" } else { ".\n\n" });
        }
        if let Some((_, notes)) = NOTES.iter().find(|(n, _)| *n == name).filter(|(_, t)| !t.trim().is_empty()) {
            md.push_str(notes.trim());
            md.push_str("\n\n");
        }
        md.push_str(&format!("`moment-servo {name} --help`:\n\n"));
        md.push_str(&help_block(&sub.clone().about(None).long_about(None)));
        sections(md, sub, &name, level + 1);
    }
}

/// The long help of `cmd` as a ```text block, wrapped to [`WIDTH`].
fn help_block(cmd: &clap::Command) -> String {
    let help = cmd.clone().render_long_help().to_string();
    let mut out = String::from("```text\n");
    for line in help.trim_end().lines() {
        wrap(line.trim_end(), &mut out);
    }
    out.push_str("```\n");
    out
}

/// Appends `line` wrapped at spaces to [`WIDTH`] columns. A continuation is
/// indented under the text it continues: the column after a two-space gap
/// (a command's or an option's about), after a list item's `- `, else the
/// line's own indent. clap wraps only with its `wrap_help` feature, so the
/// wrapping is done here, the same in every build.
fn wrap(line: &str, out: &mut String) {
    if line.chars().count() <= WIDTH {
        out.push_str(line);
        out.push('\n');
        return;
    }
    let lead = line.len() - line.trim_start().len();
    let text = &line[lead..];
    let hang = match text.find("  ").filter(|&gap| gap < WIDTH / 2) {
        Some(gap) => lead + gap + text[gap..].len() - text[gap..].trim_start().len(),
        None if text.starts_with("- ") => lead + 2,
        None => lead,
    };
    let mut current = line[..lead].to_string();
    let mut empty = true;
    let mut rest = text;
    // The first line keeps its own spacing up to the hanging column.
    if hang > lead {
        current.push_str(&line[lead..hang]);
        rest = &line[hang..];
    }
    for word in rest.split(' ').filter(|w| !w.is_empty()) {
        let fits = current.chars().count() + usize::from(!empty) + word.chars().count() <= WIDTH;
        if !empty && !fits {
            out.push_str(&current);
            out.push('\n');
            current = " ".repeat(hang);
            empty = true;
        }
        if !empty {
            current.push(' ');
        }
        current.push_str(word);
        empty = false;
    }
    out.push_str(&current);
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_lines_wrap_under_their_text() {
        let mut out = String::new();
        let words = "word ".repeat(40);
        wrap(&format!("  eval     {words}"), &mut out);
        assert!(out.lines().all(|l| l.len() <= WIDTH), "{out}");
        assert!(out.lines().skip(1).all(|l| l.starts_with(&" ".repeat(11)) && !l.starts_with(&" ".repeat(12))), "{out}");
        let mut out = String::new();
        wrap(&format!("          - nn: {words}"), &mut out);
        assert!(out.lines().skip(1).all(|l| l.starts_with(&" ".repeat(12)) && !l.starts_with(&" ".repeat(13))), "{out}");
    }

    /// Every note is a subcommand's (a renamed subcommand would lose its prose).
    #[cfg(feature = "sim")]
    #[test]
    fn every_note_is_a_subcommands() {
        let cli = Cli::command();
        for (name, _) in NOTES {
            assert!(cli.find_subcommand(name).is_some(), "src/cli/usage/: notes for `{name}`, which is no subcommand");
        }
    }
}
