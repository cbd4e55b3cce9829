//! A zenoh peer for checking a run's security on the network it will use: it opens a
//! session exactly as an agent of the plan does (`nashflow_agent::net::config` with the
//! run's secret, and mutual TLS with the identity's certificate, [`net::with_tls`]), or
//! deliberately not (`--plain`, another `--secret`), listens where the plan places the
//! identity or connects to a peer (`--to`), and either prints every message that reaches the
//! run's message keys or puts a tagged message every 50 ms. What a listener prints is what
//! got through: an intruder's tag must never appear.
//!
//! Build: `cargo build --release --examples -p nashflow-agent-bin`; run:
//! `mesh_probe --plan plan.toml --certs run-certs --name player-1 listen --for 10` on one
//! host, and `mesh_probe --plan plan.toml --certs other-certs --name player-2 --to
//! 10.77.0.1:7448 put --tag intruder --for 5` on another.

use clap::{Parser, Subcommand};
use nashflow_agent::deploy::identity::Identity;
use nashflow_agent::deploy::plan::{Place, Plan};
use nashflow_agent::net;
use nashflow_agent::zenoh::Wait;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Args {
    /// The deployment plan (its run id, the identity's place, the names it accepts).
    #[arg(long)]
    plan: PathBuf,
    /// The certificates folder holding the identity's certificate and key, ca.pem, secret.
    #[arg(long)]
    certs: PathBuf,
    /// The identity: `player-I` or `collector`.
    #[arg(long)]
    name: String,
    /// Another secret file than the folder's.
    #[arg(long)]
    secret: Option<PathBuf>,
    /// Plain TCP, no TLS.
    #[arg(long)]
    plain: bool,
    /// Connect to the peer at ADDR:PORT (default: listen where the plan places the
    /// identity).
    #[arg(long)]
    to: Option<String>,
    /// Close a link that carries nothing for MS milliseconds (as an agent on the wall
    /// clock does; default zenoh's 10 s).
    #[arg(long, value_name = "MS")]
    lease: Option<u64>,
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// Print each message that arrives on the run's message keys.
    Listen {
        /// Seconds to listen.
        #[arg(long = "for")]
        seconds: u64,
    },
    /// Put a message tagged TAG every 50 ms, on player 2's key.
    Put {
        /// The text every message carries.
        #[arg(long)]
        tag: String,
        /// Seconds to keep putting.
        #[arg(long = "for")]
        seconds: u64,
    },
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let args = Args::parse();
    let plan = Plan::read(&args.plan)?;
    let identity = Identity::load(&args.certs, &args.name, &plan)?;
    let protocol = if args.plain { "tcp" } else { "tls" };
    let run = plan.run_id();
    let (listen, connect) = match &args.to {
        None => {
            let place = match args.name.strip_prefix("player-") {
                Some(k) => plan.place(k.parse()?).ok_or("no such player")?.clone(),
                None => plan.collector.clone(),
            };
            (vec![place.host.locator(protocol, place.port)], vec![])
        }
        Some(to) => {
            let place = Place::parse(to, 0)?;
            (vec![], vec![place.host.locator(protocol, place.port)])
        }
    };
    let secret = args.secret.as_ref().unwrap_or(&identity.secret);
    let mut config = net::config(&listen, &connect, secret)?;
    if !args.plain {
        config = net::with_tls(config, &identity.tls)?;
    }
    if let Some(ms) = args.lease {
        config = net::with_lease(config, ms)?;
    }
    let session = net::open(config)?;
    match args.what {
        What::Listen { seconds } => {
            let _sub = session
                .declare_subscriber(format!("nashflow/{run}/msg/*"))
                .callback(|s| {
                    let text = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
                    let ms = nashflow_agent::agent::now_ms();
                    println!("got {} {text} at {ms}", s.key_expr());
                })
                .wait()?;
            std::thread::sleep(Duration::from_secs(seconds));
        }
        What::Put { tag, seconds, .. } => {
            let key = net::message_key(&run, 2);
            let deadline = Instant::now() + Duration::from_secs(seconds);
            while Instant::now() < deadline {
                session.put(&key, tag.clone().into_bytes()).wait()?;
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
    session.close().wait()?;
    Ok(())
}
