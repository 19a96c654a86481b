//! The `moment-servo` command line: parse, call the library, write files.

use std::process::ExitCode;

fn main() -> ExitCode {
    moment_servo::cli::main()
}
