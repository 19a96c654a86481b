//! docs/guides/usage.md is generated from the command line's definitions
//! (`moment_servo::cli::usage_markdown`): this test fails when the file and
//! the definitions differ. `MS_BLESS=1 cargo test --test usage_doc` rewrites
//! the file. The default build (feature `sim`) has every subcommand.

#![cfg(feature = "sim")]

use std::path::Path;

#[test]
fn usage_md_is_generated_from_the_cli() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/guides/usage.md");
    let want = moment_servo::cli::usage_markdown();
    if std::env::var_os("MS_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &want).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
        return;
    }
    let have = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    if have != want {
        let line = have.lines().zip(want.lines()).position(|(a, b)| a != b).unwrap_or(have.lines().count().min(want.lines().count()));
        let shown = |text: &str| text.lines().nth(line).unwrap_or("(end of file)").to_string();
        panic!(
            "docs/guides/usage.md is not what the command line's definitions generate (first difference at line {}):\n  \
             file:      {}\n  generated: {}\n\
             Edit the clap definitions in src/cli/ or the prose in src/cli/usage/*.md, never the file itself, \
             and regenerate it with\n  MS_BLESS=1 cargo test --locked --test usage_doc",
            line + 1,
            shown(&have),
            shown(&want),
        );
    }
}
