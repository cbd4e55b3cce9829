//! A plant process of your own, for `nashflow launch --external-plant I --plant-program …`:
//! player I's plant as a chain of integrators x^(n) = u (the turbine generators of the
//! paper's Example 2 are n = 4, the vehicles of Example 1 n = 2), flowed in closed form
//! between samples, with nothing of nashflow's simulator. It reads the scenario the launcher
//! gives it for n, m, its initial state and what its controller may measure (x alone under
//! the output law), then speaks the plant exchange of docs/agents.md through
//! `nashflow_agent::plant::PlantLink`.
//!
//! Build: `cargo build --release --examples -p nashflow-agent-bin`; run:
//! `nashflow launch scenarios/paper-example2-state.toml --external-plant 1 --plant-program
//! target/release/examples/integrator_plant --set controller.period=0.01 …`.

use clap::Parser;
use nashflow_agent::plant::{PlantArgs, PlantLink};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// The arguments every plant program is started with.
#[derive(Parser)]
struct Args {
    /// The resolved scenario (TOML).
    scenario: PathBuf,
    /// The player (1-based).
    #[arg(long)]
    player: usize,
    /// The run's id.
    #[arg(long)]
    run: String,
    /// The run's secret file.
    #[arg(long)]
    secret: PathBuf,
    /// The agent's endpoint.
    #[arg(long)]
    connect: Vec<String>,
}

/// Player i's chain: x^(l) for l < n, each of m components, flat by level.
struct Chain {
    order: usize,
    dim: usize,
    x: Vec<f64>,
}

impl Chain {
    /// Flows the chain for `h` seconds under the constant input `u`, exactly:
    /// x^(l)(t + h) = Σ_{j < n−l} x^(l+j)(t) h^j / j! + u h^(n−l) / (n−l)!.
    fn flow(&mut self, h: f64, u: &[f64]) {
        let (n, m) = (self.order, self.dim);
        let old = self.x.clone();
        for l in 0..n {
            for c in 0..m {
                let mut term = 1.0; // h^j / j!
                let mut sum = 0.0;
                for j in 0..n - l {
                    sum += old[(l + j) * m + c] * term;
                    term *= h / (j + 1) as f64;
                }
                self.x[l * m + c] = sum + u[c] * term;
            }
        }
    }
}

/// The chain of player `i` (0-based) and its measurement length, from the resolved scenario.
fn read(path: &PathBuf, i: usize) -> Result<(Chain, usize), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let doc: toml::Table = text
        .parse()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let get = |section: &str, key: &str| doc.get(section).and_then(|s| s.get(key));
    if get("dynamics", "kind").and_then(|v| v.as_str()) != Some("integrator") {
        return Err("dynamics.kind: this plant is a chain of integrators".into());
    }
    let order = get("dynamics", "order")
        .and_then(|v| v.as_integer())
        .and_then(|n| usize::try_from(n).ok())
        .filter(|&n| (1..=16).contains(&n))
        .ok_or("dynamics.order: an integer from 1 to 16")?;
    let floats = |v: &toml::Value| -> Option<Vec<f64>> {
        let a = v.as_array()?;
        a.iter()
            .map(|x| x.as_float().or_else(|| x.as_integer().map(|k| k as f64)))
            .collect()
    };
    let x0 = get("initial", "x")
        .and_then(|v| v.as_array()?.get(i).and_then(floats))
        .ok_or("initial.x: the player's row")?;
    let dim = x0.len();
    let mut x = x0;
    let derivatives = get("initial", "derivatives").and_then(|v| v.as_array().cloned());
    for l in 1..order {
        let row = derivatives
            .as_ref()
            .and_then(|d| d.get(l - 1)?.as_array()?.get(i).and_then(floats))
            .unwrap_or_else(|| vec![0.0; dim]);
        x.extend(row);
    }
    let output = get("algorithm", "kind").and_then(|v| v.as_str()) == Some("output");
    let measured = if output { dim } else { order * dim };
    Ok((Chain { order, dim, x }, measured))
}

fn main() {
    let args = Args::parse();
    if let Err(e) = serve(&args) {
        eprintln!("integrator_plant, player {}: {e}", args.player);
        std::process::exit(1);
    }
}

fn serve(args: &Args) -> Result<(), String> {
    let i = args.player.checked_sub(1).ok_or("--player is 1-based")?;
    let (mut chain, measured) = read(&args.scenario, i)?;
    let link_args = PlantArgs {
        player: args.player,
        run: args.run.clone(),
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: args.connect.clone(),
        secret: args.secret.clone(),
    };
    // this example plant stops when its agent ends the run (or its parent dies), not by a flag
    let never = AtomicBool::new(false);
    let mut link = PlantLink::open(&link_args, chain.dim, &never).map_err(|e| e.to_string())?;
    let (mut seq, mut t) = (0, 0.0);
    loop {
        link.publish(seq, t, &chain.x[..measured])
            .map_err(|e| e.to_string())?;
        let a = link.actuation(seq, &never).map_err(|e| e.to_string())?;
        if a.end {
            break;
        }
        chain.flow(a.until - a.t, &a.u);
        (seq, t) = (seq + 1, a.until);
    }
    link.close();
    Ok(())
}
