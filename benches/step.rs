//! Benchmarks of the core: one agent step (ns per step) and a whole Case 1 run
//! (ticks per second of the deterministic runner). `cargo bench --bench step`.

use bess_agent::{Measurement, StepInput, StepOutput};
use bess_hil::Sim;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;

fn scenario(name: &str) -> bess_config::ValidScenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("config/scenarios/{name}.toml"));
    match bess_config::load(&path) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn agent_step(c: &mut Criterion) {
    let v = scenario("case1-event");
    let mut sim = Sim::new(&v);
    for _ in 0..20_000 {
        sim.step(); // past the transient: a steady-state agent
    }
    let Some(agent) = sim.agents[1].as_ref().map(|d| d.agent().clone()) else {
        return;
    };
    let m = Measurement {
        soc: sim.plant.batteries[1].soc,
        load: sim.plant.load(1, 2.0),
        connected: true,
        average_load: 0.0,
    };
    let mut out = StepOutput::default();
    let mut g = c.benchmark_group("agent_step");
    g.throughput(Throughput::Elements(1));
    g.bench_function("case1_middle_agent", |b| {
        b.iter_batched_ref(
            || agent.clone(),
            |a| {
                let input = StepInput {
                    tick: 20_000,
                    time: 2.0,
                    measurement: m,
                    links: &[],
                    inbox: &[],
                };
                a.step(black_box(&input), &mut out);
                black_box(out.setpoint.power)
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn whole_run(c: &mut Criterion) {
    let v = scenario("case1-event");
    let ticks = v.scenario.time.ticks();
    let mut g = c.benchmark_group("case1_run");
    g.sample_size(10);
    g.throughput(Throughput::Elements(ticks));
    g.bench_function("sim_90k_ticks", |b| {
        b.iter(|| {
            let mut sim = Sim::new(&v);
            while !sim.done() {
                sim.step();
            }
            black_box(sim.report().ticks)
        })
    });
    g.finish();
}

criterion_group!(benches, agent_step, whole_run);
criterion_main!(benches);
