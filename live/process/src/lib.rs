//! `bess-live`: watch a running bess-hil run. It opens every iceoryx2 service of
//! the run as one more read-only subscriber (an observer slot every service keeps
//! free), drains them every few milliseconds, and forwards the samples over the
//! Foxglove WebSocket protocol (the Foxglove SDK's server) with the very channels,
//! topics and ros2msg schemas the MCAP log uses ([`ChannelInfo::of`], shared with
//! the recorder), so Foxglove, Lichtblick and the built-in dashboard
//! ([`dashboard`]) plot a run while it runs.
//!
//! The run never notices it: the services overwrite their oldest sample when a
//! reader falls behind (no writer ever waits for the observer), the observer
//! takes no wake-up events, and its WebSocket server runs on one tokio worker
//! thread at a lowered CPU priority. What it dropped — downsampled to the rate, or
//! lost before it could read it — is counted per channel ([`bess_live`]) and
//! published once a second on `bess/live_stats`. Every edge's true funnel ratio
//! |x̂_a − x̂_b| / ρ, judged over every tick as the run report judges it
//! ([`FunnelWatch`]), goes out twenty times a second on `bess/live_funnels`.
//!
//! `main.rs` parses the flags and calls [`run`].

pub mod dashboard;

use anyhow::{anyhow, Context, Result};
use bess_bus::{
    AgentEventMsg, Channel, EdgeMsg, Ipc, Live, MeasurementMsg, Message, Namespace, PlantTickMsg,
    Row, SequenceGaps, SetpointMsg, Visit,
};
use bess_config::ValidScenario;
use bess_live::{
    EdgeRates, Forwarding, FunnelWatch, LiveStats, PlantWatch, FUNNEL_SAMPLE_SCHEMA,
    LIVE_STATS_SCHEMA,
};
use bess_recorder::ChannelInfo;
use bess_run::exit;
use bess_run::process::clock;
use foxglove::{Context as FoxgloveContext, PartialMetadata, RawChannel, Schema, WebSocketServer};
use iceoryx2::port::subscriber::Subscriber;
use std::any::Any;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

pub use bess_live::{DEFAULT_ADDR, DEFAULT_RATE_HZ};

pub struct LiveOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub run_id: &'a str,
    /// The Foxglove WebSocket server's address.
    pub addr: SocketAddr,
    /// The dashboard's HTTP address (`None`: no dashboard).
    pub dashboard: Option<SocketAddr>,
    /// Forwarded samples per second per series (0: every sample).
    pub rate_hz: f64,
    /// Exit this many seconds after the last sample (a run that ended without the
    /// observer seeing its stop).
    pub idle_exit_s: f64,
    /// Write the final [`LiveStats`] here as JSON.
    pub stats_out: Option<PathBuf>,
}

/// The series a sample is downsampled in: its sender, except edge messages: per
/// directed edge and estimator, so that a busy estimator never hides the other's
/// messages.
fn series(sample: &dyn Any, sender: u32) -> u64 {
    match sample.downcast_ref::<EdgeMsg>() {
        Some(e) => (u64::from(sender) << 40) | (u64::from(e.to) << 8) | u64::from(e.estimator),
        None => u64::from(sender),
    }
}

/// One service of the run and the WebSocket channel it feeds.
struct Forwarded<T: Message> {
    channel_of_run: Channel,
    topic: String,
    sub: Subscriber<Ipc, T, ()>,
    channel: Arc<RawChannel>,
    gaps: SequenceGaps,
    forwarding: Forwarding,
}

/// A forwarded service whatever its payload: what the observer's loop needs.
trait Pump {
    /// Takes everything waiting, forwards what the rate admits (encoded only if a
    /// client is connected); the watches see every sample. Returns how many it took.
    fn pump(&mut self, w: &mut Watches) -> Result<usize>;
    fn topic(&self) -> &str;
    fn tally(&self) -> bess_live::Tally;
}

impl<T: Message> Pump for Forwarded<T> {
    fn pump(&mut self, w: &mut Watches) -> Result<usize> {
        let mut n = 0;
        while let Some(s) = self
            .sub
            .receive()
            .map_err(|e| anyhow!("{}: {e:?}", self.topic))?
        {
            let msg = *s.payload();
            drop(s);
            w.see(self.channel_of_run, &msg);
            let h = msg.header();
            let lost = self.gaps.note(h.sender, h.seq);
            if self
                .forwarding
                .admit(series(&msg, h.sender), h.send_stamp_ns, lost)
                && self.channel.has_sinks()
            {
                let bytes = bess_recorder::encode(&msg)?;
                self.channel.log_with_meta(
                    &bytes,
                    PartialMetadata {
                        log_time: Some(wall_ns()),
                    },
                );
            }
            n += 1;
        }
        Ok(n)
    }
    fn topic(&self) -> &str {
        &self.topic
    }
    fn tally(&self) -> bess_live::Tally {
        self.forwarding.tally
    }
}

