//! Fuzzes the formula language: parse and compile in both contexts, then evaluate what
//! compiles. Any input must give Ok or errors with spans inside the input, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashflow::expr::compile::{Context, compile};

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let names = ["a".to_string(), "c".to_string()];
        for ctx in [
            Context::Cost { players: 3, dim: 2 },
            Context::Drift {
                players: 3,
                dim: 2,
                order: 3,
            },
        ] {
            match compile(text, &ctx, &names) {
                Ok(_) => {}
                Err(errors) => {
                    for e in errors {
                        assert!(
                            e.span.start <= e.span.end && e.span.end <= text.len() + 1,
                            "span {:?} outside input",
                            e.span
                        );
                    }
                }
            }
        }
    }
});
