//! Empty: a build script makes cargo honour the `[build-dependencies]` of this crate, which
//! unify the features of what build scripts and proc-macros are compiled with.

fn main() {}
