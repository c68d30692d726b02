//! The simulated vehicle: rigid body, rotors, ESCs, IMU, disturbances and the
//! ground, integrated by fixed-step RK4 at 1 ms while the ESC commands are
//! held over each control sample.
//!
//! Deterministic: the same airframe, configuration and seed give the same
//! trajectory bit for bit.
//!
//! ```
//! use common::{airframe::Airframe, plant::{Plant, PlantConfig}};
//! let af = Airframe::quad_plus();
//! let mut plant = Plant::new(af, PlantConfig::hovering(10.0));
//! let hover = af.esc.command_for_thrust(af.hover_thrust_per_rotor_n());
//! plant.set_esc_commands([hover; 4]);
//! plant.run_for(1.0);
//! assert!((plant.state().position_ned_m[2] + 10.0).abs() < 0.01);
//! ```

pub mod disturbance;
pub mod rigid_body;
pub mod sensor;
pub mod tiltrotor;

use crate::airframe::Airframe;
use crate::frame::{Euler, Quat, Vec3};
use crate::rng::Rng;
pub use disturbance::{Disturbance, DisturbanceSpec, GustSpec};
pub use rigid_body::{Inputs, RigidBodyState, rk4_step, rotor_wrench};
pub use sensor::{ImuSample, ImuSpec, Mpu6050};

/// Integration step of the plant.
pub const PLANT_STEP_S: f64 = 0.001;

/// How a simulation starts and what acts on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantConfig {
    pub attitude: Euler<f64>,
    pub position_ned_m: Vec3<f64>,
    pub rate_frd_rad_s: Vec3<f64>,
    /// Rotors start at the hover speed (a flight in progress) or stopped.
    pub rotors_at_hover: bool,
    pub disturbance: DisturbanceSpec,
    pub imu: ImuSpec,
    pub seed: u64,
    pub battery: PackSpec,
}

/// The battery pack the rotors draw from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PackSpec {
    pub cells: u8,
    pub capacity_mah: f64,
    /// The charge left at the start (0..1).
    pub charge: f64,
    /// The pack's internal resistance [ohm].
    pub resistance_ohm: f64,
    /// Current per rotor thrust to the 3/2 [A/N^1.5] ([`crate::battery::rotor_current_a`]).
    pub current_per_thrust: f64,
}

impl Default for PackSpec {
    /// A 4S 3000 mAh LiPo, full; 11 inch rotors (about 9 A in hover).
    fn default() -> Self {
        Self { cells: 4, capacity_mah: 3000.0, charge: 1.0, resistance_ohm: 0.06, current_per_thrust: 0.35 }
    }
}

impl Default for PlantConfig {
    /// On the ground, level, rotors stopped.
    fn default() -> Self {
        Self {
            attitude: Euler::default(),
            position_ned_m: [0.0; 3],
            rate_frd_rad_s: [0.0; 3],
            rotors_at_hover: false,
            disturbance: DisturbanceSpec::default(),
            imu: ImuSpec::default(),
            seed: 0,
            battery: PackSpec::default(),
        }
    }
}

impl PlantConfig {
    /// In flight at `altitude_m` above the ground, level, rotors at hover speed.
    pub fn hovering(altitude_m: f64) -> Self {
        Self { position_ned_m: [0.0, 0.0, -altitude_m], rotors_at_hover: true, ..Self::default() }
    }
}

/// The ground at NED down = 0, for a body that reached it: it stops the fall
/// and, with the legs on it, levels the vehicle keeping its heading. Returns
/// whether the body rests on it.
pub(crate) fn ground_contact(
    position_ned_m: &mut Vec3<f64>,
    velocity_ned_m_s: &mut Vec3<f64>,
    rate_frd_rad_s: &mut Vec3<f64>,
    attitude: &mut Quat<f64>,
) -> bool {
    if position_ned_m[2] < 0.0 {
        return false;
    }
    position_ned_m[2] = 0.0;
    *velocity_ned_m_s = [0.0; 3];
    *rate_frd_rad_s = [0.0; 3];
    let yaw = attitude.to_euler().yaw_rad;
    *attitude = Quat::from_euler(Euler { roll_rad: 0.0, pitch_rad: 0.0, yaw_rad: yaw });
    true
}

/// The simulated quadcopter.
#[derive(Clone, Debug)]
pub struct Plant {
    airframe: Airframe,
    state: RigidBodyState,
    esc_command: [f64; 4],
    rotor_speed_target_rad_s: [f64; 4],
    disturbance: Disturbance,
    imu: Mpu6050,
    time_s: f64,
    steps: u64,
    on_ground: bool,
    battery: PackSpec,
    /// The current the rotors drew in the last step [A].
    battery_current_a: f64,
}

