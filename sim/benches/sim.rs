//! Benchmarks of the simulator.
//!
//! `cargo bench -p sim` prints the lockstep real-time factor of a 60 s SITL
//! flight (plant + vehicle + telemetry encoding, one core) and the MPC's QP
//! solve time and iterations per scenario, warm-started and cold.

use common::airframe::Airframe;
use common::frame::Euler;
use common::param::{self, ParamSet};
use common::plant::PlantConfig;
use fc::control::AttitudeSetpoint;
use fc::link::framer::MAX_FRAME_LEN;
use fc::link::outbound::Encoder;
use fc::vehicle::VehicleConfig;
use sim::board::{Board, Sim};
use std::time::Instant;

fn main() {
    let af = Airframe::quad_plus();
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, param::controller::TVLQR as f32).unwrap();
    let hover = ps.f32(param::THR_HOVER);
    let mut sim = Sim::new(af, PlantConfig::hovering(50.0), ps, VehicleConfig::default()).unwrap();
    sim.vehicle.core_mut().start_in_flight(
        0,
        Euler::default(),
        sim.plant.imu().gyro_bias_rad_s().map(|b| b as f32),
        hover,
    );
    let mut enc = Encoder::default();
    let mut frame = [0u8; MAX_FRAME_LEN];
    let mut bytes = 0usize;
    let start = Instant::now();
    let samples = 6000; // 60 s at 100 Hz
    for k in 0..samples {
        let roll = if (k / 200) % 2 == 0 { 0.17 } else { -0.17 };
        let now = sim.time_us();
        sim.vehicle.core_mut().set_setpoint(
            now,
            AttitudeSetpoint { euler_rad: [roll, 0.0, 0.0], rate_frd_rad_s: [0.0; 3], thrust: 0.28 },
        );
        sim.step();
        while let Some(m) = sim.vehicle.pop() {
            bytes += sim.vehicle.encode(&m, &mut enc, &mut frame).unwrap_or(0);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "lockstep SITL, tvlqr, 60 s flight: {wall:.3} s wall, real-time factor {:.0}x ({} telemetry bytes)",
        60.0 / wall,
        bytes
    );
    mpc();
}

fn mpc() {
    use common::plant::tiltrotor::TiltAirframe;
    use sim::fly_tilt::gain_table;
    use sim::mpc::{MpcScenario, Start, fly_with};
    let af = TiltAirframe::quad_tilt();
    let table = gain_table(&af, sim::fly_tilt::TiltWeights::Document).unwrap();
    for (name, scenario, seconds, settle_s) in
        [("mpc-hover-wind", MpcScenario::HOVER, 10.0, 5.0), ("mpc-figure-eight", MpcScenario::EIGHT, 24.0, 6.0)]
    {
        for start in [Start::Shifted, Start::Cold] {
            let f = fly_with(af, &table, scenario, seconds, settle_s, start, 1.0).unwrap();
            let mut ms: Vec<f64> = f.stats.iter().map(|s| s.time.as_secs_f64() * 1e3).collect();
            ms.sort_by(f64::total_cmp);
            let n = ms.len() as f64;
            let iters = f.stats.iter().map(|s| s.iterations as f64).sum::<f64>() / n;
            println!(
                "MPC QP, {name:<16} {:<7} {} solves: median {:.3} ms, mean {:.3} ms, max {:.3} ms, {iters:.1} iterations mean, RMS error {:.4} m",
                format!("{start:?}"),
                ms.len(),
                ms[ms.len() / 2],
                ms.iter().sum::<f64>() / n,
                ms[ms.len() - 1],
                f.rms_error_m
            );
        }
    }
}
