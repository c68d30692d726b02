//! The simulated vehicle: equilibrium, conservation laws, signs of physical
//! meaning, agreement with the corrected equations of document 000, the
//! ground, and determinism.

use common::airframe::Airframe;
use common::frame::{Euler, Quat, cross, frd_from_zup};
use common::mixer::Mixer;
use common::plant::rigid_body::{Inputs, RigidBodyState, derivative};
use common::plant::{DisturbanceSpec, GustSpec, Plant, PlantConfig};

fn af() -> Airframe {
    Airframe::quad_plus()
}

fn hover_command() -> f64 {
    af().esc.command_for_thrust(af().hover_thrust_per_rotor_n())
}

fn mixer() -> Mixer<f64> {
    Mixer::new(af().rotors(), af().yaw_torque_per_thrust_m(), 0.0, af().rotor_thrust_max_n)
}

/// ESC commands for hover thrust plus the given control inputs.
fn commands_for(u_roll: f64, u_pitch: f64, u_yaw: f64) -> [f64; 4] {
    let weight = af().mass_kg * af().gravity_m_s2;
    let f = mixer().mix([weight, u_roll, u_pitch, u_yaw]).rotor_thrust_n;
    f.map(|t| af().esc.command_for_thrust(t))
}

#[test]
fn hover_equilibrium_holds() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(10.0));
    plant.set_esc_commands([hover_command(); 4]);
    plant.run_for(5.0);
    let s = plant.state();
    assert!((s.position_ned_m[2] + 10.0).abs() < 1e-3, "altitude drifted: {:?}", s.position_ned_m);
    assert!(s.velocity_ned_m_s.iter().all(|v| v.abs() < 1e-3));
    assert!(s.rate_frd_rad_s.iter().all(|w| w.abs() < 1e-9), "{:?}", s.rate_frd_rad_s);
    let e = s.attitude.to_euler();
    assert!(e.roll_rad.abs() < 1e-9 && e.pitch_rad.abs() < 1e-9 && e.yaw_rad.abs() < 1e-9);
}

#[test]
fn zero_input_conserves_angular_momentum_and_energy() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(1000.0));
    plant.set_state(RigidBodyState {
        position_ned_m: [0.0, 0.0, -1000.0],
        rate_frd_rad_s: [2.0, -1.0, 3.0],
        attitude: Quat::from_euler(Euler { roll_rad: 0.3, pitch_rad: -0.2, yaw_rad: 1.0 }),
        ..RigidBodyState::default()
    });
    plant.set_esc_commands([0.0; 4]);
    let inertia = af().inertia_kg_m2;
    let momentum_ned = |p: &Plant| {
        let w = p.state().rate_frd_rad_s;
        p.state().attitude.rotate([inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]])
    };
    let energy = |p: &Plant| {
        let w = p.state().rate_frd_rad_s;
        0.5 * (inertia[0] * w[0] * w[0] + inertia[1] * w[1] * w[1] + inertia[2] * w[2] * w[2])
    };
    let (h0, e0) = (momentum_ned(&plant), energy(&plant));
    plant.run_for(3.0);
    let (h1, e1) = (momentum_ned(&plant), energy(&plant));
    let dh: f64 = (0..3).map(|i| (h1[i] - h0[i]).powi(2)).sum::<f64>().sqrt();
    let h0n = (h0[0] * h0[0] + h0[1] * h0[1] + h0[2] * h0[2]).sqrt();
    assert!(dh / h0n < 1e-9, "momentum changed by {}", dh / h0n);
    assert!((e1 - e0).abs() / e0 < 1e-9);
    // The body did tumble (the test is not vacuous).
    assert!((plant.state().rate_frd_rad_s[0] - 2.0).abs() > 0.01);
}

#[test]
fn positive_roll_input_lowers_the_right_side() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(10.0));
    plant.set_esc_commands(commands_for(0.2, 0.0, 0.0));
    plant.run_for(0.3);
    let right_ned = plant.state().attitude.rotate([0.0, 1.0, 0.0]);
    assert!(right_ned[2] > 0.01, "right arm must point down: {right_ned:?}");
    assert!(plant.state().attitude.to_euler().roll_rad > 0.01);
}