/// Every service of a run the observer forwards: each row of the channel table
/// the live view shows, with the very topic and schema the log uses. Rare,
/// must-see channels (agent events, supervision, the recorder's status) are never
/// downsampled ([`Live::Every`]).
struct Observed(Vec<Box<dyn Pump>>);

struct OpenObserved<'a> {
    ctx: &'a Arc<FoxgloveContext>,
    ns: &'a Namespace,
    node: &'a iceoryx2::node::Node<Ipc>,
    rate: f64,
    out: Vec<Box<dyn Pump>>,
}

impl Visit for OpenObserved<'_> {
    type Error = anyhow::Error;
    fn row<T: Message>(&mut self, row: Row) -> Result<()> {
        if row.live == Live::Never {
            return Ok(());
        }
        let topic = row.channel.topic();
        let downsampled = row.live == Live::Downsampled;
        self.out.push(Box::new(Forwarded::<T> {
            channel_of_run: row.channel,
            channel: foxglove_channel(self.ctx, &ChannelInfo::of::<T>(&topic, BTreeMap::new()))?,
            topic,
            sub: self.ns.row_subscriber(self.node, &row)?,
            gaps: SequenceGaps::default(),
            forwarding: Forwarding::new(downsampled.then_some(self.rate)),
        }));
        Ok(())
    }
}

impl Observed {
    fn open(
        ctx: &Arc<FoxgloveContext>,
        ns: &Namespace,
        node: &iceoryx2::node::Node<Ipc>,
        rate: f64,
    ) -> Result<Observed> {
        let mut open = OpenObserved {
            ctx,
            ns,
            node,
            rate,
            out: Vec::new(),
        };
        ns.rows(&mut open)?;
        Ok(Observed(open.out))
    }

    /// One pass over every service, every sample shown to the watches.
    fn pump(&mut self, w: &mut Watches) -> Result<usize> {
        let mut n = 0;
        for f in self.0.iter_mut() {
            n += f.pump(w)?;
        }
        Ok(n)
    }

    fn tallies(&self) -> BTreeMap<String, bess_live::Tally> {
        self.0
            .iter()
            .map(|f| (f.topic().to_string(), f.tally()))
            .collect()
    }
}

/// What the observer measures over every sample, not only the forwarded ones.
struct Watches {
    rates: EdgeRates,
    plant: PlantWatch,
    funnels: FunnelWatch,
    /// A measurement said the run is over.
    stop: bool,
}

impl Watches {
    /// Shows one sample of `channel` to the watches that follow that channel
    /// (the others' samples are only forwarded).
    fn see(&mut self, channel: Channel, sample: &dyn Any) {
        match channel {
            Channel::Measurement(battery) => {
                if let Some(m) = sample.downcast_ref::<MeasurementMsg>() {
                    self.stop |= m.stop == 1;
                    self.funnels.note_measurement(battery, m);
                }
            }
            Channel::Setpoint => {
                if let Some(s) = sample.downcast_ref::<SetpointMsg>() {
                    self.funnels.note_setpoint(s);
                }
            }
            Channel::Edge(_) => {
                if let Some(e) = sample.downcast_ref::<EdgeMsg>() {
                    self.rates.note(e.header.sender, e.to);
                }
            }
            Channel::AgentEvent => {
                if let Some(e) = sample.downcast_ref::<AgentEventMsg>() {
                    self.funnels.note_event(e);
                }
            }
            Channel::PlantTick => {
                if let Some(t) = sample.downcast_ref::<PlantTickMsg>() {
                    self.plant.note(t.lateness_ns, t.overrun_periods);
                    self.funnels.note_plant_tick(t);
                }
            }
            _ => {}
        }
    }
}

/// A tick's funnel ratio is judged once the plant is this far past it (a quarter
/// of a second of ticks), so that the samples of that tick from every channel are
/// in even when an agent answers late.
fn funnel_lag_ticks(v: &ValidScenario) -> u64 {
    (0.25 * v.scenario.time.tick_rate_hz).ceil().max(1.0) as u64
}

