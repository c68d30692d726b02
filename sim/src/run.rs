//! `fc-sitl run`: the SITL vehicle on a real MAVLink link.
//!
//! UDP on 127.0.0.1:14560 by default: a client is learned from the first
//! datagram of its that holds a valid MAVLink frame, and streamed to while it
//! keeps talking (each in the MAVLink version it speaks, MAVLink 2 once it
//! has spoken it), at most [`MAX_CLIENTS`] at once (the longest silent goes
//! first). Every client and the serial link has its own frame decoder.
//! `--udpout` adds fixed destinations, `--mavlink serial:PATH:BAUD` a serial
//! device. The plant runs in lockstep with the
//! vehicle, paced to real time (or a speed factor, or as fast as possible);
//! `time_boot_ms` is simulated time. With `--hil` there is no internal plant:
//! the vehicle steps on each HIL_SENSOR and answers HIL_ACTUATOR_CONTROLS.

use crate::board::{Board, Sim, TiltSim};
use common::airframe::{Airframe, AirframeKind};
use common::frame::Euler;
use common::param::{self, ParamSet};
use common::plant::{DisturbanceSpec, GustSpec, ImuSpec, PackSpec, PlantConfig};
use fc::core::StepInput;
use fc::firmware::{self, Cycle, Links, ParamOrigin};
use fc::link::framer::{Decoder, MAX_FRAME_LEN};
use fc::link::outbound::{Encoder, Outbound, severity};
use fc::mixer::Outputs;
use fc::vehicle::{Channel, IMAGE_LEN, Vehicle, VehicleConfig};
use std::io::{Read, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The simulated vehicle and its world (`fc-sitl run` and `hil-plant`).
#[derive(Clone, Debug, clap::Args)]
pub struct PlantArgs {
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Initial roll,pitch,yaw in degrees (meaningful with --altitude > 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub initial_attitude_deg: Option<Vec<f64>>,
    /// Start this high above the ground (0: on the ground).
    #[arg(long, default_value_t = 0.0)]
    pub altitude_m: f64,
    /// Constant disturbance torque x,y,z in N m (FRD).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub disturbance_torque: Option<Vec<f64>>,
    /// Gusts: torque sigma [N m], force sigma [N], correlation time [s].
    #[arg(long, value_delimiter = ',')]
    pub gusts: Option<Vec<f64>>,
    /// Ideal sensors (no noise or bias).
    #[arg(long)]
    pub no_noise: bool,
    /// The airframe the plant flies (a TOML file or a built-in name), when
    /// it is not the one the vehicle is built for (`--airframe`): model
    /// error for identification to find.
    #[arg(long)]
    pub plant_airframe: Option<String>,
    /// The 4S pack's charge at the start (0..1).
    #[arg(long, default_value_t = 1.0)]
    pub battery_charge: f64,
    /// The pack's capacity [mAh] (small for a test that runs it down).
    #[arg(long, default_value_t = 3000.0)]
    pub battery_capacity_mah: f64,
}

impl PlantArgs {
    pub fn airframe(&self) -> Result<Airframe, String> {
        Airframe::load(&self.airframe).map_err(|e| e.to_string())
    }

    /// What the plant flies: `--plant-airframe`, else `--airframe`.
    pub fn truth(&self) -> Result<Airframe, String> {
        match &self.plant_airframe {
            Some(name) => Airframe::load(name).map_err(|e| format!("--plant-airframe {name}: {e}")),
            None => self.airframe(),
        }
    }

    /// The plant's initial state and world, checked.
    pub fn config(&self) -> Result<PlantConfig, String> {
        let init = triple(&self.initial_attitude_deg, "--initial-attitude-deg")?.map(f64::to_radians);
        let gust = match &self.gusts {
            None => None,
            Some(g) => {
                let [t, f, tau] = triple(&Some(g.clone()), "--gusts")?;
                if tau <= 0.0 || t < 0.0 || f < 0.0 {
                    return Err("--gusts: sigmas >= 0 and correlation time > 0".into());
                }
                Some(GustSpec { torque_sigma_n_m: t, force_sigma_n: f, correlation_time_s: tau })
            }
        };
        Ok(PlantConfig {
            attitude: Euler { roll_rad: init[0], pitch_rad: init[1], yaw_rad: init[2] },
            position_ned_m: [0.0, 0.0, -self.altitude_m.max(0.0)],
            rate_frd_rad_s: [0.0; 3],
            rotors_at_hover: false,
            disturbance: DisturbanceSpec {
                torque_frd_n_m: triple(&self.disturbance_torque, "--disturbance-torque")?,
                gust,
                ..DisturbanceSpec::default()
            },
            imu: ImuSpec { noisy: !self.no_noise, ..ImuSpec::default() },
            seed: self.seed,
            battery: {
                if !(0.0..=1.0).contains(&self.battery_charge) || !(self.battery_capacity_mah > 0.0) {
                    return Err("--battery-charge within 0..1, --battery-capacity-mah above 0".into());
                }
                PackSpec { charge: self.battery_charge, capacity_mah: self.battery_capacity_mah, ..PackSpec::default() }
            },
        })
    }
}

/// Options of `fc-sitl run`.
#[derive(Clone, Debug, clap::Args)]
pub struct RunArgs {
    /// UDP address to listen on.
    #[arg(long, default_value = "127.0.0.1:14560")]
    pub listen: SocketAddr,
    /// pole-placement, lqr, tvlqr or pid (sets CTRL_TYPE at start).
    #[arg(long)]
    pub controller: Option<String>,
    #[command(flatten)]
    pub plant: PlantArgs,
    /// Simulated seconds per wall second; 0 runs as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Also stream to this UDP address (repeatable).
    #[arg(long, value_name = "HOST:PORT")]
    pub udpout: Vec<SocketAddr>,
    /// More links: serial:/dev/ttyX:BAUD (one) or udpout:HOST:PORT (repeatable).
    #[arg(long)]
    pub mavlink: Vec<String>,
    /// Parameter storage file.
    #[arg(long)]
    pub param_file: Option<PathBuf>,
    /// Hardware in the loop: no internal plant.
    #[arg(long)]
    pub hil: bool,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Forget UDP clients silent for this long [s].
    #[arg(long, default_value_t = 10.0)]
    pub client_timeout_s: f64,
    #[arg(long, default_value_t = 1)]
    pub system_id: u8,
    /// quad-tilt: the gain table, as `fc-sitl design --airframe quad-tilt
    /// --controller scheduled-lqr --yaw --json` prints it (default: the one
    /// shipped, that design with the Bryson weights for the airframe of model.md).
    #[arg(long, value_name = "FILE")]
    pub gain_table: Option<PathBuf>,
    /// Read a signing key from standard input (as a key file holds it):
    /// used instead of a stored one, and never stored. How gcs gives its
    /// built-in vehicle the station's key without a command line showing it.
    #[arg(long)]
    pub signing_key_stdin: bool,
    /// Print `udp HOST:PORT`, the bound address, as the first line on
    /// standard output (with `--listen 127.0.0.1:0`, for the program that
    /// starts the vehicle).
    #[arg(long)]
    pub print_address: bool,
}

/// The link ids of signed frames: the serial link's and the UDP clients'.
pub const SERIAL_LINK_ID: u8 = 0;
pub const UDP_LINK_ID: u8 = 1;

/// Datagrams read per control sample at most (about 6 MB/s of 1 KiB
/// datagrams at 100 Hz, well above any MAVLink link's rate).
const RX_BUDGET_PER_SAMPLE: usize = 64;

/// Bytes queued for the serial device at most (about 0.35 s at 115200 baud).
const SERIAL_TX_MAX: usize = 4096;

/// Learned UDP clients kept at once (fixed `--udpout` destinations besides).
pub const MAX_CLIENTS: usize = 16;
/// Datagrams longer than this are counted (and still decoded whole: the
/// receive buffer takes the largest UDP datagram, so none is truncated).
pub const OVERSIZE_DATAGRAM: usize = 2048;

struct Client {
    addr: SocketAddr,
    encoder: Encoder,
    decoder: Box<Decoder>,
    last_seen: Instant,
    permanent: bool,
}

impl Client {
    fn new(addr: SocketAddr, now: Instant, permanent: bool) -> Self {
        let encoder = Encoder::default().with_link_id(UDP_LINK_ID);
        Client { addr, encoder, decoder: Box::default(), last_seen: now, permanent }
    }
}

/// What the UDP side of `run` has seen.
#[derive(Clone, Copy, Debug, Default)]
struct UdpStats {
    /// Datagrams from unknown addresses with no valid frame: not learned.
    ignored: u64,
    oversize: u64,
    /// Learned clients dropped to make room for a new one.
    evicted: u64,
}

/// A datagram from `addr`: decoded with that client's decoder, or, from an
/// address not known yet, with a fresh one, learning the client only if
/// the datagram held a valid frame.
fn receive_datagram(
    vehicle: &mut Vehicle,
    clients: &mut Vec<Client>,
    stats: &mut UdpStats,
    now_us: u64,
    addr: SocketAddr,
    data: &[u8],
) {
    if data.len() > OVERSIZE_DATAGRAM {
        stats.oversize += 1;
    }
    let wall = Instant::now();
    if let Some(c) = clients.iter_mut().find(|c| c.addr == addr) {
        let info = vehicle.receive_on(&mut c.decoder, now_us, data);
        if info.frames > 0 {
            c.last_seen = wall;
        }
        if let Some(v) = info.version {
            c.encoder.peer_spoke(v);
        }
        return;
    }
    let mut c = Client::new(addr, wall, false);
    let info = vehicle.receive_on(&mut c.decoder, now_us, data);
    let Some(v) = info.version else {
        stats.ignored += 1;
        return;
    };
    c.encoder.peer_spoke(v);
    if clients.iter().filter(|c| !c.permanent).count() >= MAX_CLIENTS
        && let Some(oldest) =
            (0..clients.len()).filter(|&i| !clients[i].permanent).min_by_key(|&i| clients[i].last_seen)
    {
        clients.remove(oldest);
        stats.evicted += 1;
    }
    clients.push(c);
}

enum Mode {
    /// A simulated plant: the "+" quad's or the tilt quad's.
    Sim(Box<dyn Board>),
    Hil(Box<Vehicle>),
}

impl Mode {
    fn vehicle(&mut self) -> &mut Vehicle {
        match self {
            Mode::Sim(s) => s.vehicle(),
            Mode::Hil(v) => v,
        }
    }

    fn sample_time_s(&self) -> f64 {
        match self {
            Mode::Sim(s) => s.sample_time_s(),
            Mode::Hil(_) => Airframe::quad_plus().sample_time_s,
        }
    }

    /// This sample's sensors: from the plant, or in HIL from the last
    /// HIL_SENSOR (none yet: no sample).
    fn sense(&mut self) -> Option<StepInput> {
        match self {
            Mode::Sim(s) => Some(s.sense()),
            Mode::Hil(v) => v.take_hil_sensor().map(|(t, imu)| StepInput {
                time_us: t,
                imu: Ok(imu),
                rc: None,
                battery_pin_v: None,
            }),
        }
    }

    /// The outputs to the plant (in HIL the vehicle sends them itself);
    /// returns the simulated time after the sample.
    fn actuate(&mut self, input: &StepInput, out: &Outputs) -> u64 {
        match self {
            Mode::Sim(s) => {
                s.actuate(out);
                s.time_us()
            }
            Mode::Hil(_) => input.time_us,
        }
    }
}

/// The thrust-vectoring quad's gain table: from `--gain-table`, or designed.
fn tilt_gain_table(args: &RunArgs) -> Result<Vec<fc::control::scheduled::GainSet>, String> {
    use super::fly_tilt::{SHIPPED_GAIN_TABLE_BRYSON, gain_table_from_json};
    match &args.gain_table {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("--gain-table {}: {e}", path.display()))?;
            gain_table_from_json(&text).map_err(|e| format!("--gain-table {}: {e}", path.display()))
        }
        None => gain_table_from_json(SHIPPED_GAIN_TABLE_BRYSON).map_err(|e| format!("the shipped gain table: {e}")),
    }
}

