//! `Vehicle`: the flight core, its parameters and its MAVLink endpoint.
//!
//! Boards drive it in three calls: [`Vehicle::receive`] with the bytes that
//! arrived, [`Vehicle::step`] once per sample with the sensors, and
//! [`Vehicle::pop`] + [`Vehicle::encode`] to send what it queued. It owns no
//! I/O, allocates nothing, and is the same on the Due, in QEMU and in SITL.
//! Each inbound message goes to its service in [`crate::link`] (parameters,
//! commands, FTP, ping, signing); this type holds their state and the core.

use crate::core::{CoreEvent, FlightCore, OffboardSetpoint, StepInput};
use crate::hal::{ImuReading, RcFrame};
use crate::link::commands::{self, Sender};
use crate::link::dedupe::RecentCommands;
use crate::link::dialect;
use crate::link::framer::{Decoder, Frame, MAX_FRAME_LEN, RxStats};
use crate::link::ftp::Ftp;
use crate::link::inbound::{Inbound, Target, decode};
use crate::link::outbound::{Context, Encoder, LoopStats, Outbound, severity};
use crate::link::outbox::{OUTBOX_LEN, Outbox};
use crate::link::params::ParamService;
use crate::link::ping;
use crate::link::signing::{LinkSigning, Setup};
use crate::link::telemetry::Streams;
use crate::mixer::Outputs;
use common::airframe::Airframe;
use common::frame::Quat;
use common::param::{CTRL_TYPE, ParamError, ParamId, ParamSet, controller, locked_while_armed};
use common::signing::{self, SigningKey};
use mavlink::MavlinkVersion;

pub use crate::link::dialect::cmd;
pub use crate::link::signing::{Channel, SIGNING_STREAMS, SigningStats};

/// The largest stored image: the parameters, then the signing key and timestamp.
pub const IMAGE_LEN: usize = ParamSet::encoded_len() + signing::STORED_LEN;

/// How the vehicle presents itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleConfig {
    pub system_id: u8,
    pub component_id: u8,
    /// PARAM_VALUEs streamed per sample after PARAM_REQUEST_LIST (link budget).
    pub params_per_step: usize,
    /// Hardware in the loop: sensors come as HIL_SENSOR, outputs go as HIL_ACTUATOR_CONTROLS.
    pub hil: bool,
    /// An FTP burst's pace: one packet (263 bytes on the wire) per this
    /// long, within what the link carries beside telemetry.
    pub ftp_burst_interval_us: u64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self { system_id: 1, component_id: 1, params_per_step: 10, hil: false, ftp_burst_interval_us: 10_000 }
    }
}

/// What one `receive` call saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxInfo {
    pub frames: usize,
    /// MAVLink 2 if any frame was, else MAVLink 1 if any (a client is
    /// answered in its version: [`crate::link::outbound::Encoder::peer_spoke`]).
    pub version: Option<MavlinkVersion>,
}

/// The next frame of `input` through `decoder`, decoded; a frame signing
/// refuses is decoded as ignored (it still counts as the peer's, so that
/// its client keeps hearing the vehicle), and so is a network duplicate.
fn next_message(
    decoder: &mut Decoder,
    signing: &mut LinkSigning,
    recent: &mut RecentCommands,
    now_us: u64,
    channel: Channel,
    input: &mut &[u8],
    info: &mut RxInfo,
) -> Option<(u8, u8, Inbound)> {
    let (sys, comp, msg, version) = decoder.pull(input, |f: Frame<'_>| {
        // The frame's checksum, just after its payload (before any signature).
        let crc_at = if f.version == MavlinkVersion::V2 { 10 } else { 6 } + f.payload.len();
        let checksum = u16::from_le_bytes([f.raw[crc_at], f.raw[crc_at + 1]]);
        let msg = if !signing.admit(channel, &f)
            || recent.repeat(f.system_id, f.component_id, f.message_id, f.sequence, checksum, now_us)
        {
            Inbound::Ignored(f.message_id)
        } else {
            decode(&f)
        };
        (f.system_id, f.component_id, msg, f.version)
    })?;
    info.frames += 1;
    if info.version != Some(MavlinkVersion::V2) {
        info.version = Some(version);
    }
    Some((sys, comp, msg))
}

