//! The agent contract as data: every layout an agent process reads or writes, with
//! its iceoryx2 type name, size, alignment and field offsets, computed from the
//! `#[repr(C)]` structs themselves (their one declaration, `bess_bus::message!`). `agent/CONTRACT.md` carries this table and the
//! Python package carries it as `layouts.json`; tests fail when either drifts.

pub use bess_bus::fields::{FieldLayout, Layout};

/// Every layout an agent process touches, nested types first: the payloads of
/// the agent-facing rows of the channel table ([`bess_bus::channel::agent_layouts`]).
pub fn layouts() -> Vec<Layout> {
    bess_bus::channel::agent_layouts()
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
pub const BEGIN: &str = "<!-- generated: bess_agent_wire::contract::layouts_markdown -->";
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
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(file);
        if std::env::var_os("BESS_UPDATE_CONTRACT").is_some() {
            std::fs::write(&path, want).expect("write");
            return;
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "{file} does not match the layouts in the code: run `BESS_UPDATE_CONTRACT=1 cargo test -p bess-agent-wire contract` and review the diff"
        );
    }

    #[test]
    fn the_contract_document_carries_the_layouts_of_the_code() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../CONTRACT.md");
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
        let applied = bess_bus::APPLIED_PER_SAMPLE;
        assert_eq!(applied, 16, "the contract table says [AppliedRef; 16]");
    }
}
