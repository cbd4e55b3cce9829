//! The agents' message decoder on arbitrary bytes: it never panics, and whatever it accepts
//! re-encodes to bytes it accepts again as the same message (with the next sequence number);
//! nor do the checks of the plant exchange (measurements and actuations).
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashflow_agent::plant::{Actuation, Measured};
use nashflow_agent::wire::{Message, Receiver};

fuzz_target!(|data: &[u8]| {
    let _ = Measured::accept(data, "r1", 0, 2);
    let _ = Actuation::accept(data, "r1", 0, 2);
    let mut rx = Receiver::new("r1", 3, 2);
    if let Ok(m) = rx.accept(1, data) {
        let Some(seq) = m.seq.checked_add(1) else { return };
        let next = Message { seq, ..m };
        assert_eq!(rx.accept(1, &next.encode()), Ok(next));
    }
});
