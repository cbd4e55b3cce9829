//! The distributed controller of the paper's Section 3.
//!
//! - [`hurwitz`]: the polynomial p(s) of eq. (cp) and its coefficients k_1..k_{n−1};
//! - [`estimator`]: the estimate dynamics (s.algc);
//! - [`law`]: the state-based law (s.alga)–(s.algb) and its gains;
//! - [`observer`]: the high-gain observer of the output-based law (o.al).

pub mod estimator;
pub mod hurwitz;
pub mod law;
pub mod observer;

pub use estimator::{Message, estimator_rhs_into};
pub use hurwitz::{HurwitzError, HurwitzPolynomial};
pub use law::{Gains, GainsError, StateLaw};
pub use observer::Observer;
