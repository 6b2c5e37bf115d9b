//! The bus's messages in a log: every message of one channel, decoded by its type.

use crate::Log;
use bess_bus::Channel;

/// Every message of one channel in a log, decoded, in log order.
pub fn messages<T: serde::de::DeserializeOwned>(
    log: &Log,
    channel: Channel,
) -> anyhow::Result<Vec<T>> {
    let topic = channel.topic();
    log.messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| bess_bus::schema::decode(&m.data, &topic))
        .collect()
}

#[cfg(test)]
mod tests {
    use crate::{decode_with_schema, encode, Value};
    use bess_bus::fields::Ros2Message;
    use bess_bus::schema::decode;
    use bess_bus::*;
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
        assert_eq!(e.cause, 0, "not stated");
    }
}
