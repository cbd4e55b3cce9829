//! A launch's processes: how each agent and external plant is started ([`Spawner`]), and the
//! [`Supervisor`] that watches them until each has finished, carrying out the `--kill`
//! plan (SIGKILL at a logical time, a restart from the checkpoint later), and stops every
//! one still running when it is dropped (an error, a panic) or the run is interrupted.

use super::folder::RunFolder;
use super::{Attempt, Kill, LaunchError, Options, PortTaken, io};
use crate::agent::now_ms;
use crate::ports::Ports;
use nashflow::scenario::Problem;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How the processes of one launch are started.
pub(super) struct Spawner<'a> {
    exe: &'a Path,
    folder: &'a RunFolder,
    ports: Ports,
    /// Per agent, the lower-numbered neighbours it connects to (one session per pair).
    peers: Vec<Vec<usize>>,
    options: Options<'a>,
    /// When the wall clock starts for everyone, in ms since the Unix epoch.
    start_ms: u64,
    /// The bytes of one row of an agent's row log, and the output grid (for lockstep kills).
    rows: (usize, nashflow::sim::SimConfig),
}

impl<'a> Spawner<'a> {
    /// The processes of `problem`'s agents in `folder`, as `options` say, run by `exe`.
    pub(super) fn new(
        exe: &'a Path,
        folder: &'a RunFolder,
        problem: &Problem,
        options: Options<'a>,
    ) -> Result<Spawner<'a>, LaunchError> {
        let graph = problem.closed_loop().graph();
        let players = graph.players();
        let ports = Ports::reserve(players).map_err(io("finding free ports on 127.0.0.1"))?;
        let peers = crate::net::connections(graph);
        Ok(Spawner {
            exe,
            folder,
            ports,
            peers,
            options,
            // the wall clock starts for everyone at once, once every agent has had time to
            // come up
            start_ms: now_ms() + 1500 + 40 * players as u64,
            rows: (
                8 * (super::assemble::own_len(problem) + 1),
                problem.sim().clone(),
            ),
        })
    }

    /// The agents' number.
    fn players(&self) -> usize {
        self.peers.len()
    }

    /// Starts agent k (0-based), resuming from its checkpoint if `resume`.
    fn agent(&self, k: usize, resume: bool) -> Result<Child, LaunchError> {
        let folder = self.folder;
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(folder.agent_log(k))
            .map_err(io("creating an agent's log"))?;
        let mut cmd = Command::new(self.exe);
        cmd.arg("agent")
            .arg(&folder.scenario)
            .args(["--player", &(k + 1).to_string(), "--run", &folder.run])
            .args(["--listen", &self.ports.endpoint(k)])
            .arg("--secret")
            .arg(&folder.secret)
            .arg("--trace")
            .arg(folder.trace(k))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log);
        for &p in &self.peers[k] {
            cmd.args(["--connect", &self.ports.endpoint(p)]);
        }
        if let Some(speed) = self.options.wall_speed {
            cmd.args(["--clock", "wall", "--speed", &speed.to_string()])
                .args(["--start-at-ms", &self.start_ms.to_string()]);
        }
        if resume {
            cmd.arg("--resume");
        }
        let patience = self.options.patience.own().as_secs();
        cmd.args(["--patience", &patience.to_string()]);
        if self.options.external.contains(&k) {
            cmd.args(["--plant", "external"]);
        }
        self.ports.release(k);
        cmd.spawn()
            .map_err(|e| LaunchError::Io(format!("starting agent {}: {e}", k + 1)))
    }

    /// Starts the external plant of player k (`--plant-program`, or `exe plant`).
    fn plant(&self, k: usize) -> Result<Child, LaunchError> {
        let folder = self.folder;
        let log =
            std::fs::File::create(folder.plant_log(k)).map_err(io("creating a plant's log"))?;
        let mut cmd = match self.options.plant_program {
            Some(program) => Command::new(program),
            None => {
                let mut cmd = Command::new(self.exe);
                cmd.arg("plant");
                cmd
            }
        };
        cmd.arg(&folder.scenario)
            .args(["--player", &(k + 1).to_string(), "--run", &folder.run])
            .arg("--secret")
            .arg(&folder.secret)
            .args(["--connect", &self.ports.endpoint(k)])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log);
        cmd.spawn()
            .map_err(|e| LaunchError::Io(format!("starting the plant of player {}: {e}", k + 1)))
    }

    /// The kills and restarts of `kills`: on the wall clock each at the real instant of its
    /// logical time; in lockstep a kill once the agent's row log has reached its logical time,
    /// and its restart D real seconds after it.
    fn kill_plan(&self, kills: &[Kill]) -> Vec<Planned> {
        let start = Instant::now() + Duration::from_millis(self.start_ms.saturating_sub(now_ms()));
        let mut plan = Vec::new();
        for kill in kills {
            let k = kill.player - 1;
            let (down, up) = match self.options.wall_speed {
                Some(speed) => {
                    let at = |t: f64| When::At(start + crate::agent::real_time(t, speed));
                    (at(kill.at), kill.back.map(|d| at(kill.at + d)))
                }
                None => (
                    When::Reached(kill.at),
                    kill.back
                        .map(|d| When::AfterKill(Duration::from_secs_f64(d))),
                ),
            };
            plan.push(Planned {
                when: down,
                agent: k,
                restart: false,
            });
            plan.extend(up.map(|when| Planned {
                when,
                agent: k,
                restart: true,
            }));
        }
        plan
    }

    /// Whether `when` has come for agent k, killed last at `killed` (if it was).
    fn due(&self, when: When, k: usize, killed: Option<Instant>) -> bool {
        match when {
            When::At(at) => at <= Instant::now(),
            When::AfterKill(d) => killed.is_some_and(|at| at + d <= Instant::now()),
            When::Reached(t) => self.reached(k).is_some_and(|reached| reached >= t),
        }
    }

    /// The logical time of the last grid row in agent k's row log.
    fn reached(&self, k: usize) -> Option<f64> {
        let rows = self.folder.trace(k).with_extension("rows");
        let bytes = std::fs::metadata(rows).ok()?.len() as usize;
        let (record, grid) = (self.rows.0, &self.rows.1);
        let count = bytes / record;
        (count > 0).then(|| grid.sample_time(count - 1))
    }
}

