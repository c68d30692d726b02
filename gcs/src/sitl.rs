//! The built-in SITL vehicle: `fc-sitl run` of the flight controller crate
//! on a thread of this process, on a loopback UDP port the daemon links to
//! like any vehicle (the same MAVLink path as a real one). With a signing
//! key, the vehicle is given the station's key in process (not stored).

use clap::Parser;
use fc::sitl::run::{RunArgs, param_file_name, run_on};
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    run: RunArgs,
}

/// A running SITL vehicle; stopped when dropped.
#[derive(Debug)]
pub struct Sitl {
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Sitl {
    pub fn start(
        data_dir: &Path,
        airframe: &str,
        controller: Option<&str>,
        signing_key: Option<common::signing::SigningKey>,
    ) -> Result<Self, String> {
        let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| format!("SITL socket: {e}"))?;
        let addr = socket.local_addr().map_err(|e| e.to_string())?;
        let params = data_dir.join(param_file_name(airframe));
        let controller = controller.or((airframe == "quad-plus").then_some("pole-placement"));
        let (addr_s, params_s) = (addr.to_string(), params.to_string_lossy().into_owned());
        let mut argv = vec!["run", "--listen", &addr_s, "--airframe", airframe, "--param-file", &params_s];
        if let Some(c) = controller {
            argv.extend(["--controller", c]);
        }
        let mut args = Wrap::try_parse_from(argv).map_err(|e| e.to_string())?.run;
        args.signing_key = signing_key;
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("sitl".into())
            .spawn(move || {
                if let Err(e) = run_on(&args, socket, &s) {
                    eprintln!("gcs: SITL vehicle stopped: {e}");
                }
            })
            .map_err(|e| e.to_string())?;
        Ok(Self { addr, stop, thread: Some(thread) })
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
