//! The model the laws are designed on is a set of parameters (MDL_*): a
//! new model is a parameter upload, checked as every parameter, and the
//! gains are designed again on board.

use common::airframe::Airframe;
use common::frame::Euler;
use common::param::{self, ParamError, ParamSet};
use fc::control::AttitudeSetpoint;
use fc::core::{FlightCore, StepInput};
use fc::hal::ImuReading;
use fc::vehicle::{Vehicle, VehicleConfig};

/// The roll input the vehicle commands, in flight, level, for a 10 deg
/// roll setpoint.
fn roll_input(ps: &ParamSet) -> f32 {
    let mut core = FlightCore::new(&Airframe::quad_plus(), ps).unwrap();
    core.start_in_flight(0, Euler::default(), [0.0; 3], ps.f32(param::THR_HOVER));
    core.set_setpoint(
        10_000,
        AttitudeSetpoint { euler_rad: [0.1745, 0.0, 0.0], rate_frd_rad_s: [0.0; 3], thrust: 0.28 },
    );
    let imu = ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -9.81] };
    core.step(&StepInput { time_us: 10_000, imu: Ok(imu), rc: None, battery_pin_v: None });
    core.telemetry().control[0]
}

#[test]
fn a_heavier_roll_axis_in_the_model_gets_more_torque_for_the_same_error() {
    let ps = ParamSet::default();
    let mut heavy = ps.clone();
    heavy.set(param::MDL_IXX, 2.0 * ps.f32(param::MDL_IXX)).unwrap();
    let (u, u_heavy) = (roll_input(&ps), roll_input(&heavy));
    // Pole placement keeps its poles: the gain scales with the inertia.
    assert!(u > 0.0 && (u_heavy / u - 2.0).abs() < 0.01, "{u} vs {u_heavy}");
    // A longer arm, the same torque from less input.
    let mut long = ps.clone();
    long.set(param::MDL_ARM, 2.0 * ps.f32(param::MDL_ARM)).unwrap();
    assert!((roll_input(&long) / u - 0.5).abs() < 0.01);
}

#[test]
fn an_upload_is_checked_and_a_non_physical_model_is_refused_with_the_old_one_kept() {
    let mut v = Vehicle::new(&Airframe::quad_plus(), ParamSet::default(), VehicleConfig::default()).unwrap();
    let izz = v.params().f32(param::MDL_IZZ);
    // A yaw inertia above the sum of the other two: no rigid body has it.
    let e = v.set_param(param::MDL_IZZ, 0.2).unwrap_err();
    assert!(matches!(e, ParamError::Inconsistent(why) if why.contains("MDL_IZZ")), "{e:?}");
    assert_eq!(v.params().f32(param::MDL_IZZ), izz);
    assert!(matches!(v.set_param(param::MDL_IXX, f32::NAN), Err(ParamError::NotFinite)));
    assert!(matches!(v.set_param(param::MDL_TAU_M, 2.0), Err(ParamError::OutOfRange { .. })));
    // A drag coefficient that leaves the mixer no yaw allocation (d/b of
    // 1e-7 m): refused, the vehicle keeps flying its old mixer.
    let kd = v.params().f32(param::MDL_KD);
    let e = v.set_param(param::MDL_KD, 1e-10).unwrap_err();
    assert!(matches!(e, ParamError::Inconsistent(why) if why.contains("MDL_KD")), "{e:?}");
    assert_eq!(v.params().f32(param::MDL_KD), kd);
    assert!(matches!(v.set_param(param::MDL_KT, 1e-7), Err(ParamError::Inconsistent(_))), "d/b of 3.8 m");
    // A physical one takes, and the robust LQR designs with its motor lag.
    v.set_param(param::MDL_TAU_M, 0.055).unwrap();
    v.set_param(param::CTRL_TYPE, param::controller::ROBUST_LQR as f32).unwrap();
    assert_eq!(v.params().f32(param::MDL_TAU_M), 0.055);
}

#[test]
fn a_vehicle_of_another_airframe_starts_on_its_own_model() {
    let mut af = Airframe::quad_plus();
    af.inertia_kg_m2[0] = 0.025;
    let ps = ParamSet::for_airframe(&af).unwrap();
    assert_eq!(ps.f32(param::MDL_IXX), 0.025);
    assert_eq!(ps.f32(param::MDL_IYY), af.inertia_kg_m2[1] as f32);
}
