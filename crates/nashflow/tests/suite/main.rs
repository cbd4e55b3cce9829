//! The library's integration tests, one module per subject, built as one test binary
//! (one compile and one link of the library and its dependencies, where a file per binary
//! made twelve).

mod baselines;
mod check;
mod common;
mod examples_run;
mod formulas;
mod generators;
mod limits;
mod oracles;
mod output_law;
mod paper_example2;
mod plant;
mod roundtrip;
mod sampled;
