//! `bess-zenoh-pingpong`: the baseline of the bridge's round trip — raw zenoh, no
//! iceoryx2 and no bridge: `pong` on one host echoes every sample back, `ping` on
//! another sends ROUNDS samples of SIZE bytes one at a time and prints the round
//! trip's percentiles as JSON. The same session settings as `bess-bridge` (peer
//! mode, TCP to the given endpoints only, scouting off, express, blocking
//! congestion control), so the benchmark compares like with like.
//!
//!   bess-zenoh-pingpong pong tcp/10.213.1.2:7448
//!   bess-zenoh-pingpong ping tcp/10.213.1.2:7448 ROUNDS SIZE

use anyhow::{anyhow, bail, Result};
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

fn session(listen: Option<&str>, connect: Option<&str>) -> Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow!("zenoh config {k}: {e}"))
    };
    set("mode", "\"peer\"".into())?;
    set(
        "listen/endpoints",
        format!(
            "[{}]",
            listen.map(|l| format!("\"{l}\"")).unwrap_or_default()
        ),
    )?;
    set(
        "connect/endpoints",
        format!(
            "[{}]",
            connect.map(|l| format!("\"{l}\"")).unwrap_or_default()
        ),
    )?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    zenoh::open(c).wait().map_err(|e| anyhow!("zenoh: {e}"))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("pong") => {
            let endpoint = args.get(1).ok_or_else(|| anyhow!("pong ENDPOINT"))?;
            let s = session(Some(endpoint), None)?;
            let back = s
                .declare_publisher("bess/pingpong/pong")
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| anyhow!("{e}"))?;
            // The echo is sent from zenoh's receiving thread, as zenoh's z_pong
            // does and as the bridge publishes what it receives.
            let idle = std::sync::Arc::new(std::sync::Mutex::new(Instant::now()));
            let seen = std::sync::Arc::clone(&idle);
            let _sub = s
                .declare_subscriber("bess/pingpong/ping")
                .callback(move |sample| {
                    let _ = back.put(sample.payload().clone()).wait();
                    if let Ok(mut t) = seen.lock() {
                        *t = Instant::now();
                    }
                })
                .wait()
                .map_err(|e| anyhow!("{e}"))?;
            println!("pong ready on {endpoint}");
            while idle
                .lock()
                .is_ok_and(|t| t.elapsed() < Duration::from_secs(30))
            {
                std::thread::sleep(Duration::from_millis(100));
            }
            Ok(())
        }
        Some("ping") => {
            let (Some(endpoint), Some(rounds), Some(size)) =
                (args.get(1), args.get(2), args.get(3))
            else {
                bail!("ping ENDPOINT ROUNDS SIZE");
            };
            let (rounds, size): (usize, usize) = (rounds.parse()?, size.parse()?);
            let s = session(None, Some(endpoint))?;
            let out = s
                .declare_publisher("bess/pingpong/ping")
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| anyhow!("{e}"))?;
            let sub = s
                .declare_subscriber("bess/pingpong/pong")
                .wait()
                .map_err(|e| anyhow!("{e}"))?;
            // Until the pong side answers (its subscriber may not be known yet).
            let payload = vec![7u8; size];
            let t0 = Instant::now();
            loop {
                out.put(payload.clone())
                    .wait()
                    .map_err(|e| anyhow!("{e}"))?;
                if sub
                    .recv_timeout(Duration::from_millis(100))
                    .ok()
                    .flatten()
                    .is_some()
                {
                    break;
                }
                if t0.elapsed() > Duration::from_secs(20) {
                    bail!("no pong from {endpoint} within 20 s");
                }
            }
            let mut rtt = Vec::with_capacity(rounds);
            for _ in 0..rounds {
                let t = Instant::now();
                out.put(payload.clone())
                    .wait()
                    .map_err(|e| anyhow!("{e}"))?;
                match sub.recv_timeout(Duration::from_secs(5)) {
                    Ok(Some(_)) => rtt.push(t.elapsed().as_secs_f64() * 1e6),
                    _ => bail!("a pong did not come back within 5 s"),
                }
            }
            println!("{}", bess_bridge_process::round_trips_json(&mut rtt));
            Ok(())
        }
        _ => bail!("usage: bess-zenoh-pingpong pong ENDPOINT | ping ENDPOINT ROUNDS SIZE"),
    }
}