/// The vehicle.
#[derive(Clone, Debug)]
pub struct Vehicle {
    cfg: VehicleConfig,
    core: FlightCore,
    params: ParamSet,
    decoder: Decoder,
    /// What the decoders of other links have seen ([`Vehicle::receive_on`]).
    links_rx: RxStats,
    outbox: Outbox,
    streams: Streams,
    param_service: ParamService,
    store_pending: bool,
    hil_sensor: Option<(u64, ImuReading)>,
    now_us: u64,
    loop_stats: LoopStats,
    /// The scheduled LQR's active set last reported, and when.
    scheduled_report: (Option<u8>, u64),
    signing: LinkSigning,
    /// Commands and parameter writes seen lately (network duplicates dropped).
    recent: RecentCommands,
    ftp: Ftp,
    /// The controller switch's position last acted on.
    controller_switch: Option<u8>,
}

/// Check `value` for `id` against the parameter set and the armed state,
/// design its controller, and keep it: on error nothing changes.
fn apply_param(core: &mut FlightCore, params: &mut ParamSet, id: ParamId, value: f32) -> Result<(), ParamError> {
    let mut candidate = params.clone();
    candidate.set(id, value)?;
    if core.armed() && locked_while_armed(id) && candidate.get(id) != params.get(id) {
        return Err(ParamError::Locked("changes only while disarmed"));
    }
    core.retune(&candidate)?;
    *params = candidate;
    Ok(())
}

impl Vehicle {
    pub fn new(af: &Airframe, params: ParamSet, cfg: VehicleConfig) -> Result<Self, ParamError> {
        let core = FlightCore::new(af, &params)?;
        Ok(Self::with_core(core, params, cfg))
    }

    /// Around a core already built (the thrust-vectoring quad's, with its
    /// gain table) from `params`.
    pub fn with_core(core: FlightCore, params: ParamSet, cfg: VehicleConfig) -> Self {
        let min_interval = (core.sample_time_s() * 1e6) as u32;
        Self {
            cfg,
            core,
            params,
            decoder: Decoder::default(),
            links_rx: RxStats::default(),
            outbox: Outbox::default(),
            streams: Streams::new(min_interval),
            param_service: ParamService::default(),
            store_pending: false,
            hil_sensor: None,
            now_us: 0,
            loop_stats: LoopStats::default(),
            scheduled_report: (None, 0),
            signing: LinkSigning::default(),
            recent: RecentCommands::default(),
            ftp: Ftp::default(),
            controller_switch: None,
        }
    }

    pub fn core(&self) -> &FlightCore {
        &self.core
    }

    pub fn core_mut(&mut self) -> &mut FlightCore {
        &mut self.core
    }

    pub fn params(&self) -> &ParamSet {
        &self.params
    }

    /// What the vehicle's own decoder and every link's given to
    /// [`Vehicle::receive_on`] have seen.
    pub fn rx_stats(&self) -> RxStats {
        let mut s = self.decoder.stats();
        s.add(&self.links_rx);
        s
    }

    pub fn queue_dropped(&self) -> u32 {
        self.outbox.dropped()
    }

    /// Bytes from the board's link (its serial port: [`Channel::Direct`]), at `now_us`.
    pub fn receive(&mut self, now_us: u64, bytes: &[u8]) -> RxInfo {
        self.receive_from(None, Channel::Direct, now_us, bytes)
    }

    /// Bytes from one of several network links ([`Channel::Network`]), each
    /// with its own decoder (so a frame split across reads of one link is
    /// not lost to another's bytes).
    pub fn receive_on(&mut self, decoder: &mut Decoder, now_us: u64, bytes: &[u8]) -> RxInfo {
        self.receive_on_channel(decoder, Channel::Network, now_us, bytes)
    }

    /// Bytes from one of several links of the given kind, with its own decoder.
    pub fn receive_on_channel(&mut self, decoder: &mut Decoder, channel: Channel, now_us: u64, bytes: &[u8]) -> RxInfo {
        let before = decoder.stats();
        let info = self.receive_from(Some(&mut *decoder), channel, now_us, bytes);
        self.links_rx.add(&decoder.stats().since(&before));
        info
    }

