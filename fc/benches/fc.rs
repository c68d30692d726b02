//! Benchmarks of the flight controller.
//!
//! `cargo bench -p fc` prints the median cost of one `FlightCore::step` per
//! controller (armed, in flight, at a 10 deg roll setpoint).

use common::airframe::Airframe;
use common::frame::Euler;
use common::param::{self, ParamSet};
use fc::control::AttitudeSetpoint;
use fc::core::{FlightCore, StepInput};
use fc::hal::ImuReading;
use std::hint::black_box;

fn main() {
    let af = Airframe::quad_plus();
    for name in param::controller::FIXED_ROTOR {
        let mut ps = ParamSet::default();
        ps.set(param::CTRL_TYPE, param::controller::index(name).unwrap() as f32).unwrap();
        let mut core = FlightCore::new(&af, &ps).unwrap();
        core.start_in_flight(0, Euler::default(), [0.0; 3], ps.f32(param::THR_HOVER));
        let sp = AttitudeSetpoint { euler_rad: [0.17, 0.0, 0.0], rate_frd_rad_s: [0.0; 3], thrust: 0.28 };
        let mut t = 0u64;
        let (_, ns, _) = common::bench::per_call_ns(20_000, || {
            t += 10_000;
            core.set_setpoint(t, sp);
            let imu = ImuReading { gyro_frd_rad_s: [0.01, -0.02, 0.005], accel_frd_m_s2: [0.0, 0.0, -9.81] };
            black_box(core.step(&StepInput { time_us: t, imu: Ok(imu), rc: None, battery_pin_v: None }));
        });
        println!("FlightCore::step, {name:<15} median {ns:>8.1} ns");
    }
}