impl Plant {
    pub fn new(airframe: Airframe, config: PlantConfig) -> Self {
        let hover = airframe.hover_rotor_speed_rad_s();
        let state = RigidBodyState {
            position_ned_m: config.position_ned_m,
            attitude: Quat::from_euler(config.attitude),
            rate_frd_rad_s: config.rate_frd_rad_s,
            rotor_speed_rad_s: if config.rotors_at_hover { [hover; 4] } else { [0.0; 4] },
            ..RigidBodyState::default()
        };
        let mut plant = Self {
            airframe,
            state,
            esc_command: [0.0; 4],
            rotor_speed_target_rad_s: [0.0; 4],
            disturbance: Disturbance::new(config.disturbance, Rng::stream(config.seed, 1)),
            imu: Mpu6050::new(config.imu, Rng::stream(config.seed, 2)),
            time_s: 0.0,
            steps: 0,
            on_ground: config.position_ned_m[2] >= 0.0,
            battery: config.battery,
            battery_current_a: 0.0,
        };
        if config.rotors_at_hover {
            let x = airframe.esc.command_for_thrust(airframe.hover_thrust_per_rotor_n());
            plant.set_esc_commands([x; 4]);
        }
        plant.sample_imu();
        plant
    }

    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// The pack's terminal voltage [V]: its cells' open-circuit voltage at
    /// the charge left, less the sag of the current through its resistance.
    pub fn battery_voltage_v(&self) -> f64 {
        let b = &self.battery;
        b.cells as f64 * crate::battery::cell_voltage(b.charge as f32) as f64
            - self.battery_current_a * b.resistance_ohm
    }

    /// The charge left (0..1) and the current drawn [A].
    pub fn battery_state(&self) -> (f64, f64) {
        (self.battery.charge, self.battery_current_a)
    }

    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// Replace the state (for tests and scenario set-up).
    pub fn set_state(&mut self, state: RigidBodyState) {
        self.state = state;
        self.on_ground = state.position_ned_m[2] >= 0.0 && state.velocity_ned_m_s[2] >= 0.0;
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    pub fn disturbance_mut(&mut self) -> &mut Disturbance {
        &mut self.disturbance
    }

    pub fn imu(&self) -> &Mpu6050 {
        &self.imu
    }

    pub fn esc_commands(&self) -> [f64; 4] {
        self.esc_command
    }

    /// Hold these ESC commands (0..=command_max, eq. 3.36's x) from now on.
    /// Non-finite commands stop the motor, as an ESC does on a lost signal.
    pub fn set_esc_commands(&mut self, command: [f64; 4]) {
        let af = &self.airframe;
        for i in 0..4 {
            let x = if command[i].is_finite() { command[i].clamp(0.0, af.esc.command_max) } else { 0.0 };
            self.esc_command[i] = x;
            let f = af.esc.thrust_n(x).clamp(af.rotor_thrust_min_n, af.rotor_thrust_max_n);
            self.rotor_speed_target_rad_s[i] = libm::sqrt(f / af.thrust_coeff_n_s2_rad2);
        }
    }

    /// Specific force (what an accelerometer measures), in FRD.
    pub fn specific_force_frd_m_s2(&self) -> Vec3<f64> {
        let g = self.airframe.gravity_m_s2;
        if self.on_ground {
            // The ground carries whatever the rotors do not.
            return self.state.attitude.rotate_inv([0.0, 0.0, -g]);
        }
        let w = rotor_wrench(&self.airframe, &self.state.rotor_speed_rad_s);
        let f_dist = self.state.attitude.rotate_inv(self.disturbance.force_ned_n());
        let v_frd = self.state.attitude.rotate_inv(self.state.velocity_ned_m_s);
        let d = self.airframe.rotor_drag_n_s_m;
        let m = self.airframe.mass_kg;
        [(f_dist[0] - d * v_frd[0]) / m, (f_dist[1] - d * v_frd[1]) / m, (f_dist[2] - w.thrust_n) / m]
    }

    fn sample_imu(&mut self) {
        let f = self.specific_force_frd_m_s2();
        self.imu.update(self.time_s, self.state.rate_frd_rad_s, f);
    }

    /// Advance by one plant step (1 ms).
    pub fn step(&mut self) {
        self.disturbance.advance(PLANT_STEP_S);
        let inputs = Inputs {
            rotor_speed_target_rad_s: self.rotor_speed_target_rad_s,
            force_ned_n: self.disturbance.force_ned_n(),
            torque_frd_n_m: if self.on_ground { [0.0; 3] } else { self.disturbance.torque_frd_n_m() },
        };
        let mut next = rk4_step(&self.airframe, &self.state, &inputs, PLANT_STEP_S);
        self.on_ground = ground_contact(
            &mut next.position_ned_m,
            &mut next.velocity_ned_m_s,
            &mut next.rate_frd_rad_s,
            &mut next.attitude,
        );
        self.state = next;
        // The pack discharges with the current the rotors draw for their thrust.
        let thrust = self.state.rotor_speed_rad_s.map(|w| (self.airframe.thrust_coeff_n_s2_rad2 * w * w) as f32);
        self.battery_current_a =
            crate::battery::rotor_current_a(self.battery.current_per_thrust as f32, &thrust) as f64;
        let used = self.battery_current_a * PLANT_STEP_S / 3600.0 * 1000.0 / self.battery.capacity_mah;
        self.battery.charge = (self.battery.charge - used).max(0.0);
        self.steps += 1;
        self.time_s = self.steps as f64 * PLANT_STEP_S;
        self.sample_imu();
    }

    /// Advance by `seconds` (rounded to whole plant steps).
    pub fn run_for(&mut self, seconds: f64) {
        let n = libm::round(seconds / PLANT_STEP_S) as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Advance by one control sample of the airframe (10 ms for quad-plus).
    pub fn run_sample(&mut self) {
        self.run_for(self.airframe.sample_time_s);
    }
}
