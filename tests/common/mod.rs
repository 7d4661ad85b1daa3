//! Helpers shared by the integration-test targets (`mod common;` in tests/tests.rs and
//! tests/no_alloc.rs).
#![allow(dead_code)]

pub mod scene;

use std::path::PathBuf;

/// The shared data folder: `$FOREWARN_SHARED`, else `../shared` beside the project root.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os("FOREWARN_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("shared"),
    }
}

/// `../shared/data/<rel>`.
pub fn data(rel: &str) -> PathBuf {
    shared_dir().join("data").join(rel)
}

/// A fresh, empty scratch directory under the target dir, unique per test name.
pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// A `forewarn` child process of a test, its stderr in `<dir>/<name>.log`; stopped with SIGTERM
/// (then SIGKILL after 3 s) when dropped.
pub struct Proc {
    /// The process.
    pub child: std::process::Child,
    name: String,
    log: PathBuf,
}

impl Proc {
    /// Starts `forewarn <args>` with `FOREWARN_LOG=info`.
    pub fn spawn(name: &str, dir: &std::path::Path, args: &[&str]) -> Proc {
        Self::spawn_stdin(name, dir, args, std::process::Stdio::inherit())
    }

    /// As [`Proc::spawn`], with its stdin piped (`child.stdin`: commands such as robot-sim's
    /// `rearm`).
    pub fn spawn_piped(name: &str, dir: &std::path::Path, args: &[&str]) -> Proc {
        Self::spawn_stdin(name, dir, args, std::process::Stdio::piped())
    }

    /// Writes one line to its piped stdin.
    pub fn say(&mut self, line: &str) {
        use std::io::Write;
        let stdin = self.child.stdin.as_mut().expect("spawned with spawn_piped");
        writeln!(stdin, "{line}").and_then(|()| stdin.flush()).expect("write to stdin");
    }

    fn spawn_stdin(name: &str, dir: &std::path::Path, args: &[&str], stdin: std::process::Stdio) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let err = std::fs::File::create(&log).expect("log file");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_forewarn"))
            .args(args)
            .env("FOREWARN_LOG", "info")
            .stdin(stdin)
            .stdout(std::process::Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        Proc { child, name: name.to_string(), log }
    }

    /// Its process id.
    pub fn pid(&self) -> rustix::process::Pid {
        rustix::process::Pid::from_raw(self.child.id() as i32).expect("pid")
    }

    /// Sends SIGTERM.
    pub fn terminate(&mut self) {
        let _ = rustix::process::kill_process(self.pid(), rustix::process::Signal::TERM);
    }

    /// SIGKILL (no cleanup of any kind) and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Waits for the process to exit by itself; `None` on timeout.
    pub fn wait_exit(&mut self, timeout: std::time::Duration) -> Option<std::process::ExitStatus> {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        None
    }

    /// Its stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.terminate();
            if self.wait_exit(std::time::Duration::from_secs(3)).is_none() {
                eprintln!("{} did not stop on SIGTERM; killing", self.name);
                self.kill();
            }
        }
    }
}
