//! The agent contract as data: every layout an agent process reads or writes, with
//! its iceoryx2 type name, size, alignment and field offsets, computed from the
//! `#[repr(C)]` structs themselves. `agent/CONTRACT.md` carries this table and the
//! Python package carries it as `layouts.json`; tests fail when either drifts.

use crate::*;
use serde::Serialize;

/// One field of a layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldLayout {
    pub name: &'static str,
    /// As written in Rust: `u32`, `f64`, `[u8; 6]`, `Header`, `[AppliedRef; 16]`.
    pub ty: &'static str,
    pub offset: usize,
    pub size: usize,
}

/// One message layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Layout {
    /// The Rust type.
    pub rust: &'static str,
    /// The iceoryx2 type name a peer must announce (matched with size and alignment).
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<FieldLayout>,
}

macro_rules! layout {
    ($t:ident, $name:literal { $($f:ident : $ty:ty),* $(,)? }) => {{
        let fields = vec![$(FieldLayout {
            name: stringify!($f),
            ty: stringify!($ty),
            offset: std::mem::offset_of!($t, $f),
            size: std::mem::size_of::<$ty>(),
        }),*];
        Layout {
            rust: stringify!($t),
            type_name: $name,
            size: std::mem::size_of::<$t>(),
            align: std::mem::align_of::<$t>(),
            fields,
        }
    }};
}

/// Every layout an agent process touches, nested types first.
pub fn layouts() -> Vec<Layout> {
    vec![
        layout!(Header, "bess_hil::Header" {
            sender: u32, _reserved: u32, seq: u64, tick: u64, sim_time: f64, send_stamp_ns: u64,
        }),
        layout!(MeasurementMsg, "bess_hil::Measurement" {
            header: Header, soc: f64, load: f64, average_load: f64, links_up: u64,
            connected: u8, stop: u8, _reserved: [u8; 6],
        }),
        layout!(SetpointMsg, "bess_hil::Setpoint" {
            header: Header, power: f64, power_estimate: f64, soc_estimate: f64,
            h_tilde_rate: [f64; 2], messages_applied: u32, pid: u32, ready: u8,
            controls_requested: u8, controls_granted: u8, _reserved: [u8; 5],
        }),
        layout!(EdgeMsg, "bess_hil::EdgeSample" {
            header: Header, to: u32, estimator: u8, kind: u8, cause: u8, _reserved: u8,
            exchange: u32, _reserved2: u32, sent_tick: u64, apply_tick: u64, value: f64,
            rate: f64, funnel_rho0: f64, funnel_start: f64,
        }),
        layout!(AgentEventMsg, "bess_hil::AgentEvent" {
            header: Header, peer: u32, kind: u8, estimator: u8, restart: u8, _reserved: u8,
            a: f64, b: f64,
        }),
        layout!(AppliedRef, "bess_hil::AppliedRef" {
            from: u32, exchange: u32, wire_tick: u64, estimator: u8, kind: u8,
            _reserved: [u8; 6],
        }),
        layout!(TelemetryMsg, "bess_hil::Telemetry" {
            header: Header, local_funnel_ratio: [f64; 2], compute_ns: u64, part: u32,
            applied_count: u32, applied: [AppliedRef; 16],
        }),
    ]
}

/// The layouts as the markdown table of `agent/CONTRACT.md`.
pub fn layouts_markdown() -> String {
    let mut s = String::new();
    for l in layouts() {
        s.push_str(&format!(
            "#### `{}` — type name `{}`, {} bytes, alignment {}\n\n| field | type | offset | size |\n|---|---|---|---|\n",
            l.rust, l.type_name, l.size, l.align
        ));
        for f in &l.fields {
            s.push_str(&format!(
                "| `{}` | `{}` | {} | {} |\n",
                f.name, f.ty, f.offset, f.size
            ));
        }
        s.push('\n');
    }
    s
}

/// Markers around the generated part of `agent/CONTRACT.md`.
pub const BEGIN: &str = "<!-- generated: bess_bus::contract::layouts_markdown -->";
pub const END: &str = "<!-- end generated -->";

/// `doc` with its generated part replaced by `generated`; `None` without markers.
pub fn with_generated(doc: &str, generated: &str) -> Option<String> {
    let (head, rest) = doc.split_once(BEGIN)?;
    let (_, tail) = rest.split_once(END)?;
    Some(format!("{head}{BEGIN}\n\n{generated}{END}{tail}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// `file` must hold `want`; with BESS_UPDATE_CONTRACT=1 it is rewritten instead.
    fn check(file: &str, want: &str) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(file);
        if std::env::var_os("BESS_UPDATE_CONTRACT").is_some() {
            std::fs::write(&path, want).expect("write");
            return;
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "{file} does not match the layouts in the code: run `BESS_UPDATE_CONTRACT=1 cargo test -p bess-bus contract` and review the diff"
        );
    }

    #[test]
    fn the_contract_document_carries_the_layouts_of_the_code() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../agent/CONTRACT.md");
        let doc = std::fs::read_to_string(path).expect("agent/CONTRACT.md");
        let want = with_generated(&doc, &layouts_markdown()).expect("the markers");
        check("agent/CONTRACT.md", &want);
    }

    #[test]
    fn the_python_package_carries_the_layouts_of_the_code() {
        let mut json = serde_json::to_string_pretty(&layouts()).expect("json");
        json.push('\n');
        check("agent/python/bess_agent/layouts.json", &json);
    }

    #[test]
    fn every_layout_is_covered_field_by_field_without_gaps() {
        for l in layouts() {
            let mut end = 0;
            for f in &l.fields {
                assert_eq!(f.offset, end, "{}.{}: a gap or overlap", l.rust, f.name);
                end = f.offset + f.size;
            }
            assert_eq!(end, l.size, "{}: fields do not fill the layout", l.rust);
        }
        let applied = crate::APPLIED_PER_SAMPLE;
        assert_eq!(applied, 16, "the contract table says [AppliedRef; 16]");
    }
}
