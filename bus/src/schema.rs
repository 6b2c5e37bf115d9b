//! How the shared-memory payloads look in the MCAP log: their ros2msg
//! descriptions, and the CDR codec both ways ([`encode`] as the recorder writes,
//! [`decode`] as every offline tool reads). The field lists follow the `#[repr(C)]`
//! declarations (reserved padding is not logged); a test decodes CDR by each
//! schema and compares every field, by name and value, with the struct, so a
//! schema that drifts from its type fails.

use crate::*;
use anyhow::{anyhow, Result};
pub use bess_recorder::encode;
use bess_recorder::{Field, FieldType, Log, Ros2Message};

/// A logged message of `channel` decoded as `T`.
pub fn decode<T: serde::de::DeserializeOwned>(data: &[u8], channel: &str) -> Result<T> {
    cdr::deserialize::<T>(data).map_err(|e| anyhow!("decoding a {channel} message: {e}"))
}

/// Every message of one channel in a log, decoded, in log order.
pub fn messages<T: serde::de::DeserializeOwned>(log: &Log, channel: Channel) -> Result<Vec<T>> {
    let topic = channel.topic();
    log.messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| decode(&m.data, &topic))
        .collect()
}

/// The sender id of a logged payload without decoding it: every payload starts
/// with the [`Header`], whose first field is the sender, after the 4-byte CDR
/// encapsulation header.
pub fn sender_of(data: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(data.get(4..8)?.try_into().ok()?))
}

const F64: FieldType = FieldType::F64;
const U64: FieldType = FieldType::U64;
const U32: FieldType = FieldType::U32;
const U8: FieldType = FieldType::U8;
const HEADER: FieldType = FieldType::Nested("bess_hil/Header", header_fields);
const APPLIED: FieldType = FieldType::Nested("bess_hil/AppliedRef", applied_fields);

fn f(name: &'static str, ty: FieldType) -> Field {
    Field { name, ty }
}

fn header_fields() -> Vec<Field> {
    vec![
        f("sender", U32),
        f("seq", U64),
        f("tick", U64),
        f("sim_time", F64),
        f("send_stamp_ns", U64),
    ]
}

fn applied_fields() -> Vec<Field> {
    vec![
        f("from", U32),
        f("exchange", U32),
        f("wire_tick", U64),
        f("estimator", U8),
        f("kind", U8),
    ]
}

impl Ros2Message for MeasurementMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/Measurement";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("soc", F64),
            f("load", F64),
            f("average_load", F64),
            f("links_up", U64),
            f("connected", U8),
            f("stop", U8),
        ]
    }
}

impl Ros2Message for SetpointMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/Setpoint";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("power", F64),
            f("power_estimate", F64),
            f("soc_estimate", F64),
            f("h_tilde_rate", FieldType::Array(&F64, 2)),
            f("messages_applied", U32),
            f("pid", U32),
            f("ready", U8),
            f("controls_requested", U8),
            f("controls_granted", U8),
        ]
    }
}

impl Ros2Message for EdgeMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/EdgeSample";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("to", U32),
            f("estimator", U8),
            f("kind", U8),
            f("cause", U8),
            f("exchange", U32),
            f("sent_tick", U64),
            f("apply_tick", U64),
            f("value", F64),
            f("rate", F64),
            f("funnel_rho0", F64),
            f("funnel_start", F64),
        ]
    }
}

impl Ros2Message for AgentEventMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/AgentEvent";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("peer", U32),
            f("kind", U8),
            f("estimator", U8),
            f("restart", U8),
            f("a", F64),
            f("b", F64),
        ]
    }
}

impl Ros2Message for TelemetryMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/Telemetry";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("local_funnel_ratio", FieldType::Array(&F64, 2)),
            f("compute_ns", U64),
            f("part", U32),
            f("applied_count", U32),
            f("applied", FieldType::Array(&APPLIED, APPLIED_PER_SAMPLE)),
        ]
    }
}

impl Ros2Message for PlantTickMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/PlantTick";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("deadline_ns", U64),
            f("lateness_ns", U64),
            f("compute_ns", U64),
            f("idle_ns", U64),
            f("overrun_periods", U64),
            f("chain_max_ns", U64),
            f("late_setpoints", U32),
            f("fresh_setpoints", U32),
            f("in_force_age", FieldType::Array(&U8, 32)),
            f("in_force_age_hi", FieldType::Array(&U8, 32)),
        ]
    }
}