pub(crate) fn triple(v: &Option<Vec<f64>>, what: &str) -> Result<[f64; 3], String> {
    match v {
        None => Ok([0.0; 3]),
        Some(v) => {
            let a: [f64; 3] =
                v.as_slice().try_into().map_err(|_| format!("{what} takes three comma-separated numbers"))?;
            if a.iter().all(|x| x.is_finite()) { Ok(a) } else { Err(format!("{what} must be finite")) }
        }
    }
}

/// Parameter storage in a file, replaced atomically (write, then rename).
#[derive(Debug)]
pub struct FileStorage {
    pub path: PathBuf,
}

impl fc::hal::ParamStorage for FileStorage {
    type Error = std::io::Error;
    fn load(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        match std::fs::File::open(&self.path) {
            Ok(mut f) => f.read(buf),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
            Err(e) => Err(e),
        }
    }
    fn store(&mut self, image: &[u8]) -> Result<(), Self::Error> {
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        common::files::write_atomic(&self.path, image)
    }
}

/// The parameter file's name for an airframe: one each, as their
/// controllers differ (`sitl-params.bin` is quad-plus's).
pub fn param_file_name(airframe: &str) -> String {
    match airframe.parse::<AirframeKind>() {
        Ok(kind) => kind.sitl_param_file().into(),
        Err(_) => format!("sitl-params-{airframe}.bin"),
    }
}

