// An independent Foxglove WebSocket client for tests/live.rs: connects to a
// bess-live observer, subscribes to every channel it advertises, decodes every
// message with the schema the server advertised (ros2msg/CDR via
// @foxglove/rosmsg2-serialization, or JSON), and writes what it saw as JSON.
//
//   node client.mjs ws://127.0.0.1:PORT OUT.json MAX_SECONDS
//
// It ends when the server closes the connection (the run ended) or after
// MAX_SECONDS.
import wsProtocol from "@foxglove/ws-protocol";
import rosmsg from "@foxglove/rosmsg";
import serialization from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";
import { writeFileSync } from "node:fs";

const { FoxgloveClient } = wsProtocol;
const { parse } = rosmsg;
const { MessageReader } = serialization;

const [url, out, maxSeconds] = process.argv.slice(2);
// foxglove.sdk.v1 is the Foxglove SDK's name for the same protocol as
// foxglove.websocket.v1 (which this client library was written for).
const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
const bySubscription = new Map();
const topics = {};
let finished = false;

client.on("advertise", (channels) => {
  for (const ch of channels) {
    const reader =
      ch.encoding === "cdr" && ch.schemaEncoding === "ros2msg"
        ? new MessageReader(parse(ch.schema, { ros2: true }))
        : null;
    topics[ch.topic] = {
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding,
      schema: ch.schema,
      encoding: ch.encoding,
      messages: [],
      undecodable: 0,
    };
    bySubscription.set(client.subscribe(ch.id), { topic: ch.topic, encoding: ch.encoding, reader });
  }
});

client.on("message", ({ subscriptionId, data }) => {
  const sub = bySubscription.get(subscriptionId);
  if (!sub) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const entry = { hex: Buffer.from(bytes).toString("hex") };
  try {
    if (sub.reader) {
      const m = sub.reader.readMessage(bytes);
      entry.sender = m.header.sender;
      entry.seq = Number(m.header.seq);
      entry.tick = Number(m.header.tick);
      entry.send_stamp_ns = Number(m.header.send_stamp_ns);
      // A few fields checked value for value against the log.
      for (const f of ["soc", "load", "power", "soc_estimate", "lateness_ns", "kind", "value"]) {
        if (f in m) entry[f] = typeof m[f] === "bigint" ? Number(m[f]) : m[f];
      }
    } else if (sub.encoding === "json") {
      entry.json = JSON.parse(new TextDecoder().decode(bytes));
    }
  } catch (e) {
    topics[sub.topic].undecodable += 1;
    entry.error = String(e);
  }
  topics[sub.topic].messages.push(entry);
});

function finish(reason) {
  if (finished) return;
  finished = true;
  writeFileSync(out, JSON.stringify({ reason, topics }));
  process.exit(0);
}
client.on("close", () => finish("closed"));
client.on("error", (e) => {
  console.error(`client error: ${e?.message ?? e}`);
});
setTimeout(() => finish("timeout"), Number(maxSeconds) * 1000);
