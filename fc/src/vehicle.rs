//! `Vehicle`: the flight core, its parameters and its MAVLink endpoint.
//!
//! Boards drive it in three calls: [`Vehicle::receive`] with the bytes that
//! arrived, [`Vehicle::step`] once per sample with the sensors, and
//! [`Vehicle::pop`] + [`Vehicle::encode`] to send what it queued. It owns no
//! I/O, allocates nothing, and is the same on the Due, in QEMU and in SITL.
//!
//! MAVLink 2 message signing: SETUP_SIGNING is taken only from a
//! [`Channel::Direct`] link (a serial cable: the Due's USB port, `fc-sitl
//! --mavlink serial:`), the secure link the specification wants keys shared
//! over, never from the network. With a key, every frame sent is signed and
//! every frame received must be correctly signed, with a timestamp after its
//! stream's last; the exceptions are RADIO_STATUS (telemetry radios insert
//! it and cannot sign) and SETUP_SIGNING on the direct link, so that the
//! cable can always set a new key. The key and timestamp are stored after
//! the parameters ([`IMAGE_LEN`]).

use crate::commander::arming::ArmRefusal;
use crate::core::{CoreEvent, DisarmRefusal, FlightCore, OffboardSetpoint, StepInput};
use crate::hal::{ImuReading, RcFrame};
use crate::link::dedupe::RecentCommands;
use crate::link::framer::{Decoder, Frame, MAX_FRAME_LEN, RxStats, sign_frame};
use crate::link::inbound::{Inbound, Target, decode};
use crate::link::outbound::{Context, Encoder, LoopStats, Outbound, result, severity};
use crate::link::telemetry::Streams;
use crate::mixer::Outputs;
use crate::ring::Ring;
use common::airframe::Airframe;
use common::frame::Quat;
use common::param::{PARAMS, ParamError, ParamId, ParamSet, ParamType, find_bytes, locked_while_armed};
use common::signing::{self, RADIO_STATUS_ID, Refusal, SETUP_SIGNING_ID, Signing, SigningKey};
use core::fmt::Write as _;
use mavlink::MavlinkVersion;

/// MAV_CMD values the vehicle acts on, by the dialect's names (the
/// deprecated ones too: QGroundControl, MAVProxy and MAVSDK still send them).
#[allow(deprecated)]
pub mod cmd {
    use mavlink::dialects::common::MavCmd;
    pub const COMPONENT_ARM_DISARM: u16 = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u16;
    pub const GET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL as u16;
    pub const SET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL as u16;
    pub const REQUEST_MESSAGE: u16 = MavCmd::MAV_CMD_REQUEST_MESSAGE as u16;
    pub const REQUEST_PROTOCOL_VERSION: u16 = MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION as u16;
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES as u16;
    /// param2 of ARM_DISARM that forces a disarm in flight (PX4's and ArduPilot's value).
    pub const FORCE_MAGIC: f32 = 21196.0;
}

/// Dialect values the vehicle matches on.
#[allow(deprecated)]
mod dialect {
    use mavlink::MessageData;
    use mavlink::dialects::common as m;
    pub const MAV_TYPE_GCS: u8 = m::MavType::MAV_TYPE_GCS as u8;
    pub const PARAM_TYPE_REAL32: u8 = m::MavParamType::MAV_PARAM_TYPE_REAL32 as u8;
    pub const PARAM_TYPE_UINT8: u8 = m::MavParamType::MAV_PARAM_TYPE_UINT8 as u8;
    pub const PARAM_TYPE_INT32: u8 = m::MavParamType::MAV_PARAM_TYPE_INT32 as u8;
    pub const IGNORE_ROLL_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE.bits();
    pub const IGNORE_PITCH_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE.bits();
    pub const IGNORE_YAW_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE.bits();
    pub const IGNORE_THRUST: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE.bits();
    pub const IGNORE_ATTITUDE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE.bits();
    pub const AUTOPILOT_VERSION: u32 = m::AUTOPILOT_VERSION_DATA::ID;
    pub const PROTOCOL_VERSION: u32 = m::PROTOCOL_VERSION_DATA::ID;
    pub const PARAM_VALUE: u32 = m::PARAM_VALUE_DATA::ID;
}