/// When a kill or a restart is carried out.
#[derive(Clone, Copy, Debug)]
enum When {
    /// At this real instant (wall clock).
    At(Instant),
    /// Once the agent has recorded this logical time (lockstep).
    Reached(f64),
    /// This long after the agent's kill (lockstep).
    AfterKill(Duration),
}

/// A kill (or, with `restart`, a restart) of `agent` (0-based), due `when`.
#[derive(Clone, Copy, Debug)]
struct Planned {
    when: When,
    agent: usize,
    restart: bool,
}

/// The running processes: the agents, then the external plants (process `players + j` is the
/// plant of player `external[j]`).
pub(super) struct Supervisor {
    children: Vec<Child>,
    players: usize,
    /// Killed and not (yet) restarted.
    away: Vec<bool>,
    /// Exited successfully, or killed for good.
    done: Vec<bool>,
    /// An agent's own run stopped early (diverged, …) and the rest were stopped after it.
    ended_early: bool,
    /// When each external plant exited while its agent was still running.
    plant_gone: Vec<Option<Instant>>,
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        stop_all(&mut self.children);
    }
}

impl Supervisor {
    /// Starts every agent, then every external plant.
    pub(super) fn start(spawner: &Spawner<'_>) -> Result<Supervisor, LaunchError> {
        let players = spawner.players();
        let mut me = Supervisor {
            children: Vec::with_capacity(players),
            players,
            away: Vec::new(),
            done: Vec::new(),
            ended_early: false,
            plant_gone: vec![None; spawner.options.external.len()],
        };
        for k in 0..players {
            me.children.push(spawner.agent(k, false)?);
        }
        for &k in spawner.options.external {
            me.children.push(spawner.plant(k)?);
        }
        me.away = vec![false; me.children.len()];
        me.done = vec![false; me.children.len()];
        Ok(me)
    }

    /// Whether an agent's own run stopped early, and the others were stopped after it (each
    /// has written its trace up to there).
    pub(super) fn ended_early(&self) -> bool {
        self.ended_early
    }

    /// The agents killed and not restarted, by player.
    pub(super) fn away(&self) -> &[bool] {
        &self.away[..self.players]
    }

