// The bess-live dashboard: a Foxglove WebSocket client of the process that serves
// this page. It subscribes to the run's channels, decodes each message with the
// ros2msg schema the server advertised (the log's own), and plots the live
// figures with uPlot. Everything it knows about the run comes from the channels
// and /config.json (the WebSocket port, the names of the kind codes).
import { FoxgloveClient } from "@foxglove/ws-protocol";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import uPlot from "uplot";


/** Points kept per plot: a minute at the default 50 Hz. */
const WINDOW = 3000;
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];

/** What the page has drawn, for people and for the browser test. */
const state = { connected: false, points: {}, events: [], messages: {} };
window.bessLive = state;

/**
 * A time plot whose series appear as their keys first arrive: x is the run's
 * simulated time (h) or the wall clock (s), each series keeps its last value
 * at every x (step-hold), the window holds the last WINDOW points.
 */
class LivePlot {
  constructor(id, title, { yLabel, log = false, xLabel = "sim time (h)", reference } = {}) {
    this.id = id;
    this.keys = [];
    this.xs = [];
    this.ys = new Map();
    this.last = new Map();
    this.log = log;
    this.reference = reference;
    this.opts = { title, yLabel, xLabel };
    const box = document.createElement("figure");
    box.id = id;
    box.className = "plot";
    document.getElementById("plots").appendChild(box);
    this.box = box;
    this.plot = null;
    this.dirty = false;
    state.points[id] = 0;
  }

  /** One x with the values of some series (the others hold theirs). */
  push(x, values) {
    for (const [k, v] of Object.entries(values)) {
      if (!this.ys.has(k)) {
        this.keys.push(k);
        this.ys.set(k, this.xs.map(() => null));
        this.plot?.destroy();
        this.plot = null;
      }
      // A value that is not a number (an average over no battery) draws nothing;
      // on a log axis, values under its floor sit on the floor.
      const value = Number.isFinite(v) ? v : null;
      this.last.set(
        k,
        this.log && value !== null ? Math.min(Math.max(value, this.log.floor), this.log.ceiling) : value,
      );
    }
    if (this.xs.length && x < this.xs[this.xs.length - 1]) return;
    this.xs.push(x);
    for (const k of this.keys) this.ys.get(k).push(this.last.get(k) ?? null);
    if (this.xs.length > WINDOW) {
      this.xs.shift();
      for (const k of this.keys) this.ys.get(k).shift();
    }
    state.points[this.id] += 1;
    this.dirty = true;
  }

  draw() {
    if (!this.dirty || this.xs.length < 2) return;
    this.dirty = false;
    const keys = this.reference ? [...this.keys, this.reference.label] : this.keys;
    const data = [this.xs, ...this.keys.map((k) => this.ys.get(k))];
    if (this.reference) data.push(this.xs.map(() => this.reference.value));
    if (!this.plot) {
      this.plot = new uPlot(
        {
          title: this.opts.title,
          width: this.box.clientWidth || 560,
          height: 240,
          scales: {
            x: { time: false },
            y: this.log ? { distr: 3, range: [this.log.floor, this.log.ceiling] } : {},
          },
          axes: [
            { label: this.opts.xLabel },
            {
              label: this.opts.yLabel,
              size: 70,
              // Log axes: small powers of ten as 1e-4, not rounded to 0.
              values: this.log
                ? (u, splits) => splits.map((v) => (v == null ? "" : v >= 0.01 ? String(v) : v.toExponential(0)))
                : undefined,
            },
          ],
          series: [
            {},
            ...keys.map((k, i) => {
              // The yardsticks (true averages, the funnel's bound) are black and dashed.
              const yardstick = k.startsWith("true ") || (this.reference && i === keys.length - 1);
              return {
                label: k,
                stroke: yardstick ? "#000" : COLORS[i % COLORS.length],
                dash: yardstick ? [6, 4] : undefined,
                width: yardstick ? 2 : 1.5,
                points: { show: false },
              };
            }),
          ],
        },
        data,
        this.box,
      );
    } else {
      this.plot.setData(data);
    }
  }
}