const QUEUE_LEN: usize = 64;

/// Signed streams (sender, link id) remembered for replay checks.
pub const SIGNING_STREAMS: usize = 8;

/// The largest stored image: the parameters, then the signing key and timestamp.
pub const IMAGE_LEN: usize = ParamSet::encoded_len() + signing::STORED_LEN;

/// The kind of link bytes arrive on, which decides where a signing key may be set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// A serial cable: SETUP_SIGNING is taken here.
    Direct,
    /// A network link (UDP), which others may reach: SETUP_SIGNING is refused.
    Network,
}

/// Frames refused under message signing since boot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SigningStats {
    pub unsigned: u32,
    pub bad_signature: u32,
    /// Correctly signed, but replayed or with a stale timestamp.
    pub replayed: u32,
    /// SETUP_SIGNING from a network link.
    pub setup_refused: u32,
}

impl SigningStats {
    pub fn total(&self) -> u32 {
        self.unsigned.wrapping_add(self.bad_signature).wrapping_add(self.replayed).wrapping_add(self.setup_refused)
    }
}

/// The vehicle's signing state: the key's [`Signing`], and the local clock
/// that moves its timestamp (the timestamp at `at_us` of boot time).
#[derive(Clone, Debug)]
struct VehicleSigning {
    signing: Signing<SIGNING_STREAMS>,
    clock: (u64, u64),
    /// Stored with the parameters (a key set by SETUP_SIGNING or loaded).
    persist: bool,
}

/// Whether a checked frame from `channel` may be acted on.
fn admit(signing: &mut Option<VehicleSigning>, stats: &mut SigningStats, channel: Channel, f: &Frame<'_>) -> bool {
    if f.message_id == SETUP_SIGNING_ID {
        // The key comes over the cable, signed or not (a lost key must not
        // lock the owner out); never from the network.
        if channel == Channel::Direct {
            return true;
        }
        stats.setup_refused += 1;
        return false;
    }
    let Some(s) = signing else { return true };
    match s.signing.check(f.raw) {
        Ok(()) => true,
        Err(Refusal::Unsigned) if f.message_id == RADIO_STATUS_ID => true,
        Err(r) => {
            match r {
                Refusal::Unsigned => stats.unsigned += 1,
                Refusal::BadSignature => stats.bad_signature += 1,
                Refusal::Replayed => stats.replayed += 1,
            }
            false
        }
    }
}

/// How the vehicle presents itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleConfig {
    pub system_id: u8,
    pub component_id: u8,
    /// PARAM_VALUEs streamed per sample after PARAM_REQUEST_LIST (link budget).
    pub params_per_step: usize,
    /// Hardware in the loop: sensors come as HIL_SENSOR, outputs go as HIL_ACTUATOR_CONTROLS.
    pub hil: bool,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self { system_id: 1, component_id: 1, params_per_step: 10, hil: false }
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

/// A small formatter into a fixed buffer (STATUSTEXT is 50 bytes).
struct Text {
    buf: [u8; 50],
    len: usize,
}

