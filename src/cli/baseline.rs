//! `bess-hil baseline …`: same-run baselines for timing figures.

use super::*;

pub fn baseline(what: BaselineCommand) -> Result<()> {
    use bess_hil::baseline;
    use bess_run::process::controls::Controls;
    match what {
        BaselineCommand::Sleep {
            rate_hz,
            seconds,
            controls,
            json,
        } => {
            if !(rate_hz > 0.0 && rate_hz <= 100_000.0 && seconds > 0.0) {
                anyhow::bail!("--rate-hz {rate_hz} --seconds {seconds}: need 0 < rate ≤ 100 kHz and a positive duration");
            }
            let granted = controls.over(Controls::default()).apply("baseline");
            let f = baseline::sleep_loop(rate_hz, seconds);
            println!(
                "bare clock_nanosleep loop at {rate_hz} Hz for {seconds} s ({}): lateness p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; {} misses ({:.4} %)",
                granted.describe(),
                f.lateness.p50,
                f.lateness.p99,
                f.lateness.p999,
                f.lateness.max,
                f.misses,
                100.0 * f.miss_rate
            );
            write_json(json, &f)?;
        }
        BaselineCommand::Pingpong {
            peers,
            rounds,
            ping_cpu,
            pong_cpu,
            fifo,
            json,
        } => {
            if peers == 0 || peers > 64 || rounds == 0 {
                anyhow::bail!(
                    "--peers {peers} --rounds {rounds}: need 1..=64 peers and at least one round"
                );
            }
            let run_id = format!("pp{}", std::process::id());
            let me = std::env::current_exe().context("locating bess-hil")?;
            let mut children = Vec::new();
            // Every path out of here stops the peers and removes the namespace's files.
            let result = (|| -> Result<(baseline::PingFigures, String)> {
                for id in 0..peers {
                    let mut c = std::process::Command::new(&me);
                    c.args(["baseline", "pong", "--run-id", &run_id])
                        .args(["--id", &id.to_string(), "--peers", &peers.to_string()])
                        .args(["--rounds", &rounds.to_string()])
                        .stdout(std::process::Stdio::piped());
                    if let Some(cpu) = pong_cpu {
                        c.args(["--cpu", &cpu.to_string()]);
                    }
                    if let Some(p) = fifo {
                        c.args(["--fifo", &(p - 1).to_string()]);
                    }
                    children.push(c.spawn().context("starting a pong peer")?);
                }
                for c in children.iter_mut() {
                    use std::io::BufRead;
                    let mut line = String::new();
                    if let Some(out) = c.stdout.take() {
                        let _ = std::io::BufReader::new(out).read_line(&mut line);
                    }
                    if !line.contains("ready") {
                        anyhow::bail!("a pong peer did not start");
                    }
                }
                let granted = Controls {
                    cpu: ping_cpu,
                    fifo_priority: fifo,
                    ..Default::default()
                }
                .apply("pingpong");
                Ok((baseline::ping(&run_id, peers, rounds)?, granted.describe()))
            })();
            for mut c in children {
                let _ = c.kill();
                let _ = c.wait();
            }
            bess_bus::remove_namespace_files(&run_id);
            let ((p, rounds_per_s), granted) = result?;
            println!(
                "raw iceoryx2 ping-pong, {peers} peer(s), {rounds} rounds ({granted}): round trip p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; {rounds_per_s:.0} rounds/s",
                p.p50_us,
                p.p99_us,
                p.p999_us,
                p.max_us
            );
            let mut v = serde_json::to_value(bess_run::timing::PercentilesUs::from(p))?;
            v["rounds_per_s"] = serde_json::json!(rounds_per_s);
            write_json(json, &v)?;
        }
        BaselineCommand::Flood {
            scenario,
            run_id,
            rate_hz,
            seconds,
        } => {
            if !(rate_hz > 0.0 && rate_hz <= 100_000.0 && seconds > 0.0) {
                anyhow::bail!("--rate-hz {rate_hz} --seconds {seconds}: need 0 < rate ≤ 100 kHz and a positive duration");
            }
            let v = load(&scenario)?;
            let t0 = std::time::Instant::now();
            let sent = baseline::flood(&v, &run_id, rate_hz, seconds)?;
            let wall = t0.elapsed().as_secs_f64();
            println!(
                "flooded {sent} samples in {wall:.2} s ({:.0} samples/s)",
                sent as f64 / wall
            );
        }
        BaselineCommand::Pong {
            run_id,
            id,
            peers,
            rounds,
            cpu,
            fifo,
        } => {
            bess_run::die_with_parent();
            Controls {
                cpu,
                fifo_priority: fifo,
                ..Default::default()
            }
            .apply("pong");
            baseline::pong(&run_id, id, peers, rounds)?;
        }
    }
    Ok(())
}