/// The key `--signing-key-stdin` reads: at most 4 KiB, as a key file.
fn signing_key_from_stdin(args: &RunArgs) -> Result<Option<common::signing::SigningKey>, String> {
    use std::io::Read;
    if !args.signing_key_stdin {
        return Ok(None);
    }
    let mut bytes = Vec::new();
    std::io::stdin().take(4096).read_to_end(&mut bytes).map_err(|e| format!("signing key on stdin: {e}"))?;
    common::signing::parse_key(&bytes).map(Some).map_err(|e| format!("signing key on stdin: {e}"))
}

fn default_param_file(airframe: &str) -> PathBuf {
    let base = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(std::env::var_os("HOME").unwrap_or_else(|| ".".into())).join(".local/state"));
    base.join("vetor").join(param_file_name(airframe))
}

/// Load stored parameters; a missing file gives defaults, a corrupt one a
/// warning. The image read comes back too (the signing key follows the
/// parameters in it: [`Vehicle::restore_signing`]).
pub fn load_params(storage: &mut FileStorage) -> (ParamSet, ParamOrigin, Vec<u8>) {
    use fc::hal::ParamStorage;
    let mut buf = vec![0u8; IMAGE_LEN + 4096];
    match storage.load(&mut buf) {
        Ok(n) => buf.truncate(n),
        Err(e) => {
            buf.clear();
            eprintln!("fc-sitl: cannot read {}: {e}; using defaults", storage.path.display());
        }
    }
    // As the firmware boots: a bad image gives the defaults.
    let (ps, origin) = firmware::boot_params(&buf);
    if origin == ParamOrigin::DefaultsAfterBadImage {
        eprintln!("fc-sitl: {} is not a valid parameter file; using defaults", storage.path.display());
    }
    (ps, origin, buf)
}

