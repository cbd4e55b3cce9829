//! `nashflow completions SHELL` and `nashflow man`: generated from the clap definition of the
//! commands, so that they never drift from the flags.

use crate::exit::Failure;
use crate::say::say;

/// Prints the completion script of `shell` for `command`.
pub fn completions(shell: clap_complete::Shell, mut command: clap::Command) -> Result<(), Failure> {
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut command, "nashflow", &mut script);
    say!("{}", String::from_utf8_lossy(&script))
}

/// Prints the man page (roff) of `command`.
pub fn man(command: clap::Command) -> Result<(), Failure> {
    let mut page = Vec::new();
    clap_mangen::Man::new(command)
        .render(&mut page)
        .map_err(Failure::run)?;
    say!("{}", String::from_utf8_lossy(&page))
}
