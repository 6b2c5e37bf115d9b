"""Decodes a bess-hil run log with an independent reader (the `mcap` and
`mcap-ros2-support` Python packages) and checks it against the run's report.

usage: python3 tests/decode_mcap.py OUT_DIR   (OUT_DIR has run.mcap and report.json)
"""
import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

out = sys.argv[1]
report = json.load(open(f"{out}/report.json"))
ticks = report["ticks"]
n = report["batteries"]
counts = Counter()
causes = Counter()
first_setpoint = None
late_ticks = 0
with open(f"{out}/run.mcap", "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count > 0, "no summary / messages"
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["run_info"]["scenario"] == report["scenario"], meta["run_info"]
    # The plant's own timing, as the recorder stored it.
    assert json.loads(meta["plant_timing"]["plant_timing_json"])["ticks"] == ticks
    lost = {k: v for k, v in meta["recorder_stats"].items() if k.endswith(".lost") and v != "0"}
    assert not lost, f"lost samples: {lost}"
    assert [a.name for a in reader.iter_attachments()] == ["scenario.toml"]
    for schema, channel, message, m in reader.iter_decoded_messages():
        counts[channel.topic] += 1
        if channel.topic == "bess/setpoint" and m.ready == 0 and first_setpoint is None:
            first_setpoint = m
        if channel.topic == "bess/plant_tick" and m.overrun_periods > 0:
            late_ticks += 1
        if channel.topic.startswith("bess/edge/"):
            causes[m.cause] += 1
        if channel.topic == "bess/plant_tick":
            assert len(m.in_force_age) == 32 and len(m.in_force_age_hi) == 32, m

# One measurement per tick per agent (+ the stop message), and setpoints to match.
for i in range(1, n + 1):
    assert counts[f"bess/measurement/{i}"] == ticks + 1, counts
assert counts["bess/setpoint"] >= n * ticks * 0.95, counts
# One plant tick sample per tick; its overruns are the report's; the recorder's status.
assert counts["bess/plant_tick"] == ticks, counts
assert late_ticks == report["timing"]["overruns"], (late_ticks, report["timing"]["overruns"])
assert counts["bess/recorder_status"] > 0, counts
# Field values: the first setpoint is tick 0's, and every edge sample is an event.
assert first_setpoint.header.tick == 0 and 0.0 < first_setpoint.power < 1.0, first_setpoint
edges = sum(v for k, v in counts.items() if k.startswith("bess/edge/"))
on_wire = sum(e["messages_on_wire"] for e in report["estimators"])
assert edges == on_wire, f"edge samples {edges} vs messages on the wire in the report {on_wire}"
# Each sample's cause byte (1 = trigger, see bus/src/agent_to_agent.rs) as the report counts it.
triggers = sum(e["messages_by_cause"]["trigger"] for e in report["estimators"])
assert causes[1] == triggers, f"trigger-caused samples {causes[1]} vs the report's {triggers}"
assert set(causes) <= set(range(8)), causes
print(f"decoded {sum(counts.values())} messages on {len(counts)} channels with the Python mcap reader; "
      f"{edges} edge samples = report's messages on the wire ({triggers} by triggers); no losses")
