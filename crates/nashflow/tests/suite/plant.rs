//! A digital player's plant taken out of it (`PlantSim`, what a plant process runs): against
//! the closed-form flow of a chain of integrators under a held input, and, handed to the
//! player only through its measurement, against the player that owns its plant.

use nashflow::graph::Player;
use nashflow::sampled::HeldInbox;
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, Measurement, PlantSim};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

fn shipped(name: &str, sets: &[&str]) -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
    Problem::load(&path, &sets).unwrap()
}

#[test]
fn a_chain_of_four_integrators_under_a_held_input_flows_as_its_closed_form() {
    // Example 2's generators: P'''' = u, from P = 100 at rest
    let p = shipped("paper-example2-state.toml", &[]);
    let cl = p.closed_loop();
    let stop = AtomicBool::new(false);
    let mut plant = PlantSim::new(cl, Player::new(0), &p.sim().solver, p.initial());
    let (u1, u2) = (3.0, -1.5);
    plant.advance(0.0, 0.4, &[u1], &stop, 1e10).unwrap();
    plant.advance(0.4, 1.0, &[u2], &stop, 1e10).unwrap();
    // closed form: after h1 under u1, x^(l) = u1 h1^(4−l)/(4−l)! (+100 for l = 0); then h2
    // under u2 by the Taylor polynomial
    let fact = |k: i32| (1..=k).product::<i32>() as f64;
    let (h1, h2) = (0.4f64, 0.6f64);
    let mid: Vec<f64> = (0..4)
        .map(|l| u1 * h1.powi(4 - l) / fact(4 - l) + if l == 0 { 100.0 } else { 0.0 })
        .collect();
    for l in 0..4 {
        let taylor: f64 = (0..4 - l)
            .map(|j| mid[(l + j) as usize] * h2.powi(j) / fact(j))
            .sum();
        let exact = taylor + u2 * h2.powi(4 - l) / fact(4 - l);
        let got = plant.state()[l as usize];
        assert!(
            (got - exact).abs() <= 1e-8 * exact.abs().max(1.0),
            "x^({l}): {got} vs {exact}"
        );
    }
    // the state law measures the whole chain
    assert_eq!(plant.measurement().len(), 4);
}

#[test]
fn a_player_fed_only_positions_by_a_plant_elsewhere_follows_the_player_that_owns_its_plant() {
    let p = shipped(
        "paper-example1-output.toml",
        &["controller.period=0.005", "controller.method=\"exact\""],
    );
    let cl = p.closed_loop();
    let (config, init) = (p.sim(), p.initial());
    let controller = config.sampling.controller.unwrap();
    let stop = AtomicBool::new(false);
    let held = HeldInbox::new(cl, init);
    let me = Player::new(2);
    let mut here = DigitalPlayer::new(cl, me, controller, &config.solver, init);
    let mut away = DigitalPlayer::new(cl, me, controller, &config.solver, init);
    away.plant_elsewhere();
    let mut plant = PlantSim::new(cl, me, &config.solver, init);
    // the output law measures the position alone: a plant that also sends its velocity is
    // refused before the controller reads anything
    assert_eq!(away.measurement_len(), 2, "a planar position");
    assert!(Measurement::new(&away, plant.state()).is_err());
    assert!(Measurement::new(&away, &[f64::NAN, 0.0]).is_err());
    for k in 0..200 {
        let (t0, t1) = (k as f64 * 0.005, (k + 1) as f64 * 0.005);
        here.sample(&held);
        away.sample_measured(Measurement::new(&away, plant.measurement()).unwrap(), &held);
        for (a, b) in here.input().iter().zip(away.input()) {
            assert!(
                (a - b).abs() <= 1e-6 * a.abs().max(1.0),
                "sample {k}: {a} vs {b}"
            );
        }
        here.advance(t0, t1, &[], &stop, 1e10, |_, _| {}).unwrap();
        away.advance(t0, t1, &[], &stop, 1e10, |_, _| {}).unwrap();
        plant.advance(t0, t1, away.input(), &stop, 1e10).unwrap();
    }
    // the plant: position and velocity (n·m = 4 entries)
    for (a, b) in here.state()[..4].iter().zip(plant.state()) {
        assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "{a} vs {b}");
    }
    // the controller's own states (y_i, x̂^i, the observer) agree to the integrators' tolerance
    let own = here.state().len();
    for j in 4..own {
        let (a, b) = (here.state()[j], away.state()[j]);
        assert!(
            (a - b).abs() <= 1e-6 * a.abs().max(1.0),
            "entry {j}: {a} vs {b}"
        );
    }
}

/// Under an Euler controller only the plant flows between samples: the player's plant is the
/// one a separate `PlantSim` integrates under the same held inputs, to the last bit (the same
/// system, the same solver, the same steps), and its controller's states shown on the grid
/// inside a period are those of the period's start.
#[test]
fn under_an_euler_controller_the_plant_alone_flows_between_samples() {
    let p = shipped(
        "paper-example2-output.toml",
        // below the Euler controller's largest stable period, 8.5e-4 s
        &["controller.period=0.0005", "controller.method=\"euler\""],
    );
    let cl = p.closed_loop();
    let (config, init) = (p.sim(), p.initial());
    let controller = config.sampling.controller.unwrap();
    let stop = AtomicBool::new(false);
    let held = HeldInbox::new(cl, init);
    let me = Player::new(1);
    let mut player = DigitalPlayer::new(cl, me, controller, &config.solver, init);
    let mut plant = PlantSim::new(cl, me, &config.solver, init);
    let n_p = plant.state().len();
    let mut moved = 0.0f64;
    for k in 0..300 {
        let (t0, t1) = (k as f64 * 0.0005, (k + 1) as f64 * 0.0005);
        player.sample(&held);
        let start = player.state().to_vec();
        let grid = [t0 + 0.0002, t0 + 0.0004];
        let mut shown = 0;
        player
            .advance(t0, t1, &grid, &stop, 1e10, |_, own| {
                assert_eq!(own[n_p..], start[n_p..], "sample {k}: the controller held");
                shown += 1;
            })
            .unwrap();
        assert_eq!(shown, 2);
        plant.advance(t0, t1, player.input(), &stop, 1e10).unwrap();
        assert_eq!(player.state()[..n_p], *plant.state(), "sample {k}");
        moved = moved.max((player.state()[0] - init[0]).abs());
    }
    assert!(moved > 1e-6, "the plant moved: {moved}");
    assert_eq!(player.stats().steps, plant.stats().steps);
}