/// A JSON channel of the observer's own (WebSocket only, not logged).
fn json_channel(
    ctx: &Arc<FoxgloveContext>,
    channel: Channel,
    schema_name: &str,
    schema: &str,
) -> Result<Arc<RawChannel>> {
    foxglove_channel(
        ctx,
        &ChannelInfo {
            topic: channel.topic(),
            schema_name: schema_name.into(),
            schema_encoding: "jsonschema".into(),
            schema_data: schema.as_bytes().to_vec(),
            message_encoding: "json".into(),
            metadata: BTreeMap::new(),
        },
    )
}

fn publish_json(channel: &RawChannel, value: &impl serde::Serialize) -> Result<()> {
    channel.log_with_meta(
        &serde_json::to_vec(value)?,
        PartialMetadata {
            log_time: Some(wall_ns()),
        },
    );
    Ok(())
}

fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The WebSocket channel of a logged channel: same topic, schema and encoding.
fn foxglove_channel(ctx: &Arc<FoxgloveContext>, c: &ChannelInfo) -> Result<Arc<RawChannel>> {
    ctx.channel_builder(&c.topic)
        .message_encoding(&c.message_encoding)
        .schema(Schema::new(
            &c.schema_name,
            &c.schema_encoding,
            c.schema_data.clone(),
        ))
        .build_raw()
        .map_err(|e| anyhow!("advertising {}: {e}", c.topic))
}