/// The host's clock as a signing timestamp.
fn wall_timestamp() -> u64 {
    let us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    common::signing::timestamp_from_unix_us(us)
}

fn serial_encoder() -> Encoder {
    Encoder::default().with_link_id(SERIAL_LINK_ID)
}

fn open_serial(spec: &str) -> Result<Box<dyn serialport::SerialPort>, String> {
    let rest = spec
        .strip_prefix("serial:")
        .ok_or_else(|| format!("--mavlink '{spec}' must be serial:PATH:BAUD or udpout:HOST:PORT"))?;
    let (path, baud) = rest.rsplit_once(':').ok_or_else(|| format!("--mavlink '{spec}' must be serial:PATH:BAUD"))?;
    let baud: u32 = baud.parse().map_err(|_| format!("--mavlink: baud '{baud}' is not a number"))?;
    serialport::new(path, baud).timeout(Duration::ZERO).open().map_err(|e| format!("cannot open {path}: {e}"))
}

pub fn run(args: &RunArgs) -> Result<String, String> {
    let socket = UdpSocket::bind(args.listen).map_err(|e| format!("cannot listen on {}: {e}", args.listen))?;
    if args.print_address {
        use std::io::Write;
        let addr = socket.local_addr().map_err(|e| e.to_string())?;
        let mut out = std::io::stdout();
        writeln!(out, "udp {addr}").and_then(|_| out.flush()).map_err(|e| format!("standard output: {e}"))?;
    }
    run_on(args, socket)
}

