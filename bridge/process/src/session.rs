//! The session: this host's zenoh session and its streams to the other hosts,
//! the hosts' presence (each other host holds a liveliness token; the plant's
//! host tells a host that went away as the crash of its agents, and takes it back
//! when it comes again), the run's loop around the two sides, and its end.

use crate::in_side::Inward;
use crate::plan::Plan;
use crate::BridgeOptions;
use anyhow::{anyhow, Context, Result};
use bess_bridge::{
    host_of_token, host_token, inbox_key, link_key, scenario_difference, scenario_key,
};
use bess_bus::{Namespace, SupervisionMsg};
use bess_config::Placement;
use bess_run::exit;
use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// What the bridge did, for its closing line.
#[derive(Default)]
pub(crate) struct Counts {
    pub sent: AtomicU64,
    pub received: AtomicU64,
    pub relayed: AtomicU64,
    pub published: AtomicU64,
    pub refused: AtomicU64,
}

/// When the bridge should go: the run's stop went through it (then half a
/// second more for the last samples), a signal, or too long without a sample.
pub(crate) struct Ending {
    pub quit: AtomicBool,
    stop_at: Mutex<Option<Instant>>,
    last_sample: Mutex<Instant>,
    idle: Duration,
}

impl Ending {
    fn new(idle_exit_s: f64) -> Ending {
        Ending {
            quit: AtomicBool::new(false),
            stop_at: Default::default(),
            last_sample: Mutex::new(Instant::now()),
            idle: Duration::from_secs_f64(idle_exit_s.max(1.0)),
        }
    }
    pub fn saw_stop(&self) {
        if let Ok(mut s) = self.stop_at.lock() {
            s.get_or_insert_with(Instant::now);
        }
    }
    pub fn saw_sample(&self) {
        if let Ok(mut t) = self.last_sample.lock() {
            *t = Instant::now();
        }
    }
    pub fn stopped(&self) -> bool {
        self.stop_at.lock().ok().is_some_and(|s| s.is_some())
    }
    pub fn done(&self) -> bool {
        let stopped = self
            .stop_at
            .lock()
            .ok()
            .and_then(|s| *s)
            .is_some_and(|t| t.elapsed() > Duration::from_millis(500));
        let idle = self
            .last_sample
            .lock()
            .is_ok_and(|t| t.elapsed() > self.idle);
        self.quit.load(Ordering::Relaxed) || stopped || idle
    }
}

/// The zenoh publisher of this host's stream to each peer host.
pub(crate) type Links = BTreeMap<usize, zenoh::pubsub::Publisher<'static>>;

/// What both sides share: the streams out, the counts, the end.
#[derive(Clone)]
pub(crate) struct Shared {
    pub links: Arc<Links>,
    pub counts: Arc<Counts>,
    pub ending: Arc<Ending>,
}

/// The zenoh session of host `me`: peer mode, listening on its endpoint only,
/// connected to the plant's host (unless it is that host), no scouting.
fn open_session(p: &Placement, me: usize) -> Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(
        &mut config,
        "listen/endpoints",
        format!("[\"tcp/{}\"]", p.hosts[me].endpoint),
    )?;
    let connect: Vec<String> = (me != p.plant)
        .then(|| format!("\"tcp/{}\"", p.hosts[p.plant].endpoint))
        .into_iter()
        .collect();
    set(
        &mut config,
        "connect/endpoints",
        format!("[{}]", connect.join(",")),
    )?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "scouting/gossip/enabled", "false".into())?;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("opening zenoh on tcp/{}: {e}", p.hosts[me].endpoint))
}

/// This host's stream to each of its peers ([`link_key`]): one ordered stream
/// per pair, express, blocking when congested.
fn open_links(
    session: &zenoh::Session,
    o: &BridgeOptions,
    name: &str,
    peers: &[usize],
) -> Result<Links> {
    let mut links = BTreeMap::new();
    for &x in peers {
        let key = link_key(o.run_id, name, &o.placement.hosts[x].name);
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| anyhow!("zenoh publisher {key}: {e}"))?;
        links.insert(x, publisher);
    }
    Ok(links)
}

