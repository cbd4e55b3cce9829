//! The channel of `[network]`: what happens to a message between its sender and a receiver.
//! Gaussian noise of standard deviation σ is added to every transmitted value, then each value
//! is rounded to the nearest multiple of q; the message is lost on a link with probability p
//! (Bernoulli) or by a Gilbert–Elliott chain per link, stepped at each transmission on it
//! (good → bad with p_bad, bad → good with p_good, lost with loss_bad in the bad state); and
//! it arrives τ later, τ constant or drawn uniformly in [lo, hi] per message.
//!
//! One implementation for the simulator's message process and for the networked agents, so
//! that a model is drawn the same way everywhere. Each kind of draw (delay, loss, noise) has
//! its own seeded stream, taken in the order the caller asks, so a run is reproducible bit
//! for bit from its seeds.

use super::{Delay, Loss, Network};
use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};

/// The draws of one channel: its model, its random streams and each link's Gilbert–Elliott
/// state.
#[derive(Debug)]
pub struct Channel {
    delay: Delay,
    loss: Loss,
    noise: Option<(f64, u64)>,
    quantise: Option<f64>,
    delay_rng: Option<ChaCha8Rng>,
    loss_rng: Option<ChaCha8Rng>,
    noise_rng: Option<ChaCha8Rng>,
    /// Gilbert–Elliott state per link (true: bad; every link starts good).
    bad: Vec<bool>,
}

impl Channel {
    /// The channel of `network` over `links` links, its streams seeded by the network's seeds
    /// plus `stream` (0 for the simulator's one process; a receiver's 1-based index for an
    /// agent, so that agents draw independently).
    pub fn new(network: &Network, links: usize, stream: u64) -> Channel {
        let seeded = |seed: u64| Some(ChaCha8Rng::seed_from_u64(seed.wrapping_add(stream)));
        Channel {
            delay_rng: match network.delay {
                Delay::Uniform { seed, .. } => seeded(seed),
                Delay::Constant(_) => None,
            },
            loss_rng: match network.loss {
                Loss::Bernoulli { seed, .. } | Loss::Gilbert { seed, .. } => seeded(seed),
                Loss::None => None,
            },
            noise_rng: network.noise.and_then(|(_, seed)| seeded(seed)),
            delay: network.delay.clone(),
            loss: network.loss.clone(),
            noise: network.noise,
            quantise: network.quantise,
            bad: match network.loss {
                Loss::Gilbert { .. } => vec![false; links],
                Loss::None | Loss::Bernoulli { .. } => Vec::new(),
            },
        }
    }

    /// Applies the noise, then the quantisation, to the transmitted `values` in place.
    pub fn corrupt(&mut self, values: &mut [f64]) {
        if let (Some(rng), Some((std, _))) = (&mut self.noise_rng, self.noise) {
            for v in values.iter_mut() {
                *v += std * rng.sample::<f64, _>(rand_distr::StandardNormal);
            }
        }
        if let Some(q) = self.quantise {
            for v in values.iter_mut() {
                *v = (*v / q).round() * q;
            }
        }
    }

    /// Whether the transmission on `link` is lost (one draw, or one step of the link's chain
    /// and a draw in the bad state).
    pub fn lost(&mut self, link: usize) -> bool {
        let rng = self.loss_rng.as_mut();
        match (&self.loss, rng) {
            (Loss::None, _) | (_, None) => false,
            (Loss::Bernoulli { p, .. }, Some(rng)) => rng.random_bool(*p),
            (
                Loss::Gilbert {
                    p_bad,
                    p_good,
                    loss_bad,
                    ..
                },
                Some(rng),
            ) => {
                let bad = &mut self.bad[link];
                let flip = if *bad { *p_good } else { *p_bad };
                if rng.random_bool(flip) {
                    *bad = !*bad;
                }
                *bad && rng.random_bool(*loss_bad)
            }
        }
    }

    /// The delay of the next message, τ.
    pub fn delay(&mut self) -> f64 {
        match (&self.delay, &mut self.delay_rng) {
            (Delay::Constant(tau), _) => *tau,
            (Delay::Uniform { lo, hi, .. }, Some(rng)) if hi > lo => rng.random_range(*lo..=*hi),
            (Delay::Uniform { lo, .. }, _) => *lo,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn network(loss: Loss) -> Network {
        Network {
            loss,
            ..Network::every(0.1)
        }
    }

    #[test]
    fn bernoulli_loses_its_share_and_none_loses_nothing() {
        let mut c = Channel::new(&network(Loss::Bernoulli { p: 0.3, seed: 7 }), 2, 0);
        let lost = (0..20_000).filter(|k| c.lost(k % 2)).count() as f64 / 20_000.0;
        assert!((lost - 0.3).abs() < 0.02, "{lost}");
        let mut none = Channel::new(&network(Loss::None), 2, 0);
        assert!((0..1000).all(|k| !none.lost(k % 2)));
    }

    #[test]
    fn gilbert_elliott_loses_its_stationary_share_in_bursts_per_link() {
        // stationary P(bad) = p_bad / (p_bad + p_good) = 0.2; lost = 0.2 · 0.9
        let loss = Loss::Gilbert {
            p_bad: 0.05,
            p_good: 0.2,
            loss_bad: 0.9,
            seed: 3,
        };
        let mut c = Channel::new(&network(loss), 1, 0);
        let draws: Vec<bool> = (0..100_000).map(|_| c.lost(0)).collect();
        let share = draws.iter().filter(|&&l| l).count() as f64 / draws.len() as f64;
        assert!((share - 0.18).abs() < 0.02, "{share}");
        // bursts: a loss follows a loss far more often than the share
        let pairs = draws.windows(2).filter(|w| w[0]).count() as f64;
        let after = draws.windows(2).filter(|w| w[0] && w[1]).count() as f64;
        assert!(after / pairs > 0.6, "{}", after / pairs);
    }

    #[test]
    fn the_stream_offsets_the_seeds_and_quantisation_rounds() {
        let net = Network {
            delay: Delay::Uniform {
                lo: 0.0,
                hi: 1.0,
                seed: 5,
            },
            quantise: Some(0.25),
            ..Network::every(0.1)
        };
        let (mut a, mut b) = (Channel::new(&net, 1, 0), Channel::new(&net, 1, 1));
        let (da, db) = (a.delay(), b.delay());
        assert!(da != db && (0.0..=1.0).contains(&da), "{da} {db}");
        let mut values = [0.3, -0.13, 1.0];
        a.corrupt(&mut values);
        assert_eq!(values, [0.25, -0.25, 1.0]);
    }
}
