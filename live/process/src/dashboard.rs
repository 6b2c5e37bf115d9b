//! The built-in dashboard: a page and its script, compiled into the binary
//! (`dashboard/dist/`, built from `dashboard/src/` with npm; a Rust build needs no
//! Node.js and a run needs no CDN), served over plain HTTP from one thread. The
//! page is a Foxglove WebSocket client of this same process: it learns the
//! WebSocket port, the names of the kind codes and the scenario's timeline (its
//! faults, announced on the page when the plant's clock reaches them) from
//! `/config.json`.

use anyhow::{Context, Result};
use bess_config::Scenario;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};

const INDEX: &str = include_str!("../dashboard/index.html");
const SCRIPT: &str = include_str!("../dashboard/dist/dashboard.js");
const STYLE: &str = include_str!("../dashboard/dist/dashboard.css");

/// Binds `addr` and serves the dashboard of a run of `scenario` from a background
/// thread; returns the bound address.
pub fn serve(addr: SocketAddr, ws_port: u16, scenario: &Scenario) -> Result<SocketAddr> {
    let config = config(ws_port, scenario);
    let listener =
        TcpListener::bind(addr).with_context(|| format!("serving the dashboard on {addr}"))?;
    let bound = listener.local_addr()?;
    std::thread::Builder::new()
        .name("bess-live-http".into())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                // One request per connection, answered in turn: a handful of files.
                let _ = answer(stream, &config);
            }
        })
        .context("starting the dashboard thread")?;
    Ok(bound)
}

/// The response to a request line's path: status, content type, body.
fn route(path: &str, config: &str) -> (&'static str, &'static str, String) {
    match path.split('?').next().unwrap_or("") {
        "/" | "/index.html" => ("200 OK", "text/html; charset=utf-8", INDEX.to_string()),
        "/dashboard.js" => (
            "200 OK",
            "text/javascript; charset=utf-8",
            SCRIPT.to_string(),
        ),
        "/dashboard.css" => ("200 OK", "text/css; charset=utf-8", STYLE.to_string()),
        "/config.json" => ("200 OK", "application/json", config.to_string()),
        _ => ("404 Not Found", "text/plain", "not found\n".to_string()),
    }
}

/// What the page needs to know: the WebSocket port, the names of the kind codes
/// (from the bus's enums, the one place they are written) and the scenario's
/// name and timeline.
fn config(ws_port: u16, scenario: &Scenario) -> String {
    fn names<K: TryFrom<u8> + std::fmt::Debug>() -> serde_json::Map<String, serde_json::Value> {
        (0..=u8::MAX)
            .filter_map(|c| {
                K::try_from(c)
                    .ok()
                    .map(|k| (c.to_string(), format!("{k:?}").into()))
            })
            .collect()
    }
    serde_json::json!({
        "ws_port": ws_port,
        "agent_event_kinds": names::<bess_bus::AgentEventKind>(),
        "supervision_kinds": names::<bess_bus::SupervisionKind>(),
        "scenario": scenario.name,
        "timeline": scenario.events,
    })
    .to_string()
}

fn answer(stream: TcpStream, config: &str) -> std::io::Result<()> {
    stream.set_read_timeout(Some(std::time::Duration::from_secs(5)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut request = String::new();
    reader.read_line(&mut request)?;
    // Skip the headers.
    let mut line = String::new();
    while reader.read_line(&mut line)? > 2 {
        line.clear();
    }
    let mut parts = request.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let (status, kind, body) = if method == "GET" {
        route(path, config)
    } else {
        (
            "405 Method Not Allowed",
            "text/plain",
            "GET only\n".to_string(),
        )
    };
    let mut out = stream;
    write!(
        out,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    out.write_all(body.as_bytes())?;
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_serve_the_page_its_files_and_the_config() {
        let scenario = bess_config::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../config/scenarios/fault-kill-restart.toml"),
        )
        .expect("scenario")
        .scenario;
        let c = config(8765, &scenario);
        assert_eq!(route("/", &c).0, "200 OK");
        assert!(route("/", &c).2.contains("dashboard.js"));
        let config: serde_json::Value =
            serde_json::from_str(&route("/config.json?x=1", &c).2).expect("JSON");
        assert_eq!(config["timeline"][0]["action"], "kill");
        assert_eq!(config["timeline"][0]["battery"], 2);
        assert_eq!(config["ws_port"], 8765);
        assert_eq!(config["supervision_kinds"]["3"], "Departed");
        assert_eq!(config["agent_event_kinds"]["0"], "FunnelStarted");
        assert_eq!(
            route("/dashboard.js", &c).1,
            "text/javascript; charset=utf-8"
        );
        assert_eq!(route("/../etc/passwd", &c).0, "404 Not Found");
    }
}