const plots = {
  soc: new LivePlot("soc", "SoC per battery", { yLabel: "SoC" }),
  socEstimate: new LivePlot("soc-estimate", "SoC average: estimates Ê_a,i against the true average", { yLabel: "SoC" }),
  powerEstimate: new LivePlot("power-estimate", "Power average: estimates P̂_a,i against the true average load", { yLabel: "power (p.u.)" }),
  // Judged by the observer over every tick with both ends' estimates, as the run
  // report does; the largest per 50 ms. A gap: the edge was not judged (link down,
  // edge dropped, or an end without a live agent).
  funnelPower: new LivePlot("funnel-power", "Power estimator: |P̂_a − P̂_b| / ρ per edge (must stay under 1)", {
    yLabel: "|δ|/ρ",
    log: { floor: 1e-4, ceiling: 3 },
    reference: { label: "ρ (ratio 1)", value: 1 },
  }),
  funnelSoc: new LivePlot("funnel-soc", "SoC estimator: |Ê_a − Ê_b| / ρ per edge (must stay under 1)", {
    yLabel: "|δ|/ρ",
    log: { floor: 1e-4, ceiling: 3 },
    reference: { label: "ρ (ratio 1)", value: 1 },
  }),
  edges: new LivePlot("edges", "Edge messages per second, per directed edge", { yLabel: "messages/s", xLabel: "observer uptime (s)" }),
  lateness: new LivePlot("lateness", "Plant: worst wake-up lateness per second and missed deadlines (every tick)", {
    yLabel: "µs / count",
    xLabel: "observer uptime (s)",
  }),
  recorder: new LivePlot("recorder", "Recorder lag (per 100 ms) and samples lost", {
    yLabel: "ms / count",
    xLabel: "seconds since the first status seen",
  }),
};

/** Latest measurement per battery: the true averages come from these. */
const latest = new Map();

function mean(values) {
  return values.length ? values.reduce((a, b) => a + b, 0) / values.length : NaN;
}

function onMeasurement(m) {
  const t = m.header.sim_time;
  const id = m.topic.split("/").pop();
  latest.set(id, m);
  plots.soc.push(t, { [`battery ${id}`]: m.soc });
}

function onSetpoint(m) {
  if (m.ready) return;
  const t = m.header.sim_time;
  const live = [...latest.values()].filter((x) => x.connected);
  plots.socEstimate.push(t, {
    [`Ê ${m.header.sender}`]: m.soc_estimate,
    "true average": mean(live.map((x) => x.soc)),
  });
  plots.powerEstimate.push(t, {
    [`P̂ ${m.header.sender}`]: m.power_estimate,
    "true average load": mean(live.map((x) => x.load)),
  });
}

/** The observer's per-edge funnel ratios: the largest since its previous sample. */
function onLiveFunnels(f) {
  const power = {};
  const soc = {};
  for (const [edge, [p, e]] of Object.entries(f.ratio_max)) {
    power[`edge ${edge}`] = p ?? NaN;
    soc[`edge ${edge}`] = e ?? NaN;
  }
  plots.funnelPower.push(f.sim_time_h, power);
  plots.funnelSoc.push(f.sim_time_h, soc);
}

/** The scenario's timeline, announced when the plant's clock reaches it. */
let timeline = [];

function onPlantTick(m) {
  while (timeline.length && timeline[0].at <= m.header.sim_time) {
    const e = timeline.shift();
    const what = e.battery != null ? `battery ${e.battery}` : e.link ? `link ${e.link.join("–")}` : "";
    addEvent(`t = ${e.at.toFixed(3)} h · scenario: ${e.action} ${what}`);
  }
}

let recorderStart = null;

function onRecorderStatus(m) {
  const stamp = Number(m.header.send_stamp_ns) / 1e9;
  recorderStart ??= stamp;
  plots.recorder.push(stamp - recorderStart, {
    "lag max (ms)": Number(m.lag_max_ns) / 1e6,
    "lost (count)": Number(m.lost),
  });
}

