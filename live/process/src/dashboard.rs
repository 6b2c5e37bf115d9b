//! The built-in dashboard: a page and its script, compiled into the binary
//! (`dashboard/dist/`, built from `dashboard/src/` with npm; a Rust build needs no
//! Node.js and a run needs no CDN), served over plain HTTP from one thread. The
//! page is a Foxglove WebSocket client of this same process: it learns the
//! WebSocket port from `/config.json`.

use anyhow::{Context, Result};
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};

const INDEX: &str = include_str!("../dashboard/index.html");
const SCRIPT: &str = include_str!("../dashboard/dist/dashboard.js");
const STYLE: &str = include_str!("../dashboard/dist/dashboard.css");

/// Binds `addr` and serves the dashboard from a background thread; returns the
/// bound address.
pub fn serve(addr: SocketAddr, ws_port: u16) -> Result<SocketAddr> {
    let listener =
        TcpListener::bind(addr).with_context(|| format!("serving the dashboard on {addr}"))?;
    let bound = listener.local_addr()?;
    std::thread::Builder::new()
        .name("bess-live-http".into())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                // One request per connection, answered in turn: a handful of files.
                let _ = answer(stream, ws_port);
            }
        })
        .context("starting the dashboard thread")?;
    Ok(bound)
}

/// The response to a request line's path: status, content type, body.
fn route(path: &str, ws_port: u16) -> (&'static str, &'static str, String) {
    match path.split('?').next().unwrap_or("") {
        "/" | "/index.html" => ("200 OK", "text/html; charset=utf-8", INDEX.to_string()),
        "/dashboard.js" => (
            "200 OK",
            "text/javascript; charset=utf-8",
            SCRIPT.to_string(),
        ),
        "/dashboard.css" => ("200 OK", "text/css; charset=utf-8", STYLE.to_string()),
        "/config.json" => (
            "200 OK",
            "application/json",
            format!("{{\"ws_port\":{ws_port}}}"),
        ),
        _ => ("404 Not Found", "text/plain", "not found\n".to_string()),
    }
}

fn answer(stream: TcpStream, ws_port: u16) -> std::io::Result<()> {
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
        route(path, ws_port)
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
    fn routes_serve_the_page_its_files_and_the_port() {
        assert_eq!(route("/", 9).0, "200 OK");
        assert!(route("/", 9).2.contains("dashboard.js"));
        assert_eq!(route("/config.json?x=1", 8765).2, "{\"ws_port\":8765}");
        assert_eq!(
            route("/dashboard.js", 9).1,
            "text/javascript; charset=utf-8"
        );
        assert_eq!(route("/../etc/passwd", 9).0, "404 Not Found");
    }
}
