//! The Rust-API example runs and converges, as part of the test suite.

#[path = "../examples/custom_game.rs"]
#[allow(dead_code)]
mod custom_game;

#[test]
fn custom_game_example_runs() {
    custom_game::main().unwrap();
}
