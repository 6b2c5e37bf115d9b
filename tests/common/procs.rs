//! Child processes of a test: killed when the test ends (also when it fails),
//! their stdout read line by line, waited for with a limit.

use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Stops a child when the test ends, also when it fails: SIGTERM first, so a
/// launcher stops its run and removes its shared-memory files (a SIGKILLed one
/// cannot, and its children die with it by their parent-death signal), then
/// SIGKILL if it is still there after 5 s.
pub struct Reaped(pub Child);
impl Drop for Reaped {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            bess_bus::process::sys::signal(self.0.id(), bess_bus::process::sys::SIGTERM);
            let deadline = Instant::now() + Duration::from_secs(5);
            while matches!(self.0.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Spawns a process with its stdout read line by line in a thread; the lines
/// arrive on the receiver (and are echoed, for the test's log).
pub fn spawn_lines(c: &mut Command) -> (Reaped, mpsc::Receiver<String>) {
    let mut child = c.stdout(Stdio::piped()).spawn().expect("spawn");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(|l| l.ok())
        {
            println!("| {line}");
            let _ = tx.send(line);
        }
    });
    (Reaped(child), rx)
}

/// Waits for a line containing `marker` and returns the address after it
/// (`ws://ADDR` or `http://ADDR/`).
pub fn address_after(rx: &mpsc::Receiver<String>, marker: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) {
            if let Some(rest) = line.split(marker).nth(1) {
                return rest
                    .split(|c: char| c.is_whitespace() || c == '/')
                    .next()
                    .unwrap_or_default()
                    .to_string();
            }
        }
    }
    panic!("no line with {marker:?} within 60 s");
}

pub fn wait_exit(child: &mut Reaped, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(s) = child.0.try_wait().expect("wait") {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "process did not end within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