function onLiveStats(s) {
  const values = {};
  for (const [edge, n] of Object.entries(s.edge_messages)) values[edge] = n / Math.max(s.interval_s, 1e-3);
  if (Object.keys(values).length) plots.edges.push(s.uptime_s, values);
  // Counted by the observer over every plant tick, not over the forwarded ones.
  plots.lateness.push(s.uptime_s, {
    "worst lateness (µs)": s.plant.lateness_max_us,
    "missed deadlines (total)": s.plant.missed_total,
  });
  const total = Object.values(s.channels).reduce(
    (a, c) => ({ d: a.d + c.downsampled, l: a.l + c.lost, f: a.f + c.forwarded }),
    { d: 0, l: 0, f: 0 },
  );
  const first = s.funnels.first_tick;
  if (first > 0) {
    const notice = document.getElementById("notice");
    notice.hidden = false;
    notice.textContent =
      `This observer attached at tick ${first}: funnel restarts before then were not seen, ` +
      "so an edge restarted earlier is judged against its initial funnel until its next restart.";
  }
  document.getElementById("dropped").textContent =
    `observer: ${total.f} forwarded, ${total.d} downsampled (rate ${s.rate_hz} Hz per series), ${total.l} lost`;
}

function addEvent(text) {
  state.events.push(text);
  const li = document.createElement("li");
  li.textContent = text;
  const list = document.getElementById("event-list");
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

function eventText(config, topic, m) {
  const t = m.header.sim_time.toFixed(3);
  if (topic === "bess/agent_event") {
    const kind = config.agent_event_kinds[m.kind] ?? `kind ${m.kind}`;
    const peer = m.peer ? ` (peer ${m.peer})` : "";
    return `t = ${t} h · agent ${m.header.sender}: ${kind}${peer}`;
  }
  const kind = config.supervision_kinds[m.kind] ?? `kind ${m.kind}`;
  return `t = ${t} h · supervision: ${kind}, battery ${m.battery}`;
}

async function main() {
  const config = await (await fetch("/config.json")).json();
  timeline = [...config.timeline].sort((a, b) => a.at - b.at);
  document.querySelector("header h1").textContent = `bess-hil live · ${config.scenario}`;
  const status = document.getElementById("status");
  const url = `ws://${location.hostname}:${config.ws_port}`;
  // foxglove.sdk.v1: the Foxglove SDK's name of the ws-protocol this client speaks.
  const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
  const subscriptions = new Map();
  client.on("open", () => {
    state.connected = true;
    status.textContent = `connected to ${url}`;
  });
  client.on("close", () => {
    state.connected = false;
    status.textContent = `disconnected from ${url} (the run ended or the observer stopped)`;
  });
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      const reader =
        ch.encoding === "cdr" ? new MessageReader(parse(ch.schema, { ros2: true })) : null;
      subscriptions.set(client.subscribe(ch.id), { topic: ch.topic, reader });
    }
  });
  client.on("message", ({ subscriptionId, data }) => {
    const sub = subscriptions.get(subscriptionId);
    if (!sub) return;
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    state.messages[sub.topic] = (state.messages[sub.topic] ?? 0) + 1;
    if (!sub.reader) {
      const json = () => JSON.parse(new TextDecoder().decode(bytes));
      if (sub.topic === "bess/live_stats") onLiveStats(json());
      else if (sub.topic === "bess/live_funnels") onLiveFunnels(json());
      return;
    }
    const m = sub.reader.readMessage(bytes);
    m.topic = sub.topic;
    if (sub.topic.startsWith("bess/measurement/")) onMeasurement(m);
    else if (sub.topic === "bess/setpoint") onSetpoint(m);
    else if (sub.topic === "bess/plant_tick") onPlantTick(m);
    else if (sub.topic === "bess/recorder_status") onRecorderStatus(m);
    else if (sub.topic === "bess/agent_event" || sub.topic === "bess/supervision") {
      // Certificate records are bookkeeping, not events a person watches for.
      if (sub.topic === "bess/agent_event" && config.agent_event_kinds[m.kind] === "CertificateRecord") return;
      addEvent(eventText(config, sub.topic, m));
    }
  });
  const frame = () => {
    for (const p of Object.values(plots)) p.draw();
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
}

main().catch((e) => {
  document.getElementById("status").textContent = `error: ${e}`;
});