    /// Decode and handle `bytes` with `decoder`, or the board link's own.
    fn receive_from(
        &mut self,
        mut decoder: Option<&mut Decoder>,
        channel: Channel,
        now_us: u64,
        bytes: &[u8],
    ) -> RxInfo {
        self.now_us = now_us;
        let mut info = RxInfo::default();
        let mut input = bytes;
        loop {
            let d = match decoder.as_deref_mut() {
                Some(d) => d,
                None => &mut self.decoder,
            };
            let Some((sys, comp, msg)) =
                next_message(d, &mut self.signing, &mut self.recent, now_us, channel, &mut input, &mut info)
            else {
                return info;
            };
            self.handle(now_us, sys, comp, msg);
        }
    }

    /// Whether a signing key is set.
    pub fn signing(&self) -> bool {
        self.signing.is_on()
    }

    /// The current signing timestamp, with a key.
    pub fn signing_timestamp(&self) -> Option<u64> {
        self.signing.timestamp()
    }

    pub fn signing_stats(&self) -> SigningStats {
        self.signing.stats()
    }

    /// A clock's signing timestamp (10 us since 2015; a board with a real
    /// clock gives it): the vehicle's never goes back.
    pub fn signing_clock(&mut self, timestamp: u64) {
        self.signing.advance_to(timestamp);
    }

    /// Take the signing key stored after the parameters in `image` (as
    /// [`Vehicle::take_param_image`] writes it); an image without one, or
    /// with a damaged one, leaves signing off.
    pub fn restore_signing(&mut self, image: &[u8]) -> bool {
        ParamSet::image_len(image).is_some_and(|n| self.signing.restore(&image[n..], self.now_us))
    }

    /// Sign with `key` from `timestamp` on, without storing it (a key the
    /// program that runs the vehicle holds already); an all-zero key turns
    /// signing off.
    pub fn use_signing_key(&mut self, key: SigningKey, timestamp: u64) {
        self.signing.use_key(key, timestamp, false, self.now_us);
    }

    /// The newest HIL_SENSOR reading (HIL mode), taken once.
    pub fn take_hil_sensor(&mut self) -> Option<(u64, ImuReading)> {
        self.hil_sensor.take()
    }

    fn for_me(&self, t: &Target) -> bool {
        t.includes(self.cfg.system_id, self.cfg.component_id)
    }

    /// One inbound message, to the service it is for.
    fn handle(&mut self, now_us: u64, sys: u8, comp: u8, msg: Inbound) {
        if let Some(answer) = ping::answer(&msg, now_us, sys, comp) {
            self.outbox.push(answer);
            return;
        }
        match msg {
            // A ground station's heartbeat: it is alive.
            Inbound::Heartbeat { mav_type: dialect::MAV_TYPE_GCS, .. } => self.core.gcs_heartbeat(now_us),
            Inbound::SetAttitudeTarget { target, q, body_rate_rad_s, thrust, type_mask } if self.for_me(&target) => {
                let rate = |bit: u8, v: f32| if type_mask & bit != 0 { None } else { Some(v) };
                let sp = OffboardSetpoint {
                    attitude: if type_mask & dialect::IGNORE_ATTITUDE != 0 { None } else { Some(Quat::from_array(q)) },
                    body_rate_rad_s: [
                        rate(dialect::IGNORE_ROLL_RATE, body_rate_rad_s[0]),
                        rate(dialect::IGNORE_PITCH_RATE, body_rate_rad_s[1]),
                        rate(dialect::IGNORE_YAW_RATE, body_rate_rad_s[2]),
                    ],
                    thrust: if type_mask & dialect::IGNORE_THRUST != 0 { None } else { Some(thrust) },
                };
                self.core.offboard_setpoint(now_us, sp);
            }
            Inbound::ManualControl { target_system, x, y, z, r }
                if target_system == 0 || target_system == self.cfg.system_id =>
            {
                self.core.manual_control(now_us, x, y, z, r);
            }
            Inbound::RcChannelsOverride { target, channels_us } if self.for_me(&target) => {
                let mut frame = RcFrame::default();
                for i in 0..6 {
                    let v = channels_us[i];
                    frame.pulses_us[i] = if v == u16::MAX { 0 } else { v };
                }
                self.core.rc_override(&frame);
            }
            Inbound::ParamRequestList { target } if self.for_me(&target) => self.param_service.request_list(),
            Inbound::ParamRequestRead { target, index, name } if self.for_me(&target) => {
                self.param_service.read(index, &name, &mut self.outbox);
            }
            Inbound::ParamSet { target, name, value, param_type } if self.for_me(&target) => {
                let (core, params, pending) = (&mut self.core, &mut self.params, &mut self.store_pending);
                let apply = |id, v| {
                    apply_param(core, params, id, v)?;
                    *pending = true;
                    Ok(())
                };
                self.param_service.set(&name, value, param_type, sys, comp, apply, &mut self.outbox);
            }
            Inbound::Command { target, command, params, .. } if self.for_me(&target) => {
                let from = Sender { system: sys, component: comp };
                let effect = commands::handle(
                    &mut self.core,
                    &mut self.streams,
                    now_us,
                    command,
                    params,
                    from,
                    &mut self.outbox,
                );
                if effect.events {
                    self.flush_events();
                }
            }
            Inbound::MissionRequestList { target, mission_type } if self.for_me(&target) => {
                self.outbox.push(Outbound::MissionCount { target_system: sys, target_component: comp, mission_type });
            }
            Inbound::FileTransfer { target, request } if self.for_me(&target) => {
                if let Some(reply) = self.ftp.request(now_us, (sys, comp), &request) {
                    self.outbox.push(Outbound::Ftp(reply));
                }
            }
            Inbound::HilSensor { time_usec, accel_frd_m_s2, gyro_frd_rad_s } if self.cfg.hil => {
                self.hil_sensor = Some((time_usec, ImuReading { gyro_frd_rad_s, accel_frd_m_s2 }));
            }
            // Addressed to this vehicle only: a key is never taken from a broadcast.
            Inbound::SetupSigning { target, key, initial_timestamp }
                if target.system == self.cfg.system_id
                    && (target.component == 0 || target.component == self.cfg.component_id) =>
            {
                let armed = self.core.armed();
                if self.signing.setup(key, initial_timestamp, armed, now_us, &mut self.outbox) == Setup::Changed {
                    self.store_pending = true;
                }
            }
            _ => {}
        }
    }