/// Observes until SIGINT/SIGTERM, the run's stop, or `idle_exit_s` without a
/// sample; returns the exit code.
pub fn run(o: LiveOptions) -> Result<u8> {
    let v = o.scenario;
    let ns = Namespace::of_run(o.run_id, v)?;
    // An observer never makes a run's services: without a live process in the
    // namespace there is no run to watch (a mistyped id, or a run that ended).
    if !ns.has_live_nodes() {
        return Err(bess_run::fail(
            exit::ERROR,
            format!(
                "no run {:?} is going: its iceoryx2 namespace has no live process",
                ns.run_id
            ),
        ));
    }
    let node = ns.node(&format!("bess_live_{}", std::process::id()))?;
    // The observer must never take CPU the run needs.
    let _ = bess_run::process::sys::lower_priority(10);

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("bess-live-ws")
        .enable_all()
        .build()
        .context("starting the WebSocket runtime")?;
    let ctx = FoxgloveContext::new();
    let rate = o.rate_hz;
    let mut observed = Observed::open(&ctx, &ns, &node, rate)?;
    let stats_channel = json_channel(
        &ctx,
        Channel::LiveStats,
        "bess_hil/LiveStats",
        LIVE_STATS_SCHEMA,
    )?;
    let funnels_channel = json_channel(
        &ctx,
        Channel::LiveFunnels,
        "bess_hil/LiveFunnels",
        FUNNEL_SAMPLE_SCHEMA,
    )?;

    let server = WebSocketServer::new()
        .name(format!("bess-hil live {}", ns.run_id))
        .bind(o.addr.ip().to_string(), o.addr.port())
        .context(&ctx)
        .tokio_runtime(runtime.handle())
        .start_blocking()
        .map_err(|e| anyhow!("serving the Foxglove WebSocket on {}: {e}", o.addr))?;
    let ws_port = server.port();
    // Both ports are bound before the launcher is told the observer is ready.
    let page = o
        .dashboard
        .map(|addr| dashboard::serve(addr, ws_port, &v.scenario))
        .transpose()?;
    println!(
        "bess-live: run {} on ws://{}:{ws_port} (Foxglove: open connection)",
        ns.run_id,
        o.addr.ip()
    );
    if let Some(bound) = page {
        println!("bess-live: dashboard on http://{bound}/");
    }

    let started = bess_run::monotonic_ns();
    let cpu_start = clock::cpu_seconds(std::process::id()).unwrap_or(0.0);
    let (mut last_sample, mut last_stats, mut last_funnels) = (started, started, started);
    let mut seen_any = false;
    // When a measurement said the run is over: the other batteries' last
    // measurements follow within the plant's same pass, so drain a while longer.
    let mut stop_seen_at: Option<u64> = None;
    let mut w = Watches {
        rates: EdgeRates::default(),
        plant: PlantWatch::default(),
        funnels: FunnelWatch::new(v, funnel_lag_ticks(v)),
        stop: false,
    };
    let mut last = LiveStats::default();
    loop {
        let signalled = node.wait(Duration::from_millis(5)).is_err();
        w.stop = false;
        let n = observed.pump(&mut w)?;
        let stop = w.stop;
        let now = bess_run::monotonic_ns();
        if n > 0 {
            last_sample = now;
            seen_any = true;
        }
        if stop && stop_seen_at.is_none() {
            stop_seen_at = Some(now);
        }
        let done = signalled
            || stop_seen_at.is_some_and(|t| now - t > 200_000_000)
            || (seen_any && (now - last_sample) as f64 / 1e9 > o.idle_exit_s);
        // At the end every tick noted is judged: nothing more is coming.
        w.funnels.judge(done);
        if now - last_funnels >= 50_000_000 || done {
            if let Some(sample) = w.funnels.take_sample() {
                publish_json(&funnels_channel, &sample)?;
            }
            last_funnels = now;
        }
        if now - last_stats >= 1_000_000_000 || done {
            last = LiveStats {
                uptime_s: (now - started) as f64 / 1e9,
                rate_hz: rate.max(0.0),
                clients: server.client_count(),
                channels: observed.tallies(),
                edge_messages: w.rates.take(),
                plant: w.plant.take(),
                interval_s: (now - last_stats) as f64 / 1e9,
                cpu_utilisation: (clock::cpu_seconds(std::process::id()).unwrap_or(0.0)
                    - cpu_start)
                    / ((now - started) as f64 / 1e9).max(1e-9),
                funnels: w.funnels.totals(),
            };
            publish_json(&stats_channel, &last)?;
            last_stats = now;
        }
        if done {
            break;
        }
    }
    if let Some(path) = &o.stats_out {
        std::fs::write(path, serde_json::to_vec_pretty(&last)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let t = last.total();
    println!(
        "bess-live: {} samples received, {} forwarded, {} downsampled, {} lost; {:.1} % of a CPU",
        t.received,
        t.forwarded,
        t.downsampled,
        t.lost,
        100.0 * last.cpu_utilisation
    );
    // Let the last samples reach the clients before the server goes.
    std::thread::sleep(Duration::from_millis(100));
    server.stop().wait_blocking();
    Ok(exit::OK)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row the table does not have yet is shown live by its properties alone:
    /// the observer's table visitor opens it (a real iceoryx2 service in a
    /// namespace of this test's own), and a sample published there is received
    /// and, with no client connected, counted; no observer code names the channel
    /// (a stand-in here: any row the live view shows).
    #[test]
    fn a_new_row_is_shown_live_by_its_properties_alone() {
        let v = bess_config::from_str_with_files(
            include_str!("../../../config/scenarios/default.toml"),
            "default.toml",
            &|_| None,
        )
        .expect("default");
        let run_id = format!("livetable{}", std::process::id());
        let ns = Namespace::of_run(&run_id, &v).expect("namespace");
        let node = ns.node("livetable").expect("node");
        let ctx = FoxgloveContext::new();
        let new_row = Row {
            channel: Channel::LiveStats,
            from: bess_bus::Role::Plant,
            to: bess_bus::Role::Observers,
            publishers: 1,
            readers: 0,
            per_tick: 1,
            recorded: true,
            wakes: None,
            live: Live::Every,
        };
        let mut open = OpenObserved {
            ctx: &ctx,
            ns: &ns,
            node: &node,
            rate: 10.0,
            out: Vec::new(),
        };
        open.row::<PlantTickMsg>(new_row).expect("opened");
        let mut observed = Observed(open.out);
        let publisher = ns
            .row_publisher::<PlantTickMsg, _>(&node, &new_row)
            .expect("publisher");
        for seq in 1..=3 {
            let mut m = PlantTickMsg::default();
            m.header.seq = seq;
            bess_bus::send(&publisher, m).expect("sent");
        }
        let mut w = Watches {
            rates: EdgeRates::default(),
            plant: PlantWatch::default(),
            funnels: FunnelWatch::new(&v, 1),
            stop: false,
        };
        let taken = observed.pump(&mut w);
        let tallies = observed.tallies();
        drop((publisher, observed, node, ns));
        bess_bus::remove_namespace_files(&run_id);
        assert_eq!(taken.expect("pumped"), 3);
        let t = tallies["bess/live_stats"];
        assert_eq!((t.received, t.lost), (3, 0), "{t:?}");
    }

    #[test]
    fn edge_series_are_per_directed_edge_and_estimator() {
        let edge = |sender, to, estimator| {
            let mut m = EdgeMsg::default();
            (m.to, m.estimator) = (to, estimator);
            series(&m, sender)
        };
        let max = bess_config::MAX_BATTERIES as u32;
        let mut seen = std::collections::HashSet::new();
        for from in 1..=max {
            for to in [1, 2, max] {
                for estimator in [0, 1] {
                    assert!(
                        seen.insert(edge(from, to, estimator)),
                        "{from}->{to} {estimator}"
                    );
                }
            }
        }
        assert_eq!(
            series(&SetpointMsg::default(), 7),
            7,
            "other channels: per sender"
        );
    }
}