#[test]
fn positive_pitch_input_lifts_the_nose() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(10.0));
    plant.set_esc_commands(commands_for(0.0, 0.2, 0.0));
    plant.run_for(0.3);
    let nose_ned = plant.state().attitude.rotate([1.0, 0.0, 0.0]);
    assert!(nose_ned[2] < -0.01, "nose must point up: {nose_ned:?}");
    assert!(plant.state().attitude.to_euler().pitch_rad > 0.01);
}

#[test]
fn positive_yaw_input_turns_the_nose_right() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(10.0));
    plant.set_esc_commands(commands_for(0.0, 0.0, 0.1));
    plant.run_for(0.5);
    let nose_ned = plant.state().attitude.rotate([1.0, 0.0, 0.0]);
    assert!(nose_ned[1] > 0.001, "nose must swing east: {nose_ned:?}");
}

#[test]
fn positive_disturbance_torques_act_in_the_same_senses() {
    for axis in 0..3 {
        let mut torque = [0.0; 3];
        torque[axis] = 0.05;
        let mut cfg = PlantConfig::hovering(10.0);
        cfg.disturbance = DisturbanceSpec { torque_frd_n_m: torque, ..DisturbanceSpec::default() };
        let mut plant = Plant::new(af(), cfg);
        plant.run_for(0.2);
        let e = plant.state().attitude.to_euler();
        let angle = [e.roll_rad, e.pitch_rad, e.yaw_rad][axis];
        assert!(angle > 1e-3, "axis {axis}: {e:?}");
    }
}

/// model.md corrections 5 and 6, in the document's z-up frame.
#[test]
fn derivative_matches_the_corrected_equations_of_document_000() {
    let a = af();
    let omega = [430.0, 410.0, 425.0, 405.0];
    let rate_frd = [0.4, -0.7, 0.9];
    let euler_zup = Euler { roll_rad: 0.2, pitch_rad: -0.3, yaw_rad: 0.7 };
    // The same attitude in FRD/NED: roll unchanged, pitch and yaw negated.
    let euler_frd =
        Euler { roll_rad: euler_zup.roll_rad, pitch_rad: -euler_zup.pitch_rad, yaw_rad: -euler_zup.yaw_rad };
    let s = RigidBodyState {
        attitude: Quat::from_euler(euler_frd),
        rate_frd_rad_s: rate_frd,
        rotor_speed_rad_s: omega,
        position_ned_m: [0.0, 0.0, -5.0],
        ..RigidBodyState::default()
    };
    let d = derivative(&a, &s, &Inputs { rotor_speed_target_rad_s: omega, ..Inputs::default() });

    let (b, dd, l, jr, m, g) = (
        a.thrust_coeff_n_s2_rad2,
        a.drag_coeff_n_m_s2_rad2,
        a.arm_length_m,
        a.rotor_inertia_kg_m2,
        a.mass_kg,
        a.gravity_m_s2,
    );
    let [ixx, iyy, izz] = a.inertia_kg_m2;
    let o2 = omega.map(|w| w * w);
    let u1 = b * o2.iter().sum::<f64>();
    let u2 = b * (o2[3] - o2[1]);
    let u3 = b * (o2[2] - o2[0]);
    let u4 = dd * (o2[0] - o2[1] + o2[2] - o2[3]);
    let omega_r = -omega[0] + omega[1] - omega[2] + omega[3];
    let [p, q, r] = frd_from_zup(rate_frd);
    let pdot = ((iyy - izz) * q * r - jr * q * omega_r + l * u2) / ixx;
    let qdot = ((izz - ixx) * p * r + jr * p * omega_r + l * u3) / iyy;
    let rdot = ((ixx - iyy) * p * q + u4) / izz;
    let got = frd_from_zup(d.rate_dot_frd_rad_s2);
    for (x, y) in got.iter().zip([pdot, qdot, rdot]) {
        assert!((x - y).abs() < 1e-9 * (1.0 + y.abs()), "rates: {got:?} vs {:?}", [pdot, qdot, rdot]);
    }
    let (ph, th, ps) = (euler_zup.roll_rad, euler_zup.pitch_rad, euler_zup.yaw_rad);
    let xdd = (ph.cos() * th.sin() * ps.cos() + ph.sin() * ps.sin()) * u1 / m;
    let ydd = (ph.cos() * th.sin() * ps.sin() - ph.sin() * ps.cos()) * u1 / m;
    let zdd = -g + ph.cos() * th.cos() * u1 / m;
    let acc = frd_from_zup(d.accel_ned_m_s2);
    for (x, y) in acc.iter().zip([xdd, ydd, zdd]) {
        assert!((x - y).abs() < 1e-9, "translation: {acc:?} vs {:?}", [xdd, ydd, zdd]);
    }
}