impl Ros2Message for RecorderStatusMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/RecorderStatus";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("lag_max_ns", U64),
            f("lag_mean_ns", U64),
            f("backlog_max", U64),
            f("written", U64),
            f("lost", U64),
            f("file_bytes", U64),
            f("segment", U32),
        ]
    }
}

impl Ros2Message for SupervisionMsg {
    const TYPE_NAME: &'static str = "bess_hil/msg/Supervision";
    fn fields() -> Vec<Field> {
        vec![
            f("header", HEADER),
            f("battery", U32),
            f("pid", U32),
            f("kind", U8),
            f("exit_code", U32),
            f("signal", U32),
        ]
    }
}

/// The field list of a recorded message type, by its ros2 type name (a log's
/// schema name), for schema-driven tools such as the CSV export.
pub fn fields_of(type_name: &str) -> Option<Vec<Field>> {
    Some(match type_name {
        MeasurementMsg::TYPE_NAME => MeasurementMsg::fields(),
        SetpointMsg::TYPE_NAME => SetpointMsg::fields(),
        EdgeMsg::TYPE_NAME => EdgeMsg::fields(),
        AgentEventMsg::TYPE_NAME => AgentEventMsg::fields(),
        TelemetryMsg::TYPE_NAME => TelemetryMsg::fields(),
        PlantTickMsg::TYPE_NAME => PlantTickMsg::fields(),
        RecorderStatusMsg::TYPE_NAME => RecorderStatusMsg::fields(),
        SupervisionMsg::TYPE_NAME => SupervisionMsg::fields(),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bess_recorder::{decode_with_schema, encode, Value};
    use serde_json::Value as Json;

    /// Compares a decoded value with the struct's serde view, field by field.
    fn same(decoded: &Value, json: &Json, path: &str) {
        match (decoded, json) {
            (Value::Record(fields), Json::Object(map)) => {
                assert_eq!(
                    fields.len(),
                    map.len(),
                    "{path}: field count (schema vs struct)"
                );
                for (name, v) in fields {
                    let j = map
                        .get(name)
                        .unwrap_or_else(|| panic!("{path}.{name}: not a field of the struct"));
                    same(v, j, &format!("{path}.{name}"));
                }
            }
            (Value::List(items), Json::Array(js)) => {
                assert_eq!(items.len(), js.len(), "{path}: length");
                for (i, (v, j)) in items.iter().zip(js).enumerate() {
                    same(v, j, &format!("{path}[{i}]"));
                }
            }
            (Value::Int(i), j) => assert_eq!(Some(*i), j.as_u64(), "{path}"),
            (Value::Float(x), j) => assert_eq!(Some(*x), j.as_f64(), "{path}"),
            _ => panic!("{path}: shape differs: {decoded:?} vs {json}"),
        }
    }

    fn check<T: Ros2Message>(msg: &T) {
        let bytes = encode(msg).expect("encode");
        let decoded = decode_with_schema(&bytes, &T::fields()).expect("decode by schema");
        same(
            &decoded,
            &serde_json::to_value(msg).expect("json"),
            T::TYPE_NAME,
        );
    }

    fn header() -> Header {
        Header {
            sender: 3,
            seq: 11,
            tick: 12,
            sim_time: 0.0012,
            send_stamp_ns: 99,
            ..Default::default()
        }
    }

    #[test]
    fn every_schema_matches_its_struct_field_by_field() {
        // Distinct values everywhere, so a swapped field cannot pass.
        check(&MeasurementMsg {
            header: header(),
            soc: 0.8,
            load: 0.1,
            average_load: 0.09,
            links_up: 5,
            connected: 1,
            stop: 2,
            ..Default::default()
        });
        check(&SetpointMsg {
            header: header(),
            power: 0.11,
            power_estimate: 0.12,
            soc_estimate: 0.7,
            h_tilde_rate: [3.0, 4.0],
            messages_applied: 6,
            pid: 77,
            ready: 1,
            controls_requested: 7,
            controls_granted: 3,
            ..Default::default()
        });
        check(&EdgeMsg {
            header: header(),
            to: 4,
            estimator: 1,
            kind: 2,
            cause: 3,
            exchange: 13,
            sent_tick: 14,
            apply_tick: 15,
            value: 0.5,
            rate: -0.25,
            funnel_rho0: 0.6,
            funnel_start: 3.0,
            ..Default::default()
        });
        check(&AgentEventMsg {
            header: header(),
            peer: 2,
            kind: 6,
            estimator: 1,
            restart: 2,
            a: 1.5,
            b: 2.5,
            ..Default::default()
        });
        let mut t = TelemetryMsg {
            header: header(),
            local_funnel_ratio: [0.3, 0.4],
            compute_ns: 1234,
            part: 1,
            applied_count: 2,
            ..Default::default()
        };
        t.applied[0] = AppliedRef {
            from: 1,
            exchange: 2,
            wire_tick: 3,
            estimator: 1,
            kind: 1,
            ..Default::default()
        };
        t.applied[1] = AppliedRef {
            from: 5,
            exchange: 6,
            wire_tick: 7,
            estimator: 0,
            kind: 2,
            ..Default::default()
        };
        check(&t);
        let mut p = PlantTickMsg {
            header: header(),
            deadline_ns: 21,
            lateness_ns: 22,
            compute_ns: 23,
            idle_ns: 24,
            overrun_periods: 25,
            chain_max_ns: 26,
            late_setpoints: 27,
            fresh_setpoints: 28,
            ..Default::default()
        };
        for i in 0..64 {
            p.set_age(i, i as u8 + 100);
        }
        check(&p);
        check(&SupervisionMsg {
            header: header(),
            battery: 41,
            pid: 42,
            kind: SupervisionKind::Departed as u8,
            exit_code: 43,
            signal: 44,
            ..Default::default()
        });
        for code in 0..=255u8 {
            if let Ok(k) = SupervisionKind::try_from(code) {
                assert_eq!(k as u8, code);
            } else {
                assert!(code > SupervisionKind::Rejoined as u8, "{code}");
            }
        }
        check(&RecorderStatusMsg {
            header: header(),
            lag_max_ns: 31,
            lag_mean_ns: 32,
            backlog_max: 33,
            written: 34,
            lost: 35,
            file_bytes: 36,
            segment: 37,
            ..Default::default()
        });
    }

    #[test]
    fn schemas_carry_the_nested_header() {
        let s = SetpointMsg::schema();
        assert!(
            s.starts_with("bess_hil/Header header\nfloat64 power\n"),
            "{s}"
        );
        assert!(
            s.contains("MSG: bess_hil/Header\nuint32 sender\nuint64 seq\n"),
            "{s}"
        );
        assert!(TelemetryMsg::schema().contains("bess_hil/AppliedRef[16] applied"));
    }

    /// A log written before the `cause` byte existed decodes with cause "not
    /// stated": the byte sits where CDR wrote alignment padding (zeros) before.
    #[test]
    fn an_edge_sample_of_the_layout_before_causes_decodes_with_cause_unstated() {
        #[derive(serde::Serialize)]
        struct Before {
            header: Header,
            to: u32,
            estimator: u8,
            kind: u8,
            exchange: u32,
            sent_tick: u64,
            apply_tick: u64,
            value: f64,
            rate: f64,
            funnel_rho0: f64,
            funnel_start: f64,
        }
        let old = Before {
            header: Header {
                sender: 3,
                seq: 9,
                tick: 10,
                ..Default::default()
            },
            to: 4,
            estimator: 1,
            kind: 3,
            exchange: 13,
            sent_tick: 14,
            apply_tick: 15,
            value: 0.5,
            rate: -0.25,
            funnel_rho0: 0.6,
            funnel_start: 3.0,
        };
        let data = encode(&old).expect("encodes");
        let e: EdgeMsg = decode(&data, "bess/edge/3").expect("decodes");
        assert_eq!((e.to, e.kind, e.exchange, e.sent_tick), (4, 3, 13, 14));
        assert_eq!((e.value, e.funnel_start), (0.5, 3.0));
        let m = e.to_message().expect("valid codes");
        assert_eq!(m.cause, bess_agent::Cause::Unstated);
    }
}
