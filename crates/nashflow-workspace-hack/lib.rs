//! No code: this crate only unifies the features of nashflow's dependencies across the
//! workspace's packages (see its Cargo.toml).
