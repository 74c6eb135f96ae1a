//! A child process spoken to in JSON lines over its stdin and stdout, one reply line per
//! request line, each awaited for at most a given time. Shared by the process backend (a
//! driver that moves the arm) and the process controller (a policy that picks the actions),
//! so both fail the same way: a process that cannot start, stops reading, exits or stays
//! silent is named, never waited on for ever.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

/// Why a request got no reply line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipeError {
    /// The process does not read its stdin any more.
    #[error("not accepting `{op}` ({why}); exit status {status:?}")]
    Write {
        /// The request's name.
        op: String,
        /// The write error.
        why: String,
        /// The exit status, if it has exited.
        status: Option<String>,
    },
    /// Reading its stdout failed.
    #[error("output unreadable: {0}")]
    Read(String),
    /// No line within the time allowed.
    #[error("did not answer `{op}` within {timeout_s} s")]
    Timeout {
        /// The request's name.
        op: String,
        /// The wait (s).
        timeout_s: f64,
    },
    /// Its stdout closed before the reply.
    #[error("exited before answering `{op}` (status {status:?})")]
    Exited {
        /// The request's name.
        op: String,
        /// The exit status.
        status: Option<String>,
    },
}

/// A running child process with piped stdin and stdout (stderr goes to the harness's own).
pub struct LineProcess {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<std::io::Result<String>>,
}

fn status_text(s: Option<ExitStatus>) -> Option<String> {
    s.map(|s| s.to_string())
}

impl LineProcess {
    /// Starts `command` (program and arguments) in the harness's working folder. The program
    /// `harness` means this executable, so the harness's own reference drivers and servers
    /// need no path.
    pub fn spawn(command: &[String]) -> Result<Self, String> {
        Self::spawn_in(command, None)
    }

    /// [`Self::spawn`] in the folder `cwd` (when given).
    pub fn spawn_in(command: &[String], cwd: Option<&std::path::Path>) -> Result<Self, String> {
        let mut argv = command.iter();
        let prog = argv.next().map(String::as_str).unwrap_or_default();
        let prog = if prog == "harness" {
            std::env::current_exe().map_err(|e| format!("locating harness: {e}"))?
        } else {
            prog.into()
        };
        let mut cmd = Command::new(&prog);
        if let Some(d) = cwd {
            cmd.current_dir(d);
        }
        let mut child = cmd
            .args(argv)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start {command:?}: {e}"))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(format!("{command:?} started without pipes"));
        };
        // A reader thread, so that a silent process costs a bounded wait, not a hung run.
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let end = line.is_err();
                if tx.send(line).is_err() || end {
                    break;
                }
            }
        });
        Ok(Self {
            child,
            stdin,
            lines,
        })
    }

    /// Writes `line` (without its newline) as request `op` and waits up to `timeout` for the
    /// next line the process prints.
    pub fn call(&mut self, op: &str, line: &str, timeout: Duration) -> Result<String, PipeError> {
        let sent = self
            .stdin
            .write_all(line.as_bytes())
            .and_then(|()| self.stdin.write_all(b"\n"))
            .and_then(|()| self.stdin.flush());
        if let Err(e) = sent {
            return Err(PipeError::Write {
                op: op.into(),
                why: e.to_string(),
                status: status_text(self.child.try_wait().ok().flatten()),
            });
        }
        match self.lines.recv_timeout(timeout) {
            Ok(Ok(t)) => Ok(t),
            Ok(Err(e)) => Err(PipeError::Read(e.to_string())),
            Err(RecvTimeoutError::Timeout) => Err(PipeError::Timeout {
                op: op.into(),
                timeout_s: timeout.as_secs_f64(),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(PipeError::Exited {
                op: op.into(),
                status: status_text(self.child.wait().ok()),
            }),
        }
    }

    /// Closes its stdin, gives it half a second to exit on its own, then kills it.
    pub fn close(mut self) {
        drop(self.stdin);
        for _ in 0..50 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