    /// Set one parameter: checked, its controller designed, applied at the
    /// next sample and marked for storage; on error nothing changes.
    pub fn set_param(&mut self, id: ParamId, value: f32) -> Result<(), ParamError> {
        apply_param(&mut self.core, &mut self.params, id, value)?;
        self.store_pending = true;
        Ok(())
    }

    /// RC_MAP_CTRL: a new position of the controller switch sets CTRL_TYPE
    /// as a PARAM_SET would (checked, stored, echoed), only while disarmed;
    /// moved in flight, it takes effect at the disarm.
    fn follow_controller_switch(&mut self) {
        const BY_POSITION: [i32; 3] = [controller::POLE_PLACEMENT, controller::LQR, controller::ROBUST_LQR];
        let Some(pos) = self.core.controller_switch() else { return };
        if self.core.armed() || self.controller_switch == Some(pos) {
            return;
        }
        self.controller_switch = Some(pos);
        let want = BY_POSITION[pos as usize];
        if self.params.i32(CTRL_TYPE) == want {
            return;
        }
        match self.set_param(CTRL_TYPE, want as f32) {
            Ok(()) => {
                self.outbox.push(Outbound::ParamValue(CTRL_TYPE));
                let name = controller::NAMES[want as usize];
                self.outbox.status(severity::INFO, format_args!("Controller switch: {name}"));
            }
            Err(e) => self.outbox.status(severity::WARNING, format_args!("Controller switch refused: {e}")),
        }
    }

    /// Queue a message of the board's own (a boot warning, say).
    pub fn notify(&mut self, msg: Outbound) {
        self.outbox.push(msg);
    }

    /// The commander's events as STATUSTEXT. With a persisting key, a disarm
    /// stores the signing timestamp: the specification wants it stored
    /// regularly, and a disarm is when a store may stall the loop (a store a
    /// minute would wear the Due's flash in days).
    fn flush_events(&mut self) {
        while let Some(e) = self.core.take_event() {
            if matches!(e, CoreEvent::Disarmed | CoreEvent::AutoDisarmed(_)) && self.signing.persists() {
                self.store_pending = true;
            }
            let out = &mut self.outbox;
            match e {
                CoreEvent::Armed => out.push(Outbound::status_text(severity::INFO, "Armed")),
                CoreEvent::Disarmed => out.push(Outbound::status_text(severity::INFO, "Disarmed")),
                CoreEvent::FailsafeEntered(r) => out.status(severity::CRITICAL, format_args!("{r}")),
                CoreEvent::FailsafeCleared => out.push(Outbound::status_text(severity::INFO, "Failsafe cleared")),
                CoreEvent::BatteryLow => out.push(Outbound::status_text(severity::WARNING, "Battery low")),
                CoreEvent::AutoDisarmed(why) => out.status(severity::WARNING, format_args!("{why}")),
                CoreEvent::ImuFault => out.push(Outbound::status_text(severity::CRITICAL, "IMU fault")),
                CoreEvent::ArmRefused(r) => out.status(severity::WARNING, format_args!("{r}")),
            }
        }
    }

