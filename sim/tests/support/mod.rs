//! A SITL vehicle with a MAVLink client in process, for the integration
//! tests: client frames in, replies out, the simulated plant responding.
#![allow(dead_code)]

pub mod rig;

use common::airframe::Airframe;
use common::frame::{Euler, Quat};
use common::param::ParamSet;
use common::plant::{ImuSpec, PlantConfig};
use fc::link::framer::{Decoder, MAX_FRAME_LEN};
use fc::link::outbound::Encoder;
use fc::vehicle::VehicleConfig;
use mavlink::dialects::common as m;
use mavlink::{MavHeader, MavlinkVersion, Message};
pub use sim::board::Board;
use sim::board::Sim;

pub const GCS: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

pub fn frame(msg: &m::MavMessage, version: MavlinkVersion) -> Vec<u8> {
    let mut out = Vec::new();
    mavlink::write_versioned_msg(&mut out, version, GCS, msg).expect("encodes");
    out
}

pub fn heartbeat() -> m::MavMessage {
    m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: m::MavType::MAV_TYPE_GCS,
        autopilot: m::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: m::MavModeFlag::empty(),
        system_status: m::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub fn command(cmd: m::MavCmd, p1: f32, p2: f32) -> m::MavMessage {
    m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

pub fn attitude_target(roll_deg: f32, pitch_deg: f32, thrust: f32) -> m::MavMessage {
    let q =
        Quat::from_euler(Euler { roll_rad: roll_deg.to_radians(), pitch_rad: pitch_deg.to_radians(), yaw_rad: 0.0 });
    m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
        q: q.to_array(),
        thrust,
        target_system: 1,
        target_component: 1,
        type_mask: m::AttitudeTargetTypemask::from_bits_truncate(0x07),
        ..Default::default()
    })
}

/// A SITL vehicle with a client that records what it receives.
pub struct Bench {
    pub sim: Sim,
    pub encoder: Encoder,
    pub decoder: Decoder,
    pub received: Vec<m::MavMessage>,
    /// Every frame as (message id, payload), including ones the dialect cannot parse.
    pub raw: Vec<(u32, Vec<u8>)>,
}

impl Bench {
    pub fn new(noisy: bool) -> Self {
        Self::with_battery(noisy, common::plant::PackSpec::default())
    }

    /// The same with the pack `battery`.
    pub fn with_battery(noisy: bool, battery: common::plant::PackSpec) -> Self {
        let plant =
            PlantConfig { imu: ImuSpec { noisy, ..ImuSpec::default() }, seed: 3, battery, ..PlantConfig::default() };
        let sim = Sim::new(Airframe::quad_plus(), plant, ParamSet::default(), VehicleConfig::default()).unwrap();
        Self {
            sim,
            encoder: Encoder::new(MavlinkVersion::V2),
            decoder: Decoder::default(),
            received: Vec::new(),
            raw: Vec::new(),
        }
    }

    pub fn send(&mut self, msg: &m::MavMessage) {
        let bytes = frame(msg, MavlinkVersion::V2);
        let now = self.sim.time_us();
        self.sim.vehicle.receive(now, &bytes);
    }

    /// Run samples, draining the vehicle's output into `received`.
    pub fn run(&mut self, samples: usize, mut each: impl FnMut(&mut Self)) {
        for _ in 0..samples {
            each(self);
            self.sim.step();
            let mut out = [0u8; MAX_FRAME_LEN];
            while let Some(msg) = self.sim.vehicle.pop() {
                if let Some(n) = self.sim.vehicle.encode(&msg, &mut self.encoder, &mut out) {
                    let (received, raw) = (&mut self.received, &mut self.raw);
                    self.decoder.push(&out[..n], |f| {
                        raw.push((f.message_id, f.payload.to_vec()));
                        if let Ok(msg) = m::MavMessage::parse(f.version, f.message_id, f.payload) {
                            received.push(msg);
                        }
                    });
                }
            }
        }
    }

    pub fn acks(&self, cmd: m::MavCmd) -> Vec<m::MavResult> {
        self.received
            .iter()
            .filter_map(|x| match x {
                m::MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
                _ => None,
            })
            .collect()
    }

    pub fn texts(&self) -> Vec<String> {
        self.received
            .iter()
            .filter_map(|x| match x {
                m::MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
                _ => None,
            })
            .collect()
    }

    pub fn last_param(&self, name: &str) -> Option<f32> {
        self.received.iter().rev().find_map(|x| match x {
            m::MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok(name) => Some(p.param_value),
            _ => None,
        })
    }

    pub fn roll_true_deg(&self) -> f64 {
        self.sim.plant.state().attitude.to_euler().roll_rad.to_degrees()
    }

    /// Align, arm, climb for a second at 1.2x hover.
    pub fn take_off(&mut self) {
        self.run(150, |b| {
            if b.sim.time_us() % 500_000 == 0 {
                b.send(&heartbeat());
            }
        });
        self.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        self.run(100, |b| {
            b.send(&attitude_target(0.0, 0.0, 0.33));
            if b.sim.time_us() % 500_000 == 0 {
                b.send(&heartbeat());
            }
        });
        assert_eq!(self.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM), vec![m::MavResult::MAV_RESULT_ACCEPTED]);
        assert!(
            self.sim.plant.state().position_ned_m[2] < -0.3,
            "it climbed: {:?}",
            self.sim.plant.state().position_ned_m
        );
    }
}

pub fn rc(roll: u16, pitch: u16, throttle: u16, yaw: u16) -> m::MavMessage {
    m::MavMessage::RC_CHANNELS_OVERRIDE(m::RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: roll,
        chan2_raw: pitch,
        chan3_raw: throttle,
        chan4_raw: yaw,
        chan5_raw: 1500,
        chan6_raw: 1500,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}
