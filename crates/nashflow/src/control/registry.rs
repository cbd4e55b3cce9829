//! The laws scenario files can name by `algorithm.kind`, beyond the paper's two (which the
//! scenario layer builds itself, with their observer): one entry per law ([`LawEntry`], in
//! [`super::keys`]), each reading its own keys. A new law is its file and its line in [`LAWS`].

use super::keys::LawEntry;
use super::{augmented_gradient, consensus_gradient, gradient_play};

/// Every law beyond the paper's two.
pub const LAWS: &[LawEntry] = &[
    gradient_play::ENTRY,
    consensus_gradient::ENTRY,
    augmented_gradient::ENTRY,
];

/// The entry of `kind`, if there is one.
pub fn find(kind: &str) -> Option<&'static LawEntry> {
    LAWS.iter().find(|e| e.kind == kind)
}
