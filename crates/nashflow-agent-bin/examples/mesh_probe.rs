//! A zenoh peer for checking a run's security on the network it will use: it opens a
//! session exactly as an agent of the plan does (`nashflow_agent::net::config` with the
//! run's secret, and mutual TLS with the identity's certificate, [`net::with_tls`]), or
//! deliberately not (`--plain`, another `--secret`), and either listens where the plan
//! places the identity and prints every message that reaches the run's message keys, or
//! connects to a peer and puts a tagged message there every 50 ms. What a listener prints is
//! what got through: an intruder's tag must never appear.
//!
//! Build: `cargo build --release --examples -p nashflow-agent-bin`; run:
//! `mesh_probe --plan plan.toml --certs run-certs --name player-1 listen --for 10` on one
//! host, and `mesh_probe --plan plan.toml --certs other-certs --name player-2 put --to
//! 10.77.0.1:7448 --tag intruder --for 5` on another.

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
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// Listen where the plan places the identity; print each message that arrives.
    Listen {
        /// Seconds to listen.
        #[arg(long = "for")]
        seconds: u64,
    },
    /// Connect to ADDR:PORT and put a message tagged TAG every 50 ms.
    Put {
        /// The peer's place.
        #[arg(long)]
        to: String,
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
    let (listen, connect) = match &args.what {
        What::Listen { .. } => {
            let place = match args.name.strip_prefix("player-") {
                Some(k) => plan.place(k.parse()?).ok_or("no such player")?.clone(),
                None => plan.collector.clone(),
            };
            (vec![place.host.locator(protocol, place.port)], vec![])
        }
        What::Put { to, .. } => {
            let place = Place::parse(to, 0)?;
            (vec![], vec![place.host.locator(protocol, place.port)])
        }
    };
    let secret = args.secret.as_ref().unwrap_or(&identity.secret);
    let mut config = net::config(&listen, &connect, secret)?;
    if !args.plain {
        config = net::with_tls(config, &identity.tls)?;
    }
    let session = net::open(config)?;
    match args.what {
        What::Listen { seconds } => {
            let _sub = session
                .declare_subscriber(format!("nashflow/{run}/msg/*"))
                .callback(|s| {
                    let text = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
                    println!("got {} {text}", s.key_expr());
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
