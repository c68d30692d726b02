//! The thrust-vectoring quad's tilt servos against Table 2 of document 001.
//!
//! Held at the attitude of a design set, the vehicle puts each rotor at the
//! set's equilibrium tilt: servo i's pulse (SERVO_OUTPUT_RAW servo5-8) is
//! Table 2's tilt of rotor i through the servo map, and the plant's rotor
//! turns to that tilt, on the side the pulse says.
//!
//! Table 2 as printed is not what the vehicle flies in every row: rows 1
//! and 9 are local optima (model.md item 3; the global ones are the pitch
//! mirrors of rows 7 and 3), and rows 4, 6 and 8 each have a mirror-image
//! twin of equal cost at the same attitude, which the design keeps. Each set
//! is derived here from a printed row through the symmetries of the balance
//! equations, so every number checked comes from the document.

mod support;

use common::frame::{Euler, Quat};
use common::param as p;
use common::plant::tiltrotor::TiltAirframe;
use common::plant::{ImuSpec, PlantConfig};
use fc::core::{OffboardSetpoint, StepInput};
use fc::hal::ImuReading;
use fc::link::framer::{Decoder, MAX_FRAME_LEN};
use fc::link::outbound::Encoder;
use fc::vehicle::VehicleConfig;
use mavlink::dialects::common as m;
use mavlink::{MavlinkVersion, Message};
use sim::board::{Board, TiltSim};
use sim::fly_tilt::{SHIPPED_GAIN_TABLE, gain_table_from_json};
use support::rig::{self, Frame};
use support::{attitude_target, command, frame, heartbeat};

/// Table 1's (theta_0, phi_0) in degrees, the document's frame (theta > 0
/// nose down: FRD pitch is -theta; phi is FRD roll), as the design has it.
fn table_1_deg(row: usize) -> (f32, f32) {
    let (theta, phi) = common::design::trim::TABLE_1_DEG[row];
    (theta as f32, phi as f32)
}

/// Table 2's alpha_0 (deg) of rotors 1-4, as printed.
const TABLE_2_TILT_DEG: [[f32; 4]; 9] = [
    [80.0, -35.0, -54.8, 80.0],
    [5.4, 0.0, -75.6, 0.0],
    [76.6, 69.6, -2.4, -3.3],
    [0.0, -5.4, 0.0, 75.6],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 75.6, 0.0, -5.4],
    [-2.4, -3.3, 76.6, 69.6],
    [-5.4, 0.0, 75.6, 0.0],
    [-54.8, 3.3, 80.0, -69.6],
];

/// A symmetry of the balance equations (trim.rs) in the code's convention:
/// rotors 1-4 front, left, rear, right; a positive tilt leans the thrust
/// outward along the rotor's arm (thrust axis `[cos g sin a, sin g sin a,
/// cos a]` in the z-up body frame).
#[derive(Clone, Copy, Debug)]
enum Twin {
    Printed,
    /// theta -> -theta (a mirror through the y-z plane): rotors 1 and 3
    /// keep their place with their tilts negated, rotors 2 and 4 swap and
    /// negate.
    Pitch,
    /// The pitch mirror and a half turn in yaw ((theta, phi) -> (-theta,
    /// -phi), rotor i takes rotor i+2's inputs): (theta, phi) -> (theta, -phi).
    PitchHalfTurn,
}

impl Twin {
    fn tilt_deg(self, a: [f32; 4]) -> [f32; 4] {
        let pitch = |a: [f32; 4]| [-a[0], -a[3], -a[2], -a[1]];
        match self {
            Twin::Printed => a,
            Twin::Pitch => pitch(a),
            Twin::PitchHalfTurn => pitch([a[2], a[3], a[0], a[1]]),
        }
    }

    fn attitude_deg(self, (theta, phi): (f32, f32)) -> (f32, f32) {
        match self {
            Twin::Printed => (theta, phi),
            Twin::Pitch => (-theta, phi),
            Twin::PitchHalfTurn => (theta, -phi),
        }
    }
}

/// Each set (1-based, Table 1's order) from a printed row of Table 2.
const SETS: [(usize, usize, Twin); 9] = [
    // The global optimum at (-45, -45): the pitch mirror of row 7.
    (1, 7, Twin::Pitch),
    (2, 2, Twin::Printed),
    (3, 3, Twin::Printed),
    // Row 4's twin at the same attitude.
    (4, 4, Twin::Pitch),
    (5, 5, Twin::Printed),
    (6, 6, Twin::Pitch),
    (7, 7, Twin::Printed),
    (8, 8, Twin::PitchHalfTurn),
    // The global optimum at (45, 45): the pitch mirror of row 3.
    (9, 3, Twin::Pitch),
];

