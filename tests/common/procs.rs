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
            bess_run::process::sys::signal(self.0.id(), bess_run::process::sys::SIGTERM);
            let deadline = Instant::now() + Duration::from_secs(5);
            while matches!(self.0.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A `bess-hil run` in the background. If the test ends before it does (a failed
/// assertion), it gets SIGTERM, which stops its whole run within a second.
pub struct Launcher(pub Option<Child>);
impl Launcher {
    pub fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, |c| c.id())
    }
    /// Waits for its end and takes its output.
    pub fn finish(mut self) -> std::process::Output {
        self.0
            .take()
            .expect("running")
            .wait_with_output()
            .expect("wait")
    }
    /// SIGKILL (it gets no chance to clean up) and reap.
    pub fn kill(mut self) {
        if let Some(mut c) = self.0.take() {
            // SIGKILL to the launcher this test started.
            bess_run::process::sys::signal(c.id(), bess_run::process::sys::SIGKILL);
            let _ = c.wait();
        }
    }
}
impl Drop for Launcher {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            // SIGTERM to the launcher this test started.
            bess_run::process::sys::signal(c.id(), bess_run::process::sys::SIGTERM);
            let _ = c.wait();
        }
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