impl core::fmt::Write for Text {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let n = s.len().min(50 - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

fn status(sev: u8, args: core::fmt::Arguments<'_>) -> Outbound {
    let mut t = Text { buf: [0; 50], len: 0 };
    let _ = t.write_fmt(args);
    Outbound::StatusText { severity: sev, text: t.buf }
}

/// The next frame of `input` through `decoder`, decoded, and what `info`
/// keeps of it; a frame signing refuses is decoded as ignored (it still
/// counts as the peer's, so that its client keeps hearing the vehicle).
#[allow(clippy::too_many_arguments)]
fn next_message(
    decoder: &mut Decoder,
    signing: &mut Option<VehicleSigning>,
    stats: &mut SigningStats,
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
        let msg = if !admit(signing, stats, channel, &f)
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

fn name_str(name: &[u8; 16]) -> &str {
    let end = name.iter().position(|&b| b == 0).unwrap_or(16);
    core::str::from_utf8(&name[..end]).unwrap_or("?")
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
    queue: Ring<Outbound, QUEUE_LEN>,
    /// Messages the full queue refused.
    queue_dropped: u32,
    streams: Streams,
    param_cursor: Option<usize>,
    store_pending: bool,
    hil_sensor: Option<(u64, ImuReading)>,
    now_us: u64,
    loop_stats: LoopStats,
    /// The scheduled LQR's active set last reported, and when.
    scheduled_report: (Option<u8>, u64),
    /// MAVLink 2 signing, once a key is set.
    signing: Option<VehicleSigning>,
    signing_stats: SigningStats,
    /// Commands and parameter writes seen lately (network duplicates dropped).
    recent: RecentCommands,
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
            queue: Ring::new(Outbound::Heartbeat),
            queue_dropped: 0,
            streams: Streams::new(min_interval),
            param_cursor: None,
            store_pending: false,
            hil_sensor: None,
            now_us: 0,
            loop_stats: LoopStats::default(),
            scheduled_report: (None, 0),
            signing: None,
            signing_stats: SigningStats::default(),
            recent: RecentCommands::default(),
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
        self.queue_dropped
    }

    /// Queue a message; a full queue drops it (counted).
    fn enqueue(&mut self, m: Outbound) {
        if !self.queue.push(m) {
            self.queue_dropped += 1;
        }
    }

    /// Bytes from the board's link (its serial port: [`Channel::Direct`]), at `now_us`.
    pub fn receive(&mut self, now_us: u64, bytes: &[u8]) -> RxInfo {
        self.now_us = now_us;
        let mut info = RxInfo::default();
        let mut input = bytes;
        while let Some((sys, comp, msg)) = next_message(
            &mut self.decoder,
            &mut self.signing,
            &mut self.signing_stats,
            &mut self.recent,
            now_us,
            Channel::Direct,
            &mut input,
            &mut info,
        ) {
            self.handle(now_us, sys, comp, msg);
        }
        info
    }

    /// Bytes from one of several network links ([`Channel::Network`]), each
    /// with its own decoder (so a frame split across reads of one link is
    /// not lost to another's bytes).
    pub fn receive_on(&mut self, decoder: &mut Decoder, now_us: u64, bytes: &[u8]) -> RxInfo {
        self.receive_on_channel(decoder, Channel::Network, now_us, bytes)
    }

    /// Bytes from one of several links of the given kind, with its own decoder.
    pub fn receive_on_channel(&mut self, decoder: &mut Decoder, channel: Channel, now_us: u64, bytes: &[u8]) -> RxInfo {
        self.now_us = now_us;
        let mut info = RxInfo::default();
        let before = decoder.stats();
        let mut input = bytes;
        while let Some((sys, comp, msg)) = next_message(
            decoder,
            &mut self.signing,
            &mut self.signing_stats,
            &mut self.recent,
            now_us,
            channel,
            &mut input,
            &mut info,
        ) {
            self.handle(now_us, sys, comp, msg);
        }
        self.links_rx.add(&decoder.stats().since(&before));
        info
    }

    /// Whether a signing key is set.
    pub fn signing(&self) -> bool {
        self.signing.is_some()
    }

    /// The current signing timestamp, with a key.
    pub fn signing_timestamp(&self) -> Option<u64> {
        self.signing.as_ref().map(|s| s.signing.timestamp())
    }

    pub fn signing_stats(&self) -> SigningStats {
        self.signing_stats
    }

    /// A clock's signing timestamp (10 us since 2015; a board with a real
    /// clock gives it): the vehicle's never goes back.
    pub fn signing_clock(&mut self, timestamp: u64) {
        if let Some(s) = &mut self.signing {
            s.signing.advance_to(timestamp);
        }
    }

    /// Take the signing key stored after the parameters in `image` (as
    /// [`Vehicle::take_param_image`] writes it); an image without one, or
    /// with a damaged one, leaves signing off.
    pub fn restore_signing(&mut self, image: &[u8]) -> bool {
        let stored = ParamSet::image_len(image).and_then(|n| signing::load_stored(&image[n..]));
        match stored {
            Some((key, timestamp)) if !key.is_zero() => {
                self.set_key(key, timestamp, true);
                true
            }
            _ => false,
        }
    }

    fn set_key(&mut self, key: SigningKey, timestamp: u64, persist: bool) {
        let signing = Signing::new(key, timestamp);
        self.signing = Some(VehicleSigning { signing, clock: (timestamp, self.now_us), persist });
    }

    /// Sign with `key` from `timestamp` on, without storing it (a key the
    /// program that runs the vehicle holds already); an all-zero key turns
    /// signing off.
    pub fn use_signing_key(&mut self, key: SigningKey, timestamp: u64) {
        if key.is_zero() {
            self.signing = None;
        } else {
            self.set_key(key, timestamp, false);
        }
    }

    /// SETUP_SIGNING (from the direct link): a new key, or signing off.
    fn setup_signing(&mut self, key: [u8; 32], initial_timestamp: u64) {
        let key = SigningKey(key);
        if self.core.armed() {
            self.enqueue(Outbound::status_text(severity::WARNING, "SETUP_SIGNING refused: armed"));
            return;
        }
        if key.is_zero() {
            if initial_timestamp != 0 {
                self.enqueue(Outbound::status_text(
                    severity::WARNING,
                    "SETUP_SIGNING: a zero key turns signing off only with timestamp 0",
                ));
                return;
            }
            self.signing = None;
            self.store_pending = true;
            self.enqueue(Outbound::status_text(severity::INFO, "Signing off"));
            return;
        }
        // The timestamp never goes back, even with a new key.
        let t = initial_timestamp.max(self.signing_timestamp().unwrap_or(0));
        self.set_key(key, t, true);
        self.store_pending = true;
        self.enqueue(Outbound::status_text(severity::INFO, "Signing on"));
    }

    /// The newest HIL_SENSOR reading (HIL mode), taken once.
    pub fn take_hil_sensor(&mut self) -> Option<(u64, ImuReading)> {
        self.hil_sensor.take()
    }

    fn for_me(&self, t: &Target) -> bool {
        t.includes(self.cfg.system_id, self.cfg.component_id)
    }

    fn ack(&mut self, command: u16, res: u8, sys: u8, comp: u8) {
        self.enqueue(Outbound::CommandAck { command, result: res, target_system: sys, target_component: comp });
    }

    fn handle(&mut self, now_us: u64, sys: u8, comp: u8, msg: Inbound) {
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
            Inbound::ParamRequestList { target } if self.for_me(&target) => self.param_cursor = Some(0),
            Inbound::ParamRequestRead { target, index, name } if self.for_me(&target) => {
                let id = if index >= 0 { (index as usize) < PARAMS.len() } else { false };
                match if id { Some(ParamId(index as usize)) } else { find_bytes(&name) } {
                    Some(pid) => self.enqueue(Outbound::ParamValue(pid)),
                    None => self.enqueue(status(
                        severity::WARNING,
                        format_args!("Unknown parameter '{}' (index {index})", name_str(&name)),
                    )),
                }
            }
            Inbound::ParamSet { target, name, value, param_type } if self.for_me(&target) => {
                self.param_set(&name, value, param_type, sys, comp);
            }
            Inbound::Command { target, command, params, .. } if self.for_me(&target) => {
                self.command(command, params, sys, comp);
            }
            Inbound::MissionRequestList { target, mission_type } if self.for_me(&target) => {
                self.enqueue(Outbound::MissionCount { target_system: sys, target_component: comp, mission_type });
            }
            Inbound::FileTransfer { target, seq, session, opcode }
                if (target.system == 0 || target.system == self.cfg.system_id) && opcode < 128 =>
            {
                self.enqueue(Outbound::FtpNak {
                    target_system: sys,
                    target_component: comp,
                    seq,
                    session,
                    req_opcode: opcode,
                });
            }
            Inbound::Ping { target, time_usec, seq } if target.system == 0 => {
                self.enqueue(Outbound::Ping { target_system: sys, target_component: comp, time_usec, seq });
            }
            Inbound::Timesync { tc1: 0, ts1 } => {
                self.enqueue(Outbound::Timesync { tc1: (now_us * 1000) as i64, ts1 });
            }
            Inbound::HilSensor { time_usec, accel_frd_m_s2, gyro_frd_rad_s } if self.cfg.hil => {
                self.hil_sensor = Some((time_usec, ImuReading { gyro_frd_rad_s, accel_frd_m_s2 }));
            }
            // Addressed to this vehicle only: a key is never taken from a broadcast.
            Inbound::SetupSigning { target, key, initial_timestamp }
                if target.system == self.cfg.system_id
                    && (target.component == 0 || target.component == self.cfg.component_id) =>
            {
                self.setup_signing(key, initial_timestamp);
            }
            _ => {}
        }
    }

    /// Set one parameter: checked, its controller designed, applied at the
    /// next sample and marked for storage; on error nothing changes.
    pub fn set_param(&mut self, id: ParamId, value: f32) -> Result<(), ParamError> {
        let mut candidate = self.params.clone();
        candidate.set(id, value)?;
        if self.core.armed() && locked_while_armed(id) && candidate.get(id) != self.params.get(id) {
            return Err(ParamError::Locked("changes only while disarmed"));
        }
        self.core.retune(&candidate)?;
        self.params = candidate;
        self.store_pending = true;
        Ok(())
    }

    /// Queue a message of the board's own (a boot warning, say).
    pub fn notify(&mut self, msg: Outbound) {
        self.enqueue(msg);
    }

    /// PARAM_SET from `(sys, comp)`. A refusal is told twice: PARAM_ERROR
    /// with its kind (for programs) and STATUSTEXT with its reason (for
    /// people), then PARAM_VALUE with the value kept.
    fn param_set(&mut self, name: &[u8; 16], value: f32, param_type: u8, sys: u8, comp: u8) {
        let refuse = |index: i16, e: ParamError| Outbound::ParamError {
            target_system: sys,
            target_component: comp,
            index,
            name: *name,
            error: e.refusal().code(),
        };
        let Some(id) = find_bytes(name) else {
            self.enqueue(refuse(-1, ParamError::UnknownName));
            self.enqueue(status(severity::WARNING, format_args!("PARAM_SET: unknown parameter '{}'", name_str(name))));
            return;
        };
        let meta = &PARAMS[id.0];
        // REAL32 for every parameter (pymavlink's default); any integer type
        // for an INT32 one (clients differ).
        let integer = dialect::PARAM_TYPE_UINT8..=dialect::PARAM_TYPE_INT32;
        let type_ok =
            param_type == dialect::PARAM_TYPE_REAL32 || (meta.ty == ParamType::Int32 && integer.contains(&param_type));
        let outcome = if type_ok { self.set_param(id, value) } else { Err(ParamError::WrongType) };
        if let Err(e) = outcome {
            self.enqueue(refuse(id.0 as i16, e));
            self.enqueue(status(severity::WARNING, format_args!("{}: {e}", meta.name)));
        }
        // Accepted: the new value; refused: the unchanged one.
        self.enqueue(Outbound::ParamValue(id));
    }

    fn command(&mut self, command: u16, p: [f32; 7], sys: u8, comp: u8) {
        match command {
            cmd::COMPONENT_ARM_DISARM => {
                if p[0] == 1.0 {
                    match self.core.arm(self.now_us) {
                        // Already armed is what was asked for (a retry whose
                        // first ACK was lost must not read as a refusal).
                        Ok(()) | Err(ArmRefusal::AlreadyArmed) => self.ack(command, result::ACCEPTED, sys, comp),
                        Err(r) => {
                            let res = if r.is_temporary() { result::TEMPORARILY_REJECTED } else { result::DENIED };
                            self.ack(command, res, sys, comp);
                            self.flush_events();
                        }
                    }
                } else if p[0] == 0.0 {
                    match self.core.disarm(p[1] == cmd::FORCE_MAGIC) {
                        Ok(()) => self.ack(command, result::ACCEPTED, sys, comp),
                        Err(DisarmRefusal::ThrustNotLow) => {
                            self.ack(command, result::DENIED, sys, comp);
                            self.enqueue(Outbound::status_text(
                                severity::WARNING,
                                "Disarm denied: thrust not low (21196 forces)",
                            ));
                        }
                    }
                } else {
                    self.ack(command, result::DENIED, sys, comp);
                }
            }
            cmd::SET_MESSAGE_INTERVAL => {
                let res = match self.streams.set_interval(p[0] as u32, p[1]) {
                    Ok(()) => result::ACCEPTED,
                    Err(_) => result::DENIED,
                };
                self.ack(command, res, sys, comp);
            }
            cmd::GET_MESSAGE_INTERVAL => {
                self.ack(command, result::ACCEPTED, sys, comp);
                let interval_us = self.streams.interval_us(p[0] as u32);
                self.enqueue(Outbound::MessageInterval { message_id: p[0] as u16, interval_us });
            }
            cmd::REQUEST_MESSAGE | cmd::REQUEST_AUTOPILOT_CAPABILITIES | cmd::REQUEST_PROTOCOL_VERSION => {
                let id = match command {
                    cmd::REQUEST_AUTOPILOT_CAPABILITIES => dialect::AUTOPILOT_VERSION,
                    cmd::REQUEST_PROTOCOL_VERSION => dialect::PROTOCOL_VERSION,
                    _ => p[0] as u32,
                };
                let msg = match id {
                    dialect::AUTOPILOT_VERSION => Some(Outbound::AutopilotVersion),
                    dialect::PROTOCOL_VERSION => Some(Outbound::ProtocolVersion),
                    dialect::PARAM_VALUE if (p[1] as usize) < PARAMS.len() && p[1] >= 0.0 => {
                        Some(Outbound::ParamValue(ParamId(p[1] as usize)))
                    }
                    _ => crate::link::telemetry::DEFAULT_INTERVALS_US.iter().find(|s| s.0 == id).map(|s| s.1),
                };
                match msg {
                    Some(m) => {
                        self.ack(command, result::ACCEPTED, sys, comp);
                        self.enqueue(m);
                    }
                    None => self.ack(command, result::DENIED, sys, comp),
                }
            }
            _ => self.ack(command, result::UNSUPPORTED, sys, comp),
        }
    }

    /// With a key, store the timestamp at each disarm: the specification
    /// wants it stored regularly, and a disarm is when a store may stall the
    /// loop (a store a minute would wear the Due's flash in days).
    fn store_signing_time(&mut self) {
        if self.signing.as_ref().is_some_and(|s| s.persist) {
            self.store_pending = true;
        }
    }

    fn flush_events(&mut self) {
        while let Some(e) = self.core.take_event() {
            let msg = match e {
                CoreEvent::Armed => Outbound::status_text(severity::INFO, "Armed"),
                CoreEvent::Disarmed => {
                    self.store_signing_time();
                    Outbound::status_text(severity::INFO, "Disarmed")
                }
                CoreEvent::FailsafeEntered(r) => status(severity::CRITICAL, format_args!("{r}")),
                CoreEvent::FailsafeCleared => Outbound::status_text(severity::INFO, "Failsafe cleared"),
                CoreEvent::AutoDisarmed(why) => {
                    self.store_signing_time();
                    status(severity::WARNING, format_args!("{why}"))
                }
                CoreEvent::ImuFault => Outbound::status_text(severity::CRITICAL, "IMU fault"),
                CoreEvent::ArmRefused(r) => status(severity::WARNING, format_args!("{r}")),
            };
            self.enqueue(msg);
        }
    }

    /// One control sample; queues telemetry and streamed parameters.
    pub fn step(&mut self, input: &StepInput) -> Outputs {
        self.now_us = input.time_us;
        if let Some(s) = &mut self.signing {
            let (t0, at_us) = s.clock;
            // A key's initial timestamp is the peer's to choose: never overflow on it.
            s.signing.advance_to(t0.saturating_add(input.time_us.saturating_sub(at_us) / 10));
        }
        let out = self.core.step(input);
        self.flush_events();
        // The scheduled LQR's active set as NAMED_VALUE_INT SCHED_SET
        // (1-based, Table 1's numbering): at every change and once a second.
        let set = self.core.telemetry().scheduled_set;
        let (last_set, last_us) = self.scheduled_report;
        if let Some(j) = set
            && (set != last_set || input.time_us >= last_us + 1_000_000)
        {
            self.enqueue(Outbound::NamedValueInt { name: *b"SCHED_SET\0", value: j as i32 });
            self.scheduled_report = (set, input.time_us);
        }
        let (queue, dropped) = (&mut self.queue, &mut self.queue_dropped);
        self.streams.due(input.time_us, |m| {
            if !queue.push(m) {
                *dropped += 1;
            }
        });
        if self.cfg.hil {
            self.enqueue(Outbound::HilActuatorControls);
        }
        if let Some(mut next) = self.param_cursor {
            let budget = self.cfg.params_per_step.min(self.queue.free().saturating_sub(8));
            for _ in 0..budget {
                if next >= PARAMS.len() {
                    break;
                }
                self.enqueue(Outbound::ParamValue(ParamId(next)));
                next += 1;
            }
            self.param_cursor = if next >= PARAMS.len() { None } else { Some(next) };
        }
        out
    }

    /// The next message to send.
    pub fn pop(&mut self) -> Option<Outbound> {
        self.queue.pop()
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
            signing_refused: self.signing_stats.total(),
        };
        let Some(s) = &mut self.signing else { return encoder.encode(msg, &ctx, out) };
        encoder.version = MavlinkVersion::V2;
        let n = encoder.encode(msg, &ctx, out)?;
        sign_frame(out, n, encoder.link_id, &mut s.signing)
    }