/// Set `j`'s rotor tilts (deg) and its attitude as an FRD roll and pitch (deg).
fn expected(j: usize) -> ([f32; 4], [f32; 2]) {
    let (set, row, twin) = SETS[j - 1];
    assert_eq!(set, j);
    let (theta, phi) = table_1_deg(j - 1);
    assert_eq!(twin.attitude_deg(table_1_deg(row - 1)), (theta, phi), "set {j}: row {row}'s {twin:?} is elsewhere");
    (twin.tilt_deg(TABLE_2_TILT_DEG[row - 1]), [phi, -theta])
}

/// The servo map of the output stage: 1500 us upright, +-500 us at the
/// 80 deg tilt limit.
fn servo_pulse_us(tilt_deg: f32) -> f32 {
    1500.0 + tilt_deg / 80.0 * 500.0
}

/// Within 2 us per channel: Table 2 prints tenths of a degree (0.6 us) and
/// the vehicle sends whole microseconds.
const PULSE_TOL_US: f32 = 2.0;

fn check_pulses(what: &str, j: usize, pulses_us: [u16; 4]) {
    let (tilt_deg, _) = expected(j);
    for i in 0..4 {
        let want = servo_pulse_us(tilt_deg[i]);
        assert!(
            (pulses_us[i] as f32 - want).abs() <= PULSE_TOL_US,
            "{what}, set {j}: rotor {} servo {} us, Table 2's {} deg is {want:.1} us (all: {pulses_us:?})",
            i + 1,
            pulses_us[i],
            tilt_deg[i]
        );
    }
}

/// The flight core alone at rest in the air at each set's attitude (the
/// IMU reads no rotation and gravity's reaction along the thrust), holding
/// that attitude: the set is active and every servo is at its Table 2 tilt.
#[test]
fn held_at_each_design_attitude_each_tilt_servo_is_at_its_table_2_tilt() {
    let ps = rig::params(Frame::Tilt, &[(p::ATT_ANG_MAX, 50.0)]);
    let g = 9.80665f32;
    for j in 1..=9 {
        let (_, [roll_deg, pitch_deg]) = expected(j);
        let att = Euler { roll_rad: roll_deg.to_radians(), pitch_rad: pitch_deg.to_radians(), yaw_rad: 0.0 };
        let imu =
            ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: Quat::from_euler(att).rotate_inv([0.0, 0.0, -g]) };
        let mut core = rig::core(Frame::Tilt, &ps);
        let hover = core.thrust_hover();
        core.start_in_flight(0, att, [0.0; 3], hover);
        let sp = OffboardSetpoint {
            attitude: Some(Quat::from_euler(att)),
            body_rate_rad_s: [Some(0.0); 3],
            thrust: Some(hover),
        };
        let mut out = Default::default();
        for k in 1..=50u64 {
            let t = k * 10_000;
            core.gcs_heartbeat(t);
            assert!(core.offboard_setpoint(t, sp));
            out = core.step(&StepInput { time_us: t, imu: Ok(imu), rc: None, battery_pin_v: None });
        }
        let tel = core.telemetry();
        assert!(tel.armed && tel.failsafe.is_none(), "set {j}: {tel:?}");
        assert_eq!(tel.scheduled_set, Some(j as u8), "at set {j}'s attitude ({roll_deg}, {pitch_deg}) deg");
        check_pulses("core", j, out.servo_pulse_us);
    }
}

/// The tilt quad on its plant, driven over MAVLink.
struct Flight {
    sim: TiltSim,
    encoder: Encoder,
    decoder: Decoder,
    /// servo5-8 of the newest SERVO_OUTPUT_RAW.
    tilt_servos_us: Option<[u16; 4]>,
}

impl Flight {
    fn new() -> Self {
        let plant = PlantConfig { imu: ImuSpec { noisy: false, ..ImuSpec::default() }, ..PlantConfig::default() };
        let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
        let ps = rig::params(Frame::Tilt, &[(p::ATT_ANG_MAX, 50.0)]);
        let sim = TiltSim::new(TiltAirframe::quad_tilt(), &table, &plant, ps, VehicleConfig::default()).unwrap();
        Self { sim, encoder: Encoder::new(MavlinkVersion::V2), decoder: Decoder::default(), tilt_servos_us: None }
    }