#[test]
fn rotors_lag_their_command_by_the_motor_time_constant() {
    let mut plant = Plant::new(af(), PlantConfig::hovering(100.0));
    let w0 = plant.state().rotor_speed_rad_s[0];
    plant.set_esc_commands([600.0; 4]);
    let target = (af().esc.thrust_n(600.0) / af().thrust_coeff_n_s2_rad2).sqrt();
    plant.run_for(af().motor_time_constant_s);
    let frac = (plant.state().rotor_speed_rad_s[0] - w0) / (target - w0);
    assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{frac}");
}

#[test]
fn the_vehicle_rests_on_the_ground_until_thrust_exceeds_weight() {
    let mut plant = Plant::new(af(), PlantConfig::default());
    let hover = hover_command();
    plant.set_esc_commands([hover * 0.9; 4]);
    plant.run_for(2.0);
    assert!(plant.on_ground());
    assert_eq!(plant.state().position_ned_m, [0.0; 3], "must not sink or slide");
    // The accelerometer reads the ground's support: 1 g up.
    let f = plant.specific_force_frd_m_s2();
    assert!((f[2] + af().gravity_m_s2).abs() < 1e-9);
    plant.set_esc_commands([hover * 1.1; 4]);
    plant.run_for(1.0);
    assert!(!plant.on_ground());
    assert!(plant.state().position_ned_m[2] < -0.1, "must climb: {:?}", plant.state().position_ned_m);
    // Cut the motors: it falls back and stops at the ground, not through it.
    plant.set_esc_commands([0.0; 4]);
    for _ in 0..5000 {
        plant.step();
        assert!(plant.state().position_ned_m[2] <= 0.0);
    }
    assert!(plant.on_ground());
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let run = |seed: u64| {
        let mut cfg = PlantConfig::hovering(10.0);
        cfg.seed = seed;
        cfg.disturbance.gust = Some(GustSpec { force_sigma_n: 0.5, torque_sigma_n_m: 0.02, correlation_time_s: 0.5 });
        let mut plant = Plant::new(af(), cfg);
        let mut trace = Vec::new();
        for k in 0..200 {
            let x = hover_command() + (k % 7) as f64;
            plant.set_esc_commands([x, x - 3.0, x, x + 1.0]);
            plant.run_sample();
            let s = plant.state();
            trace.push((
                s.attitude.to_array().map(f64::to_bits),
                s.position_ned_m.map(f64::to_bits),
                plant.imu().read().gyro_raw,
            ));
        }
        trace
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42), run(43));
}

#[test]
fn gyroscopic_coupling_has_the_physical_sign() {
    // Rotor momentum h along +z_frd and a roll rate p: -w x h = (-q h, p h, 0)
    // gives a positive pitch acceleration for p > 0, h > 0.
    let a = af();
    let s = RigidBodyState {
        rate_frd_rad_s: [1.0, 0.0, 0.0],
        rotor_speed_rad_s: [500.0, 0.0, 500.0, 0.0],
        ..RigidBodyState::default()
    };
    let u = Inputs { rotor_speed_target_rad_s: s.rotor_speed_rad_s, ..Inputs::default() };
    let d = derivative(&a, &s, &u);
    let h = [0.0, 0.0, 2.0 * 500.0 * a.rotor_inertia_kg_m2];
    let want = cross(s.rate_frd_rad_s, h).map(|v| -v);
    assert!((d.rate_dot_frd_rad_s2[1] - want[1] / a.inertia_kg_m2[1]).abs() < 1e-9);
    assert!(d.rate_dot_frd_rad_s2[1] > 0.0);
}
