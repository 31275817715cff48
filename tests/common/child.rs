//! `chango serve` as a child process on a loopback port. The child is
//! killed (SIGKILL, by its pid) when the guard drops, pass or fail.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;

/// A child server.
pub struct Server {
    /// The process.
    pub child: Child,
    /// `http://127.0.0.1:port`.
    pub base: String,
    /// The child's stderr lines after the one [`Server::spawn_until`] waited for.
    pub logs: mpsc::Receiver<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Server {
    /// Start `chango serve` with only these variables (plus loopback
    /// listening and JSON logs) and wait for its "chango listening" line.
    pub fn spawn(env: &[(&str, String)]) -> Server {
        Server::spawn_until(env, "chango listening")
    }

    /// Start `chango serve` as [`Server::spawn`] does, waiting for the
    /// JSON log line whose message is `message` (it must carry `addr`).
    pub fn spawn_until(env: &[(&str, String)], message: &str) -> Server {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_chango"));
        cmd.arg("serve")
            .env_clear()
            .env("CHANGO_LISTEN", "127.0.0.1:0")
            .env("CHANGO_LOG_FORMAT", "json")
            .env("RUST_LOG", "info");
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("chango serve starts");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = mpsc::channel::<String>();
        // Drain stderr for the child's whole life so it never blocks on a full pipe.
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut seen = Vec::new();
        let addr = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    if let Ok(v) = serde_json::from_str::<Value>(&line) {
                        if v["message"] == message {
                            break v["addr"].as_str().expect("addr logged").to_string();
                        }
                    }
                    seen.push(line);
                }
                Err(_) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("no {message:?} line; stderr so far:\n{}", seen.join("\n"));
                }
            }
        };
        assert!(addr.starts_with("127.0.0.1:"), "{addr}");
        Server {
            child,
            base: format!("http://{addr}"),
            logs: rx,
        }
    }

    /// SIGTERM by pid, then wait (at most 60 s) for a clean exit.
    pub fn terminate(mut self) -> std::process::ExitStatus {
        let pid = self.child.id().to_string();
        let ok = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
        assert!(ok.success());
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(Instant::now() < deadline, "no exit after SIGTERM");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