    /// Watches until every process has finished, carrying out the kills of `spawner`'s
    /// options; true when `stop` interrupted the run (every process was then stopped and
    /// has written what it had).
    ///
    /// # Errors
    /// A process that failed (named, with the end of its log) or could not be started, or
    /// an agent whose port another process took ([`Supervisor::poll`]).
    pub(super) fn watch(
        &mut self,
        spawner: &Spawner<'_>,
        stop: &AtomicBool,
    ) -> Result<bool, Attempt> {
        let mut plan = spawner.kill_plan(spawner.options.kills);
        let mut killed = vec![None; self.players];
        while self.done.contains(&false) {
            if stop.load(Ordering::Relaxed) {
                // SIGTERM: each agent stops at its next step and writes the trace it has
                stop_all(&mut self.children);
                return Ok(true);
            }
            // in order, and each agent's next step only once its last one is done
            let mut busy = vec![false; self.players];
            let mut left = Vec::with_capacity(plan.len());
            for p in plan {
                let k = p.agent;
                if busy[k] || !spawner.due(p.when, k, killed[k]) {
                    busy[k] = true;
                    left.push(p);
                } else if p.restart {
                    self.children[k] = spawner.agent(k, true)?;
                    self.away[k] = false;
                } else if !self.done[k] {
                    // a crash, not a shutdown: nothing is written on the way out
                    let _ = self.children[k].kill();
                    let _ = self.children[k].wait();
                    (self.away[k], killed[k]) = (true, Some(Instant::now()));
                }
            }
            plan = left;
            self.poll(spawner)?;
            if self.ended_early {
                // its neighbours cannot go on without its messages: stop them where they are
                stop_all(&mut self.children);
                self.done.fill(true);
                return Ok(false);
            }
            if self.away.iter().zip(&self.done).any(|(a, d)| *a && !*d) && plan.is_empty() {
                // killed for good: its trace ends where its row log does
                for k in (0..self.players).filter(|&k| self.away[k]) {
                    self.done[k] = true;
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(false)
    }

    /// Marks the processes that exited successfully as done.
    ///
    /// # Errors
    /// The first that failed; when an agent failed while an external plant had already
    /// exited before its agent finished, that plant (the cause: its agent waited for it, and
    /// the agent's neighbours for the agent); when an agent failed and another process now
    /// holds its port, that port (the cause: the agent could not listen).
    fn poll(&mut self, spawner: &Spawner<'_>) -> Result<(), Attempt> {
        let (folder, external) = (spawner.folder, spawner.options.external);
        let mut failed = None;
        for (k, child) in self.children.iter_mut().enumerate() {
            if self.done[k] || self.away[k] {
                continue;
            }
            match child.try_wait() {
                Ok(Some(status)) if status.success() => {
                    self.done[k] = true;
                    if let Some(j) = k.checked_sub(self.players)
                        && !self.done[external[j]]
                    {
                        self.plant_gone[j] = Some(Instant::now());
                    }
                }
                // its own run stopped early (exit 1 after writing its trace, which says why)
                Ok(Some(status))
                    if k < self.players && status.code() == Some(1) && folder.trace(k).exists() =>
                {
                    self.done[k] = true;
                    self.ended_early = true;
                }
                Ok(Some(status)) => {
                    failed = Some((k, status.to_string()));
                    break;
                }
                Ok(None) => {}
                Err(e) => {
                    let e = LaunchError::Io(format!("waiting for agent {}: {e}", k + 1));
                    return Err(e.into());
                }
            }
        }
        // a plant gone before its agent finished is the cause of its agent's failure, and
        // of the run's if its agent has not finished within a grace after it
        let gone =
            (0..external.len()).find(|&j| self.plant_gone[j].is_some() && !self.done[external[j]]);
        let plant = |j: usize, status: String| LaunchError::Plant {
            player: external[j] + 1,
            status,
            log: tail(&folder.plant_log(external[j])),
        };
        let gone_for = |j: usize| self.plant_gone[j].map_or(Duration::ZERO, |t| t.elapsed());
        let Some((k, status)) = failed else {
            return match gone.filter(|&j| gone_for(j) > PLANT_GRACE) {
                Some(j) => Err(plant(j, "exited while its agent still needed it".into()).into()),
                None => Ok(()),
            };
        };
        if k < self.players && spawner.ports.taken(k) {
            return Err(Attempt::PortTaken(PortTaken {
                player: k + 1,
                port: spawner.ports.port(k),
            }));
        }
        Err(Attempt::Failed(match (k.checked_sub(self.players), gone) {
            (None, Some(j)) => plant(j, "exited while its agent still needed it".into()),
            (None, None) => LaunchError::Agent {
                player: k + 1,
                status,
                log: tail(&folder.agent_log(k)),
            },
            (Some(j), _) => plant(j, status),
        }))
    }
}

/// How long an agent may run on after its external plant exited (the plant of a finishing
/// agent may exit first) before the launch fails, naming the plant.
const PLANT_GRACE: Duration = Duration::from_secs(3);

/// Stops every child still running (SIGTERM, then SIGKILL after a second) and reaps it.
fn stop_all(children: &mut [Child]) {
    for child in children.iter_mut() {
        if let Ok(None) = child.try_wait()
            && let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32)
        {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
        }
    }
    // time for an agent to finish its step and write its trace
    let deadline = Instant::now() + Duration::from_secs(3);
    for child in children.iter_mut() {
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        if matches!(child.try_wait(), Ok(None)) {
            let _ = child.kill();
        }
        let _ = child.wait();
    }
}

/// The last lines of a process's log, for an error message.
fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let from = lines.len().saturating_sub(8);
    if lines.is_empty() {
        String::new()
    } else {
        format!(": {}", lines[from..].join("\n  "))
    }
}
