//! `fc-sitl identify` on a vehicle whose truth only the test knows: the
//! inertias changed by tens of percent both ways and slow motors, flown on
//! the full plant (MPU-6050 noise, the estimator) by a controller designed
//! on the nominal model.

use common::airframe::Airframe;
use common::param::{self, ParamSet};
use sim::fly::{controller_index, fly_model_error};
use sim::identify::{identify, motor_time_constant};
use sim::scenario::Scenario;

fn truth() -> Airframe {
    let mut af = Airframe::quad_plus();
    af.inertia_kg_m2[0] *= 1.30;
    af.inertia_kg_m2[1] *= 1.20;
    af.inertia_kg_m2[2] *= 0.75;
    af.motor_time_constant_s = 0.055;
    af
}

#[test]
fn three_chirp_records_give_the_inertias_within_5_percent_and_the_motor_lag_within_15() {
    let (nominal, truth) = (Airframe::quad_plus(), truth());
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, controller_index("pole-placement").unwrap() as f32).unwrap();
    let records: Vec<_> = ["chirp-roll", "chirp-pitch", "chirp-yaw"]
        .iter()
        .map(|name| {
            let s = Scenario::built_in(name).unwrap();
            assert!(s.sensor_noise, "through the noisy IMU and the estimator");
            fly_model_error(nominal, truth, &s, ps.clone(), 0.0).unwrap().samples
        })
        .collect();
    let axes = identify(&nominal, &records).unwrap();
    for a in &axes {
        let want = truth.inertia_kg_m2[a.axis];
        let got = a.inertia_kg_m2;
        println!("{a:?} truth {want}");
        assert!((got.value - want).abs() < 0.05 * want, "axis {}: {got:?} vs {want}", a.axis);
        // The intervals count the noise; on roll and pitch the model is
        // the plant's and they hold the truth (yaw's unmodelled 2 % lies outside).
        if a.axis < 2 {
            assert!(got.low <= want && want <= got.high, "axis {}: the interval {got:?} misses {want}", a.axis);
        }
        assert!(got.high - got.low < 0.05 * want, "axis {}: {got:?}", a.axis);
        // Far from the nominal the controller was designed on.
        assert!((got.value - nominal.inertia_kg_m2[a.axis]).abs() > 0.1 * want);
    }
    let lag = motor_time_constant(&axes);
    println!("lag {lag:?}");
    assert!((lag.value - 0.055).abs() < 0.15 * 0.055 && lag.low <= 0.055 && 0.055 <= lag.high, "{lag:?}");
    for a in &axes {
        assert!(a.residual < 0.1, "{a:?}");
    }
}
