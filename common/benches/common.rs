//! Benchmarks of the plant and the design library.
//!
//! `cargo bench -p common` prints the median time per call over repeated
//! batches (a plain harness: no statistics crate to compile).

use common::airframe::Airframe;
use common::bench::report as bench;
use common::design::attitude::{AttitudeParams, LqrWeights, TvLqr};
use common::design::riccati::dare;
use common::design::zoh::zoh;
use common::plant::{GustSpec, Plant, PlantConfig};
use std::hint::black_box;

fn main() {
    let af = Airframe::quad_plus();
    let mut cfg = PlantConfig::hovering(10.0);
    cfg.disturbance.gust = Some(GustSpec { force_sigma_n: 0.5, torque_sigma_n_m: 0.02, correlation_time_s: 0.5 });
    let mut plant = Plant::new(af, cfg);
    bench("plant step (RK4 1 ms, gusts, IMU)", 20_000, || {
        plant.step();
        black_box(plant.state());
    });

    let params = AttitudeParams::<f64>::from_airframe(&af);
    let w = LqrWeights::thesis();
    let mut tv = TvLqr::new(params, w).unwrap();
    let mut k = 0u32;
    bench("tv-lqr update f64 (A(x), ZOH, Riccati step)", 20_000, || {
        k = k.wrapping_add(1);
        let wiggle = (k % 100) as f64 * 1e-3;
        black_box(tv.update([0.1 + wiggle, -0.2, 0.3], 0.0).unwrap());
    });
    let params32 = AttitudeParams::<f32>::from_airframe(&af);
    let mut tv32 = TvLqr::new(params32, LqrWeights::thesis()).unwrap();
    bench("tv-lqr update f32 (A(x), ZOH, Riccati step)", 20_000, || {
        k = k.wrapping_add(1);
        let wiggle = (k % 100) as f32 * 1e-3;
        black_box(tv32.update([0.1 + wiggle, -0.2, 0.3], 0.0).unwrap());
    });

    let (a, b) = params.coupled_model([0.0; 3], 0.0);
    let (ad, bd) = zoh(&a, &b, 0.01).unwrap();
    let (q, r) = (w.q6(), w.r3());
    bench("DARE solve (6 states, 3 inputs, doubling)", 2_000, || {
        black_box(dare(black_box(&ad), &bd, &q, &r).unwrap());
    });
    let (a2, b2) = params.axis_model(common::design::attitude::Axis::Roll);
    let (ad2, bd2) = zoh(&a2, &b2, 0.01).unwrap();
    let (q2, r2) = (w.q2(), common::matrix::Mat::from_rows([[w.r]]));
    bench("DARE solve (per axis, 2 states)", 20_000, || {
        black_box(dare(black_box(&ad2), &bd2, &q2, &r2).unwrap());
    });
}