    /// One control sample; queues telemetry and streamed parameters.
    pub fn step(&mut self, input: &StepInput) -> Outputs {
        self.now_us = input.time_us;
        self.signing.tick(input.time_us);
        let out = self.core.step(input);
        self.flush_events();
        self.follow_controller_switch();
        // The scheduled LQR's active set as NAMED_VALUE_INT SCHED_SET
        // (1-based, Table 1's numbering): at every change and once a second.
        let set = self.core.telemetry().scheduled_set;
        let (last_set, last_us) = self.scheduled_report;
        if let Some(j) = set
            && (set != last_set || input.time_us >= last_us + 1_000_000)
        {
            self.outbox.push(Outbound::NamedValueInt { name: *b"SCHED_SET\0", value: j as i32 });
            self.scheduled_report = (set, input.time_us);
        }
        let outbox = &mut self.outbox;
        self.streams.due(input.time_us, |m| outbox.push(m));
        if self.cfg.hil {
            self.outbox.push(Outbound::HilActuatorControls);
        }
        self.param_service.pump(self.cfg.params_per_step, &mut self.outbox);
        // A burst takes only room telemetry leaves (the queue drops when full).
        if self.outbox.free() > OUTBOX_LEN / 4
            && let Some(reply) = self.ftp.pump(input.time_us, self.cfg.ftp_burst_interval_us)
        {
            self.outbox.push(Outbound::Ftp(reply));
        }
        out
    }

    /// The next message to send.
    pub fn pop(&mut self) -> Option<Outbound> {
        self.outbox.pop()
    }

    /// Encode `msg` for one destination; with a signing key, signed (and so
    /// in MAVLink 2 whatever the peer spoke).
    pub fn encode(&mut self, msg: &Outbound, encoder: &mut Encoder, out: &mut [u8; MAX_FRAME_LEN]) -> Option<usize> {
        let ctx = Context {
            telemetry: self.core.telemetry(),
            params: &self.params,
            system_id: self.cfg.system_id,
            component_id: self.cfg.component_id,
            rx: self.rx_stats(),
            hil: self.cfg.hil,
            loop_stats: self.loop_stats,
            signing_refused: self.signing.stats().total(),
        };
        if self.signing.is_on() {
            encoder.version = MavlinkVersion::V2;
        }
        let n = encoder.encode(msg, &ctx, out)?;
        self.signing.sign(out, n, encoder.link_id)
    }

    /// The board's loop timing over its last window: reported in SYS_STATUS
    /// (load, errors_count1 = overruns) and as NAMED_VALUE_INT LOOP_AVG and
    /// LOOP_MAX, in nanoseconds per cycle.
    pub fn report_loop(&mut self, stats: LoopStats) {
        self.loop_stats = stats;
        let clamp = |ns: u32| ns.min(i32::MAX as u32) as i32;
        self.outbox.push(Outbound::NamedValueInt { name: *b"LOOP_AVG\0\0", value: clamp(stats.cycle_avg_ns) });
        self.outbox.push(Outbound::NamedValueInt { name: *b"LOOP_MAX\0\0", value: clamp(stats.cycle_max_ns) });
    }

    /// Whether changed parameters wait to be stored.
    pub fn store_pending(&self) -> bool {
        self.store_pending
    }

    /// The image to store: the parameters, and with a signing key the key
    /// and current timestamp after them (at most [`IMAGE_LEN`] bytes);
    /// clears the pending flag. Call [`Vehicle::store_failed`] if writing it fails.
    pub fn take_param_image(&mut self, buf: &mut [u8]) -> Option<usize> {
        let n = self.params.encode(buf)?;
        let n = n + self.signing.store(&mut buf[n..])?;
        self.store_pending = false;
        Some(n)
    }

    pub fn store_failed(&mut self) {
        self.store_pending = true;
        self.outbox.push(Outbound::status_text(severity::WARNING, "Parameter storage failed; will retry"));
    }
}
