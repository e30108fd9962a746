//! The one QEMU runner of the xtask: `cargo xtask qemu` (the closed loop, defmt decoded by
//! `defmt-print`) and `cargo xtask bench` (semihosting text, and the instruction trace of the
//! profile run) both start firmware through [`Qemu::run`].

use crate::setup::describe;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// One run of a firmware image on an emulated Cortex-M.
pub struct Qemu<'a> {
    /// QEMU machine: `mps2-an386` (Cortex-M4F) or `mps2-an500` (Cortex-M7).
    pub machine: &'a str,
    /// The ELF to boot.
    pub kernel: &'a Path,
    /// `-icount shift=N,align=off,sleep=off`: virtual time advances 2^N ns per instruction,
    /// so timers count instructions and the run is deterministic. `None`: no icount.
    pub icount_shift: Option<u32>,
    /// The program's semihosting command line (`-semihosting-config …,arg=…`).
    pub args: &'a [&'a str],
    /// More QEMU arguments (e.g. `-singlestep -d exec,nochain -D trace.log`).
    pub extra: &'a [&'a str],
    /// Decode the output with `defmt-print -e <kernel>` (the firmware logs with defmt).
    pub defmt: bool,
    /// Killed after this much wall time.
    pub wall_limit: Duration,
}

/// What a finished run printed.
pub struct Finished {
    /// Every line of the (decoded) output.
    pub lines: Vec<String>,
    /// Wall time of the run, s.
    pub wall_seconds: f64,
}

impl Qemu<'_> {
    /// The QEMU command line.
    fn command(&self) -> Command {
        let mut semihosting = String::from("enable=on,target=native");
        for a in self.args {
            semihosting.push_str(",arg=");
            semihosting.push_str(a);
        }
        let mut qemu = Command::new("qemu-system-arm");
        qemu.args(["-M", self.machine, "-nographic"]);
        // No monitor and no serial port unless `extra` connects them (the QEMU session).
        for device in ["-monitor", "-serial"] {
            if !self.extra.contains(&device) {
                qemu.args([device, "none"]);
            }
        }
        qemu.args(["-semihosting-config", &semihosting]);
        if let Some(shift) = self.icount_shift {
            qemu.args(["-icount", &format!("shift={shift},align=off,sleep=off")]);
        }
        qemu.args(self.extra).arg("-kernel").arg(self.kernel);
        qemu
    }

    /// Runs to the semihosting exit; `on_line` sees every output line as it comes. An error if
    /// QEMU cannot start, the program exits with a failure status, or the wall limit passes.
    pub fn run(&self, on_line: &mut dyn FnMut(&str)) -> Result<Finished, String> {
        let mut qemu = self.command();
        qemu.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if self.defmt {
            eprintln!("+ {} | defmt-print -e {}", describe(&qemu), self.kernel.display());
        } else {
            eprintln!("+ {}", describe(&qemu));
        }
        let started = Instant::now();
        let mut child = qemu
            .spawn()
            .map_err(|e| format!("cannot start qemu-system-arm: {e}"))?;
        let stdout = child.stdout.take().ok_or("no stdout from QEMU")?;
        let mut stderr = child.stderr.take().ok_or("no stderr from QEMU")?;
        let stderr_text = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stderr.read_to_string(&mut s);
            s
        });
        let mut decoder = None;
        let lines_from: Box<dyn Read + Send> = if self.defmt {
            let mut d = Command::new("defmt-print")
                .arg("-e")
                .arg(self.kernel)
                .stdin(stdout)
                .stdout(Stdio::piped())
                .spawn()
                .map_err(|e| format!("cannot start defmt-print: {e}"))?;
            let out = d.stdout.take().ok_or("no stdout from defmt-print")?;
            decoder = Some(d);
            Box::new(out)
        } else {
            Box::new(stdout)
        };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(lines_from).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut lines = Vec::new();
        loop {
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(line) => {
                    on_line(&line);
                    lines.push(line);
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) if started.elapsed() > self.wall_limit => {
                    let _ = child.kill();
                    let _ = child.wait();
                    if let Some(d) = decoder.as_mut() {
                        let _ = d.kill();
                        let _ = d.wait();
                    }
                    return Err(format!(
                        "QEMU {} still running after {} s: killed",
                        self.machine,
                        self.wall_limit.as_secs()
                    ));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
        let status = child.wait().map_err(|e| format!("waiting for QEMU: {e}"))?;
        if let Some(mut d) = decoder {
            let _ = d.wait();
        }
        let wall_seconds = started.elapsed().as_secs_f64();
        if !status.success() {
            let tail: Vec<&str> = lines.iter().rev().take(20).rev().map(String::as_str).collect();
            return Err(format!(
                "the firmware on {} exited with {status} (semihosting exit status); last output:\n{}\n{}",
                self.machine,
                tail.join("\n"),
                stderr_text.join().unwrap_or_default()
            ));
        }
        Ok(Finished { lines, wall_seconds })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_the_command_line() {
        let q = Qemu {
            machine: "mps2-an386",
            kernel: Path::new("/x/app.elf"),
            icount_shift: Some(10),
            args: &["app", "profile"],
            extra: &["-singlestep"],
            defmt: false,
            wall_limit: Duration::from_secs(1),
        };
        let line = describe(&q.command());
        assert!(line.contains("-M mps2-an386"), "{line}");
        assert!(
            line.contains("enable=on,target=native,arg=app,arg=profile"),
            "{line}"
        );
        assert!(line.contains("-icount shift=10,align=off,sleep=off"), "{line}");
        assert!(line.ends_with("-singlestep -kernel /x/app.elf"), "{line}");
    }
}
