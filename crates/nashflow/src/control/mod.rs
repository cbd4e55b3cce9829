//! The distributed controller of the paper's Section 3.
//!
//! - [`hurwitz`]: the polynomial p(s) of eq. (cp) and its coefficients k_1..k_{n−1};
//! - [`estimator`]: the estimate dynamics (s.algc);
//! - [`law`]: what a control law is, the trait every law implements;
//! - [`state_law`]: the state-based law (s.alga)–(s.algb) and its gains;
//! - [`observer`]: the high-gain observer of the output-based law (o.al);
//! - [`first_order`]: how a first-order law drives players of order n (direct or cascade);
//! - [`consensus_gradient`]: the baseline of Ye & Hu (2017);
//! - [`augmented_gradient`]: the baseline of Gadjov & Pavel (2019);
//! - [`gradient_play`]: the full-information reference (not distributed);
//! - [`keys`]: how a law reads its scenario keys, and its registry entry;
//! - [`registry`]: the laws scenario files name beyond the paper's two.

pub mod augmented_gradient;
pub mod consensus_gradient;
pub mod estimator;
pub mod first_order;
pub mod gradient_play;
pub mod hurwitz;
pub mod keys;
pub mod law;
pub mod observer;
pub mod registry;
pub mod state_law;

pub use augmented_gradient::AugmentedGradient;
pub use consensus_gradient::ConsensusGradient;
pub use estimator::{EstimatorKind, Message, estimator_kind_rhs_into, estimator_rhs_into};
pub use first_order::{Apply, ApplyError, FirstOrder, Velocity, VelocityInput};
pub use gradient_play::GradientPlay;
pub use hurwitz::{HurwitzError, HurwitzPolynomial};
pub use keys::{LawEntry, LawKeyError, LawKeys};
pub use law::{Derivatives, Law, LawInput};
pub use observer::Observer;
pub use registry::LAWS;
pub use state_law::{Gains, GainsError, StateLaw};