    fn send(&mut self, msg: &m::MavMessage) {
        let t = self.sim.time_us();
        self.sim.vehicle.receive(t, &frame(msg, MavlinkVersion::V2));
    }

    /// `samples` samples, each with this message and a heartbeat each 0.5 s.
    fn run(&mut self, samples: usize, msg: Option<&m::MavMessage>) {
        let mut out = [0u8; MAX_FRAME_LEN];
        for _ in 0..samples {
            if let Some(msg) = msg {
                self.send(msg);
            }
            if self.sim.time_us().is_multiple_of(500_000) {
                self.send(&heartbeat());
            }
            self.sim.step();
            while let Some(msg) = self.sim.vehicle.pop() {
                if let Some(n) = self.sim.vehicle.encode(&msg, &mut self.encoder, &mut out) {
                    let servos = &mut self.tilt_servos_us;
                    self.decoder.push(&out[..n], |f| {
                        if let Ok(m::MavMessage::SERVO_OUTPUT_RAW(s)) =
                            m::MavMessage::parse(f.version, f.message_id, f.payload)
                        {
                            *servos = Some([s.servo5_raw, s.servo6_raw, s.servo7_raw, s.servo8_raw]);
                        }
                    });
                }
            }
        }
    }
}

/// Flown to the attitude of a set and held there: the level set, a roll
/// of 45 deg each way (sets 6 and 4, twins by a half turn), a pitch of
/// 45 deg each way (sets 2 and 8) and a corner and its pitch mirror (sets
/// 3 and 9). In steady state the set is active, SERVO_OUTPUT_RAW's tilt
/// channels carry Table 2's tilts, and each rotor of the plant has turned
/// to its tilt on the side its servo pulse says.
#[test]
fn flown_to_design_attitudes_the_tilt_servos_turn_each_rotor_to_its_table_2_tilt() {
    for j in [5, 6, 4, 2, 8, 3, 9] {
        let (tilt_deg, [roll_deg, pitch_deg]) = expected(j);
        let mut f = Flight::new();
        f.run(200, None);
        f.send(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        let hover = f.sim.vehicle.core().thrust_hover();
        f.run(100, Some(&attitude_target(0.0, 0.0, 1.2 * hover)));
        assert!(f.sim.vehicle.core().armed() && !f.sim.plant.on_ground(), "set {j}: took off");
        f.run(400, Some(&attitude_target(roll_deg, pitch_deg, hover)));

        let e = f.sim.plant.state().euler_frd();
        let (roll, pitch) = (e.roll_rad.to_degrees() as f32, e.pitch_rad.to_degrees() as f32);
        assert!(
            (roll - roll_deg).abs() < 3.0 && (pitch - pitch_deg).abs() < 3.0,
            "set {j}: at roll {roll} pitch {pitch} deg, asked {roll_deg} {pitch_deg}"
        );
        let t = f.sim.vehicle.core().telemetry();
        assert_eq!(t.scheduled_set, Some(j as u8), "set {j} active at its attitude");
        let servos = f.tilt_servos_us.expect("SERVO_OUTPUT_RAW is streamed");
        assert_eq!(servos, t.outputs.servo_pulse_us, "SERVO_OUTPUT_RAW servo5-8 are the tilt servos of rotors 1-4");
        check_pulses("SERVO_OUTPUT_RAW", j, servos);
        let plant_tilt_deg = f.sim.plant.state().tilt_rad.map(|a| a.to_degrees() as f32);
        for i in 0..4 {
            let pulse_side = servos[i] as f32 - 1500.0;
            assert!(
                (plant_tilt_deg[i] - tilt_deg[i]).abs() < 0.5,
                "set {j}: rotor {} tilted {} deg on the plant, Table 2 says {}",
                i + 1,
                plant_tilt_deg[i],
                tilt_deg[i]
            );
            // A longer pulse tilts the rotor outward (positive), a shorter inward.
            if tilt_deg[i].abs() > 1.0 {
                assert_eq!(
                    pulse_side.signum(),
                    plant_tilt_deg[i].signum(),
                    "set {j}: rotor {}'s servo at {} us, rotor at {} deg",
                    i + 1,
                    servos[i],
                    plant_tilt_deg[i]
                );
            }
        }
    }
}
