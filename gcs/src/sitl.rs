//! The built-in SITL vehicle: the simulator's `fc-sitl run`, started as a
//! child process on a loopback UDP port that the daemon links to like any
//! vehicle (the same MAVLink path as a real one). gcs does not link the
//! simulator; it finds the program beside its own executable unless told
//! where it is. With a signing key, the vehicle gets the station's key on its
//! standard input: never on a command line, never stored.

use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long the vehicle has to bind its socket and say where.
const START_TIMEOUT: Duration = Duration::from_secs(20);
/// How long it has to stop on SIGTERM before it is killed.
const STOP_TIMEOUT: Duration = Duration::from_secs(3);

/// The simulator's program: `fc-sitl` beside this executable.
pub fn default_program() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    exe.parent().unwrap_or(Path::new(".")).join("fc-sitl")
}

/// A running SITL vehicle; stopped when dropped.
#[derive(Debug)]
pub struct Sitl {
    pub addr: SocketAddr,
    child: Child,
}

impl Sitl {
    pub fn start(
        program: &Path,
        data_dir: &Path,
        airframe: common::airframe::AirframeKind,
        controller: Option<&str>,
        signing_key: Option<common::signing::SigningKey>,
    ) -> Result<Self, String> {
        let params = data_dir.join(airframe.sitl_param_file());
        let mut cmd = Command::new(program);
        cmd.args(["run", "--listen", "127.0.0.1:0", "--print-address", "--airframe", airframe.name(), "--param-file"])
            .arg(&params);
        let controller =
            controller.or((airframe == common::airframe::AirframeKind::QuadPlus).then_some("pole-placement"));
        if let Some(c) = controller {
            cmd.args(["--controller", c]);
        }
        if signing_key.is_some() {
            cmd.arg("--signing-key-stdin");
        }
        cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::inherit());
        // SAFETY: prctl is async-signal-safe; the closure allocates nothing.
        // The vehicle gets SIGTERM when the station dies, even by SIGKILL.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let mut child = cmd.spawn().map_err(|e| {
            format!(
                "cannot start the SITL vehicle {}: {e} (build it with `cargo build -p sim`, or name it with --sitl-program)",
                program.display()
            )
        })?;
        let mut stdin = child.stdin.take().expect("piped");
        let key_sent = match signing_key {
            Some(key) => {
                let hex: String = key.0.iter().map(|b| format!("{b:02x}")).collect();
                writeln!(stdin, "{hex}")
            }
            None => Ok(()),
        };
        drop(stdin);
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = std::sync::mpsc::channel();
        // The first line is the address; the rest is passed on, so the
        // vehicle never blocks on a full pipe.
        std::thread::Builder::new()
            .name("sitl-stdout".into())
            .spawn(move || {
                let mut lines = BufReader::new(stdout).lines();
                let _ = tx.send(lines.next());
                for line in lines.map_while(Result::ok) {
                    println!("{line}");
                }
            })
            .map_err(|e| e.to_string())?;
        let mut sitl = Self { addr: SocketAddr::from(([127, 0, 0, 1], 0)), child };
        key_sent.map_err(|e| format!("SITL vehicle: cannot give it the signing key: {e}"))?;
        let line = match rx.recv_timeout(START_TIMEOUT) {
            Ok(Some(Ok(line))) => line,
            Ok(_) => return Err(format!("SITL vehicle {} stopped before it listened", program.display())),
            Err(_) => return Err(format!("SITL vehicle: no address within {} s", START_TIMEOUT.as_secs())),
        };
        sitl.addr = line
            .strip_prefix("udp ")
            .and_then(|a| a.trim().parse().ok())
            .ok_or_else(|| format!("SITL vehicle: unexpected first line {line:?} (want `udp HOST:PORT`)"))?;
        Ok(sitl)
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        // SIGTERM first (it stores parameters as they change, so nothing is
        // lost); SIGKILL if it has not gone within STOP_TIMEOUT.
        let pid = self.child.id() as libc::pid_t;
        // SAFETY: kill with a pid this process spawned and has not reaped.
        unsafe {
            libc::kill(pid, libc::SIGTERM);
        }
        let t0 = Instant::now();
        while t0.elapsed() < STOP_TIMEOUT {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
