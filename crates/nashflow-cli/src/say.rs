//! Writing to standard output. A closed pipe (`nashflow examples | head -1`) ends the output
//! quietly and the command still finishes; any other write error (a full disk) fails the
//! command with exit 1 and says so. `println!` would panic on either.

use crate::exit::Failure;
use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once the reader of standard output has gone.
static CLOSED: AtomicBool = AtomicBool::new(false);

/// Writes `args` to standard output and flushes it.
///
/// # Errors
/// A write error other than a closed pipe.
pub fn write_out(args: std::fmt::Arguments<'_>) -> Result<(), Failure> {
    if CLOSED.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut out = std::io::stdout().lock();
    match out.write_fmt(args).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == ErrorKind::BrokenPipe => {
            CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(Failure::run(anyhow::anyhow!(
            "cannot write to standard output: {e}"
        ))),
    }
}

/// `print!` that returns a [`Failure`] instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::say::write_out(format_args!($($arg)*))
    };
}

/// `println!` that returns a [`Failure`] instead of panicking.
macro_rules! sayln {
    () => {
        $crate::say::write_out(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::say::write_out(format_args!("{}\n", format_args!($($arg)*)))
    };
}

pub(crate) use {say, sayln};
