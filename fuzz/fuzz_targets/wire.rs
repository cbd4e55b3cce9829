//! The agents' message decoder on arbitrary bytes: it never panics, and whatever it accepts
//! re-encodes to bytes it accepts again as the same message (with the next sequence number).
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashflow_agent::wire::{Message, Receiver};

fuzz_target!(|data: &[u8]| {
    let mut rx = Receiver::new("r1", 3, 2);
    if let Ok(m) = rx.accept(1, data) {
        let Some(seq) = m.seq.checked_add(1) else { return };
        let next = Message { seq, ..m };
        assert_eq!(rx.accept(1, &next.encode()), Ok(next));
    }
});