/// Run on a bound socket until `--duration-s` passes (or the process is stopped).
fn run_on(args: &RunArgs, socket: UdpSocket) -> Result<String, String> {
    let tilt = args.plant.airframe.parse() == Ok(AirframeKind::QuadTilt);
    if tilt && args.hil {
        return Err("--hil flies quad-plus (the firmware's airframe)".into());
    }
    if tilt && args.plant.plant_airframe.is_some() {
        return Err("--plant-airframe flies a \"+\" quad's airframe file".into());
    }
    if !tilt && args.gain_table.is_some() {
        return Err("--gain-table is quad-tilt's".into());
    }
    if !(args.speed >= 0.0 && args.speed.is_finite()) {
        return Err("--speed must be >= 0 (0: as fast as possible)".into());
    }
    let mut storage =
        FileStorage { path: args.param_file.clone().unwrap_or_else(|| default_param_file(&args.plant.airframe)) };
    let (mut params, origin, stored_image) = load_params(&mut storage);
    // A vehicle that starts from defaults is designed on its airframe's model.
    if origin != ParamOrigin::Stored && !tilt {
        params.set_model(&args.plant.airframe()?).map_err(|e| format!("the airframe's model: {e}"))?;
    }
    // quad-tilt has one controller: a stored CTRL_TYPE of the "+" quad's gives way to it.
    let controller = match &args.controller {
        Some(c) => Some(super::fly::controller_index(c)?),
        None if tilt => Some(param::controller::SCHEDULED),
        // The "+" quad from a file the tilt quad wrote: the default law.
        None if params.i32(param::CTRL_TYPE) == param::controller::SCHEDULED => {
            eprintln!("fc-sitl: stored CTRL_TYPE 4 is the thrust-vectoring quad's; flying pole placement");
            Some(param::controller::POLE_PLACEMENT)
        }
        None => None,
    };
    if let Some(idx) = controller {
        params.set(param::CTRL_TYPE, idx as f32).map_err(|e| e.to_string())?;
    }
    let cfg = VehicleConfig { system_id: args.system_id, hil: args.hil, ..VehicleConfig::default() };
    let mut mode = if tilt {
        let af = common::plant::tiltrotor::TiltAirframe::quad_tilt();
        Mode::Sim(Box::new(TiltSim::new(af, &tilt_gain_table(args)?, &args.plant.config()?, params, cfg)?))
    } else if args.hil {
        let af = args.plant.airframe()?;
        Mode::Hil(Box::new(Vehicle::new(&af, params, cfg).map_err(|e| format!("parameters: {e}"))?))
    } else {
        let design = args.plant.airframe()?;
        Mode::Sim(Box::new(Sim::with_plant(&design, args.plant.truth()?, args.plant.config()?, params, cfg)?))
    };
    if origin == ParamOrigin::DefaultsAfterBadImage {
        mode.vehicle().notify(Outbound::status_text(severity::WARNING, "Stored parameters invalid; using defaults"));
    }
    match signing_key_from_stdin(args)? {
        Some(key) => mode.vehicle().use_signing_key(key, wall_timestamp()),
        None => {
            if mode.vehicle().restore_signing(&stored_image) {
                eprintln!("fc-sitl: signing key loaded from {}", storage.path.display());
            }
        }
    }
    socket.set_nonblocking(true).map_err(|e| e.to_string())?;
    let mut serial_spec: Option<String> = None;
    let mut serial_retry: Option<Instant> = None;
    let mut udpout = args.udpout.clone();
    let mut serial = None;
    for link in &args.mavlink {
        if let Some(a) = link.strip_prefix("udpout:") {
            udpout.push(a.parse().map_err(|_| format!("--mavlink {link}: expected udpout:HOST:PORT"))?);
        } else if serial.is_some() {
            return Err("only one serial link".into());
        } else {
            serial = Some((open_serial(link)?, serial_encoder()));
            serial_spec = Some(link.clone());
        }
    }
    let now = Instant::now();
    let mut links = SitlLinks {
        socket: &socket,
        clients: udpout.iter().map(|a| Client::new(*a, now, true)).collect(),
        serial,
        serial_tx: Vec::with_capacity(SERIAL_TX_MAX),
        serial_tx_dropped: 0,
    };
    let mut udp_stats = UdpStats::default();
    let mut serial_decoder = Box::<Decoder>::default();
    eprintln!(
        "fc-sitl: vehicle {} on udp {}{}, airframe {}, parameters in {}{}",
        args.system_id,
        socket.local_addr().map_err(|e| e.to_string())?,
        args.mavlink.iter().map(|s| format!(" and {s}")).collect::<String>(),
        args.plant.airframe,
        storage.path.display(),
        if args.hil { ", HIL (waiting for HIL_SENSOR)" } else { "" },
    );
    let client_timeout = Duration::from_secs_f64(args.client_timeout_s.max(0.1));
    let sample_s = mode.sample_time_s();
    // The firmware's loop: sample, loop reports, storage while disarmed.
    let mut cycle = Cycle::new(sample_s);
    let mut missed_ticks = 0u32;
    let start = Instant::now();
    let mut sim_time_us: u64 = 0;
    let mut buf = vec![0u8; 65_536];
    loop {
        // Bytes in: the datagrams waiting, up to a budget per sample so that
        // a flood cannot stall the control loop (the rest wait in the
        // socket's buffer, which drops what overflows), and the serial port.
        let mut budget = RX_BUDGET_PER_SAMPLE;
        while budget > 0 {
            budget -= 1;
            match socket.recv_from(&mut buf) {
                Ok((n, addr)) => {
                    receive_datagram(mode.vehicle(), &mut links.clients, &mut udp_stats, sim_time_us, addr, &buf[..n]);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP port unreachable from a client that left: ignore.
                Err(_) => break,
            }
        }
        if let Some((port, enc)) = &mut links.serial {
            match port.read(&mut buf) {
                Ok(n) if n > 0 => {
                    // The serial link is the direct one, where a signing key may be set.
                    let info =
                        mode.vehicle().receive_on_channel(&mut serial_decoder, Channel::Direct, sim_time_us, &buf[..n]);
                    if let Some(v) = info.version {
                        enc.peer_spoke(v);
                    }
                }
                Ok(_) => {}
                Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => {}
                Err(e) => {
                    // The device went away (a cable, a pty): keep flying, reopen it when it is back.
                    eprintln!("fc-sitl: serial link lost ({e}); reopening");
                    links.serial = None;
                    serial_retry = Some(Instant::now());
                }
            }
        } else if let (Some(spec), Some(t)) = (&serial_spec, serial_retry)
            && t.elapsed() > Duration::from_millis(500)
        {
            match open_serial(spec) {
                Ok(p) => {
                    eprintln!("fc-sitl: serial link {spec} reopened");
                    links.serial = Some((p, serial_encoder()));
                    *serial_decoder = Decoder::default();
                    serial_retry = None;
                }
                Err(_) => serial_retry = Some(Instant::now()),
            }
        }
        let Some(input) = mode.sense() else {
            // HIL: no sensor frame yet.
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        // Signing timestamps follow the host's clock.
        mode.vehicle().signing_clock(wall_timestamp());
        let wall = Instant::now();
        links.clients.retain(|c| c.permanent || wall.duration_since(c.last_seen) < client_timeout);
        // One control sample, its frames out to every link.
        let t0 = Instant::now();
        let out = cycle.sample(mode.vehicle(), &mut links, &input);
        sim_time_us = mode.actuate(&input, &out);
        let cycle_ns = t0.elapsed().as_nanos().min(u32::MAX as u128) as u32;
        cycle.end_cycle(mode.vehicle(), &mut links, cycle_ns, std::mem::take(&mut missed_ticks));
        links.flush_serial();
        if let Err(e) = firmware::store_params(mode.vehicle(), &mut links, &mut storage) {
            eprintln!("fc-sitl: cannot store parameters in {}: {e}", storage.path.display());
        }
        if let Some(d) = args.duration_s
            && sim_time_us as f64 * 1e-6 >= d
        {
            break;
        }
        if args.speed > 0.0 && !args.hil {
            let due = start + Duration::from_secs_f64(sim_time_us as f64 * 1e-6 / args.speed);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            } else {
                // Behind the clock by whole samples: ticks missed, as a board counts them.
                missed_ticks = ((now - due).as_secs_f64() * args.speed / sample_s) as u32;
            }
        }
    }
    let v = mode.vehicle();
    let rx = v.rx_stats();
    Ok(format!(
        "fc-sitl: stopped at {:.2} s: {} frames in, {} checksum errors, {} unknown, {} bad headers; \
         udp: {} datagrams ignored (no valid frame from an unknown address), {} oversize, {} clients evicted; \
         serial: {} frames dropped (device too slow)\n",
        sim_time_us as f64 * 1e-6,
        rx.frames,
        rx.crc_errors,
        rx.unknown_messages,
        rx.bad_headers,
        udp_stats.ignored,
        udp_stats.oversize,
        udp_stats.evicted,
        links.serial_tx_dropped,
    ))
}

/// The SITL vehicle's links: the UDP clients (each with its own encoder)
/// and the serial device, whose frames queue whole for a slow device.
struct SitlLinks<'a> {
    socket: &'a UdpSocket,
    clients: Vec<Client>,
    serial: Option<(Box<dyn serialport::SerialPort>, Encoder)>,
    serial_tx: Vec<u8>,
    serial_tx_dropped: u64,
}

impl Links for SitlLinks<'_> {
    fn send(&mut self, vehicle: &mut Vehicle, msg: &Outbound) {
        let mut frame = [0u8; MAX_FRAME_LEN];
        for c in self.clients.iter_mut() {
            if let Some(n) = vehicle.encode(msg, &mut c.encoder, &mut frame) {
                let _ = self.socket.send_to(&frame[..n], c.addr);
            }
        }
        if let Some((_, enc)) = &mut self.serial
            && let Some(n) = vehicle.encode(msg, enc, &mut frame)
        {
            // Whole frames only: a slow device drops frames (counted),
            // never sends half of one.
            if self.serial_tx.len() + n <= SERIAL_TX_MAX {
                self.serial_tx.extend_from_slice(&frame[..n]);
            } else {
                self.serial_tx_dropped += 1;
            }
        }
    }
}

impl SitlLinks<'_> {
    /// What the serial device takes now; the rest of a frame goes first next time.
    fn flush_serial(&mut self) {
        if let Some((port, _)) = &mut self.serial {
            match port.write(&self.serial_tx) {
                Ok(n) => drop(self.serial_tx.drain(..n)),
                Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => {}
                Err(_) => {}
            }
        } else {
            self.serial_tx.clear();
        }
    }
}