/// The liveliness subscriber the plant's host watches the other hosts by.
type HostWatch =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Every other host holds a token while it runs; the plant's host watches them:
/// a host that goes before the run's stop is the crash of its agents.
fn declare_presence(
    session: &zenoh::Session,
    o: &BridgeOptions,
    name: &str,
) -> Result<(Option<LivelinessToken>, Option<HostWatch>)> {
    let plant_host = o.host == o.placement.plant;
    let token = if !plant_host {
        Some(
            session
                .liveliness()
                .declare_token(host_token(o.run_id, name))
                .wait()
                .map_err(|e| anyhow!("zenoh liveliness token: {e}"))?,
        )
    } else {
        None
    };
    let watch = if plant_host {
        Some(
            session
                .liveliness()
                .declare_subscriber(host_token(o.run_id, "*"))
                // Hosts started before this one are told too (and checked).
                .history(true)
                .with(zenoh::handlers::FifoChannel::new(256))
                .wait()
                .map_err(|e| anyhow!("zenoh liveliness subscriber: {e}"))?,
        )
    } else {
        None
    };
    Ok((token, watch))
}

/// Every other host's bridge answers the plant's host with the scenario it
/// plays ([`scenario_key`]), which must be the run's.
fn answer_scenario(
    session: &zenoh::Session,
    o: &BridgeOptions,
    name: &str,
) -> Result<Option<zenoh::query::Queryable<()>>> {
    if o.host == o.placement.plant {
        return Ok(None);
    }
    let json = serde_json::to_vec(&o.scenario.scenario).context("the scenario as JSON")?;
    let key = scenario_key(o.run_id, name);
    let answer_key = key.clone();
    session
        .declare_queryable(key)
        .callback(move |query| {
            let _ = query.reply(answer_key.clone(), json.clone()).wait();
        })
        .wait()
        .map(Some)
        .map_err(|e| anyhow!("zenoh queryable: {e}"))
}

/// A host whose bridge does not say which scenario it plays (another version of
/// bess-hil, or gone again at once) is not let in.
fn no_scenario_answer(name: &str) -> anyhow::Error {
    bess_run::fail(
        exit::ERROR,
        format!("host {name} did not say which scenario it plays within 2 s (every host must run this version of bess-hil)"),
    )
}

/// The hosts that went away (as the plant's host saw their tokens go).
struct Presence<'a> {
    session: &'a zenoh::Session,
    run_id: &'a str,
    /// The scenario this host plays (the plant's host's: the run's, overrides included).
    scenario: &'a bess_config::Scenario,
    placement: &'a Placement,
    /// Of the notices this bridge publishes (a lost host).
    seq: u64,
    gone: HashSet<usize>,
}

impl Presence<'_> {
    /// Until the bridge's end: a host whose token went before the run's stop
    /// crashed its agents, as far as the plant can know (told as the launcher
    /// tells a crash); a host whose token is there again is back.
    fn watch(
        &mut self,
        watch: Option<&HostWatch>,
        inward: &Mutex<Inward>,
        ending: &Ending,
    ) -> Result<()> {
        while !ending.done() {
            let Some(watch) = watch else {
                std::thread::sleep(Duration::from_millis(50));
                continue;
            };
            if let Ok(Some(s)) = watch.recv_timeout(Duration::from_millis(50)) {
                let Some(n) = host_of_token(s.key_expr().as_str()) else {
                    continue;
                };
                let i = inward.lock().unwrap_or_else(|e| e.into_inner());
                match s.kind() {
                    zenoh::sample::SampleKind::Delete if !ending.stopped() => {
                        self.host_lost(n, &i)?
                    }
                    // A host (started again after a loss: its agents rejoin as
                    // newcomers, and a later loss is told again), which must
                    // play the run's scenario.
                    zenoh::sample::SampleKind::Put => {
                        self.host_back(n);
                        drop(i);
                        self.check_scenario(n)?;
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }

    /// Host `name` must play the scenario this host plays, overrides included
    /// (only the horizon may differ: this host ends the run); one that plays
    /// another is refused, naming the first field that differs.
    fn check_scenario(&self, name: &str) -> Result<()> {
        let key = scenario_key(self.run_id, name);
        let replies = self
            .session
            .get(&key)
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(|e| anyhow!("asking host {name} which scenario it plays: {e}"))?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                continue;
            };
            let there: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes())
                .with_context(|| format!("the scenario host {name} plays"))?;
            return match scenario_difference(self.scenario, &there) {
                None => Ok(()),
                Some((field, here, there)) => Err(bess_run::fail(
                    exit::ERROR,
                    format!(
                        "host {name} plays another scenario than this run: {field} is {there} there, {here} here; start `bess-hil host` with the scenario the run plays (overrides such as --tick-rate-hz apply to the plant's host only: write them into the file; only --ticks may differ, as the plant's host ends the run)"
                    ),
                )),
            };
        }
        Err(no_scenario_answer(name))
    }

    /// Host `name`'s token is there (again): should it go, that is a new loss.
    fn host_back(&mut self, name: &str) {
        if let Some(x) = self.placement.index_of(name) {
            if self.gone.remove(&x) {
                eprintln!("bess-bridge: host {name} is back; its agents rejoin as they announce themselves");
            }
        }
    }

    /// Host `name` went before the run's stop: each of its agents is told to the
    /// plant as crashed, on the port the other launchers' notices come by.
    fn host_lost(&mut self, name: &str, inward: &Inward) -> Result<()> {
        let p = self.placement;
        let Some(x) = p.index_of(name).filter(|&x| self.gone.insert(x)) else {
            return Ok(());
        };
        let Some(notices) = inward.supervision() else {
            return Ok(());
        };
        eprintln!(
            "bess-bridge: host {} is gone; its agents {:?} count as crashed",
            p.hosts[x].name, p.hosts[x].agents
        );
        for &battery in &p.hosts[x].agents {
            self.seq += 1;
            bess_bus::send(
                notices,
                SupervisionMsg {
                    header: bess_bus::Header {
                        sender: bess_bus::BRIDGE_ID,
                        seq: self.seq,
                        send_stamp_ns: bess_run::monotonic_ns(),
                        ..Default::default()
                    },
                    battery,
                    kind: bess_bus::SupervisionKind::Crashed as u8,
                    exit_code: bess_bus::HOST_LOST,
                    ..Default::default()
                },
            )?;
        }
        Ok(())
    }
}

