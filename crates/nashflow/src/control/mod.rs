//! The distributed controller of the paper's Section 3.
//!
//! - [`hurwitz`]: the polynomial p(s) of eq. (cp) and its coefficients k_1..k_{n−1};
//! - [`estimator`]: the estimate dynamics (s.algc);
//! - [`law`]: what a control law is, the trait every law implements;
//! - [`state_law`]: the state-based law (s.alga)–(s.algb) and its gains;
//! - [`observer`]: the high-gain observer of the output-based law (o.al).

pub mod estimator;
pub mod hurwitz;
pub mod law;
pub mod observer;
pub mod state_law;

pub use estimator::{Message, estimator_rhs_into};
pub use hurwitz::{HurwitzError, HurwitzPolynomial};
pub use law::{Derivatives, Law, LawInput};
pub use observer::Observer;
pub use state_law::{Gains, GainsError, StateLaw};