    /// The board's loop timing over its last window: reported in SYS_STATUS
    /// (load, errors_count1 = overruns) and as NAMED_VALUE_INT LOOP_AVG and
    /// LOOP_MAX, in nanoseconds per cycle.
    pub fn report_loop(&mut self, stats: LoopStats) {
        self.loop_stats = stats;
        let clamp = |ns: u32| ns.min(i32::MAX as u32) as i32;
        self.enqueue(Outbound::NamedValueInt { name: *b"LOOP_AVG\0\0", value: clamp(stats.cycle_avg_ns) });
        self.enqueue(Outbound::NamedValueInt { name: *b"LOOP_MAX\0\0", value: clamp(stats.cycle_max_ns) });
    }

    /// Whether changed parameters wait to be stored.
    pub fn store_pending(&self) -> bool {
        self.store_pending
    }

    /// The image to store: the parameters, and with a signing key the key
    /// and current timestamp after them (at most [`IMAGE_LEN`] bytes);
    /// clears the pending flag. Call [`Vehicle::store_failed`] if writing it fails.
    pub fn take_param_image(&mut self, buf: &mut [u8]) -> Option<usize> {
        let mut n = self.params.encode(buf)?;
        if let Some(s) = self.signing.as_ref().filter(|s| s.persist) {
            n += signing::store(s.signing.key(), s.signing.timestamp(), &mut buf[n..])?;
        }
        self.store_pending = false;
        Some(n)
    }

    pub fn store_failed(&mut self) {
        self.store_pending = true;
        self.enqueue(Outbound::status_text(severity::WARNING, "Parameter storage failed; will retry"));
    }
}