/// Runs the bridge of host `o.host` until the run's end; returns the exit code.
pub fn run(o: BridgeOptions) -> Result<u8> {
    let (v, p, me) = (o.scenario, o.placement, o.host);
    let name = p
        .hosts
        .get(me)
        .map(|h| h.name.clone())
        .ok_or_else(|| anyhow!("no host {me} in the placement"))?;
    let ns = Namespace::of_run(o.run_id, v)?;
    let plan = Plan::of(v, p, me);
    let session = open_session(p, me)?;
    let links = open_links(&session, &o, &name, &plan.peers)?;
    // The answer first: a host is checked as soon as its token appears.
    let _scenario_answer = answer_scenario(&session, &o, &name)?;
    let (_token, host_watch) = declare_presence(&session, &o, &name)?;
    let shared = Shared {
        links: Arc::new(links),
        counts: Arc::new(Counts::default()),
        ending: Arc::new(Ending::new(o.idle_exit_s)),
    };

    // The receiving side runs in zenoh's own receiving thread (a callback), as
    // zenoh's ping-pong does: a sample is published and its reader woken without
    // a hand-off to another thread of ours.
    let inward = Arc::new(Mutex::new(Inward::open(&ns, &plan, p, me, shared.clone())?));
    let inbox = {
        let inward = Arc::clone(&inward);
        let ending = Arc::clone(&shared.ending);
        session
            .declare_subscriber(inbox_key(o.run_id, &name))
            .callback(move |sample| {
                let mut i = inward.lock().unwrap_or_else(|e| e.into_inner());
                let key = sample.key_expr().as_str().to_string();
                if let Err(e) = i.batch(&key, &sample.payload().to_bytes()) {
                    i.failed.get_or_insert(e);
                    ending.quit.store(true, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow!("zenoh subscriber: {e}"))?
    };

    let ending = &shared.ending;
    let result = std::thread::scope(|scope| -> Result<()> {
        let watching = scope.spawn(|| {
            let mut presence = Presence {
                session: &session,
                run_id: o.run_id,
                scenario: &v.scenario,
                placement: p,
                seq: 0,
                gone: HashSet::new(),
            };
            let watched = presence.watch(host_watch.as_ref(), &inward, ending);
            if watched.is_err() {
                ending.quit.store(true, Ordering::Relaxed);
            }
            watched
        });
        let outgoing = crate::out_side::run(&ns, &plan, p, me, &shared);
        ending.quit.store(true, Ordering::Relaxed);
        let watching = watching
            .join()
            .map_err(|_| anyhow!("the bridge's host watch panicked"))?;
        outgoing.and(watching)
    });
    // No callback runs once the subscriber is gone.
    let _ = inbox.undeclare().wait();
    let failed = inward
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .failed
        .take();
    let result = result.and(failed.map_or(Ok(()), Err));
    print_counts(&name, &shared.counts);
    drop(inward);
    drop(shared);
    let _ = session.close().wait();
    result.context("bridging")?;
    Ok(exit::OK)
}

/// The bridge's closing line.
fn print_counts(name: &str, counts: &Counts) {
    let c = |a: &AtomicU64| a.load(Ordering::Relaxed);
    println!(
        "bess-bridge: host {name}: sent {}, received {}, relayed {}, published {}, refused {}",
        c(&counts.sent),
        c(&counts.received),
        c(&counts.relayed),
        c(&counts.published),
        c(&counts.refused)
    );
}
