//! MAVLink 2 message signing on the vehicle, in process with the simulated
//! plant: SETUP_SIGNING only over the direct link, signed telemetry that a
//! holder of the key verifies, unsigned, badly signed and replayed commands
//! refused (the vehicle stays disarmed), the key kept in the stored image,
//! and signing turned off by the all-zero key.

mod support;

use common::param::ParamSet;
use common::signing::{Signing, SigningKey};
use fc::firmware::Firmware;
use fc::link::framer::{Decoder, MAX_FRAME_LEN, sign_frame};
use fc::vehicle::{Channel, IMAGE_LEN, VehicleConfig};
use mavlink::MavlinkVersion;
use mavlink::dialects::common as m;
use support::*;

const T0: u64 = 400_000_000_000; // a signing timestamp in 2027

fn key() -> SigningKey {
    SigningKey::from_passphrase(b"vetor-signing-passphrase")
}

fn setup_signing(key: &SigningKey, initial_timestamp: u64) -> m::MavMessage {
    m::MavMessage::SETUP_SIGNING(m::SETUP_SIGNING_DATA {
        initial_timestamp,
        target_system: 1,
        target_component: 1,
        secret_key: key.0,
    })
}

fn arm() -> m::MavMessage {
    command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
}

/// A ground station's signed frame of `msg` on link 2.
fn signed(msg: &m::MavMessage, signing: &mut Signing<4>) -> Vec<u8> {
    let raw = frame(msg, MavlinkVersion::V2);
    let mut out = [0u8; MAX_FRAME_LEN];
    out[..raw.len()].copy_from_slice(&raw);
    let n = sign_frame(&mut out, raw.len(), 2, signing).expect("MAVLink 2 frame of the dialect");
    out[..n].to_vec()
}

fn receive(b: &mut Bench, bytes: &[u8]) {
    let now = b.sim.time_us();
    b.sim.vehicle.receive(now, bytes);
}

/// Run samples with a heartbeat every 0.5 s from `beat` (signed or not).
fn run_with(b: &mut Bench, samples: usize, mut beat: impl FnMut() -> Vec<u8>) {
    for _ in 0..samples {
        if b.sim.time_us().is_multiple_of(500_000) {
            let hb = beat();
            receive(b, &hb);
        }
        b.run(1, |_| {});
    }
}

/// Aligned on the ground, key set over the direct link, heard from a signed ground station.
fn keyed_bench() -> (Bench, Signing<4>) {
    let mut b = Bench::new(true);
    receive(&mut b, &frame(&setup_signing(&key(), T0), MavlinkVersion::V2));
    assert!(b.sim.vehicle.signing(), "{:?}", b.texts());
    let mut gcs = Signing::<4>::new(key(), T0);
    run_with(&mut b, 150, || signed(&heartbeat(), &mut gcs));
    (b, gcs)
}

fn armed(b: &Bench) -> bool {
    b.sim.vehicle.core().armed()
}

#[test]
fn with_a_key_every_frame_sent_is_signed_and_verifies_at_the_ground_station() {
    let (mut b, _gcs) = keyed_bench();
    let mut verifier = Signing::<4>::new(key(), T0);
    let mut out = [0u8; MAX_FRAME_LEN];
    let mut d = Decoder::default();
    let mut checked = 0;
    for _ in 0..20 {
        b.sim.step();
        while let Some(msg) = b.sim.vehicle.pop() {
            let n = b.sim.vehicle.encode(&msg, &mut b.encoder, &mut out).expect("encodes");
            d.push(&out[..n], |f| {
                assert_eq!(verifier.check(f.raw), Ok(()), "message {}", f.message_id);
                checked += 1;
            });
        }
    }
    assert!(checked > 40, "{checked} frames");
    // A peer that spoke MAVLink 1 still gets MAVLink 2: MAVLink 1 cannot be signed.
    b.encoder.peer_spoke(MavlinkVersion::V1);
    let n = b.sim.vehicle.encode(&fc::link::outbound::Outbound::Heartbeat, &mut b.encoder, &mut out).unwrap();
    assert_eq!(out[0], 0xFD);
    assert_eq!(verifier.check(&out[..n]), Ok(()));
    assert!(b.texts().iter().any(|t| t == "Signing on"), "{:?}", b.texts());
}

#[test]
fn unsigned_badly_signed_and_replayed_arms_leave_the_vehicle_disarmed() {
    let (mut b, mut gcs) = keyed_bench();
    receive(&mut b, &frame(&arm(), MavlinkVersion::V2));
    receive(&mut b, &frame(&arm(), MavlinkVersion::V1));
    let mut stranger = Signing::<4>::new(SigningKey::from_passphrase(b"someone else"), T0 + 1000);
    receive(&mut b, &signed(&arm(), &mut stranger));
    b.run(20, |_| {});
    assert!(!armed(&b) && b.acks(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).is_empty());
    let s = b.sim.vehicle.signing_stats();
    assert_eq!((s.unsigned, s.bad_signature, s.replayed), (2, 1, 0), "{s:?}");

    // A signed disarm captured, the vehicle armed, the capture played again.
    let disarm = signed(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0), &mut gcs);
    receive(&mut b, &disarm);
    receive(&mut b, &signed(&arm(), &mut gcs));
    b.run(1, |_| {});
    assert!(armed(&b), "a signed ARM arms: {:?}", b.texts());
    receive(&mut b, &disarm);
    b.run(5, |_| {});
    assert!(armed(&b), "a replayed DISARM disarmed the vehicle");
    assert_eq!(b.sim.vehicle.signing_stats().replayed, 1);
}

#[test]
fn unsigned_radio_status_passes_and_setup_signing_from_the_network_is_refused() {
    let (mut b, _gcs) = keyed_bench();
    let radio = m::MavMessage::RADIO_STATUS(m::RADIO_STATUS_DATA { rssi: 200, ..Default::default() });
    receive(&mut b, &frame(&radio, MavlinkVersion::V2));
    assert_eq!(b.sim.vehicle.signing_stats().unsigned, 0, "RADIO_STATUS is not signed by radios");

    // Over the network: refused, even correctly signed.
    let other = SigningKey::from_passphrase(b"a network key");
    let mut gcs = Signing::<4>::new(key(), T0 + 10_000_000);
    let mut link = Decoder::default();
    let now = b.sim.time_us();
    b.sim.vehicle.receive_on_channel(&mut link, Channel::Network, now, &signed(&setup_signing(&other, T0), &mut gcs));
    assert_eq!(b.sim.vehicle.signing_stats().setup_refused, 1);
    // The key is still the first: a frame signed with it still passes.
    let mut probe = Signing::<4>::new(key(), T0 + 20_000_000);
    receive(&mut b, &signed(&heartbeat(), &mut probe));
    assert_eq!(b.sim.vehicle.signing_stats().bad_signature, 0);

    // Without a key, the same over the network sets nothing.
    let mut fresh = Bench::new(false);
    let mut link = Decoder::default();
    fresh.sim.vehicle.receive_on(&mut link, 0, &frame(&setup_signing(&key(), T0), MavlinkVersion::V2));
    assert!(!fresh.sim.vehicle.signing());
}

#[test]
fn the_zero_key_with_timestamp_zero_turns_signing_off_and_a_key_is_refused_while_armed() {
    let (mut b, mut gcs) = keyed_bench();
    receive(&mut b, &signed(&arm(), &mut gcs));
    b.run(1, |_| {});
    assert!(armed(&b), "{:?}", b.texts());
    receive(&mut b, &frame(&setup_signing(&SigningKey([0; 32]), 0), MavlinkVersion::V2));
    b.run(1, |_| {});
    assert!(b.sim.vehicle.signing(), "changed while armed");
    assert!(b.texts().iter().any(|t| t.contains("refused: armed")), "{:?}", b.texts());
    receive(&mut b, &signed(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0), &mut gcs));
    b.run(1, |_| {});
    assert!(!armed(&b));

    receive(&mut b, &frame(&setup_signing(&SigningKey([0; 32]), 5), MavlinkVersion::V2));
    assert!(b.sim.vehicle.signing(), "a zero key with a timestamp is not 'off'");
    receive(&mut b, &frame(&setup_signing(&SigningKey([0; 32]), 0), MavlinkVersion::V2));
    assert!(!b.sim.vehicle.signing());
    run_with(&mut b, 10, || frame(&heartbeat(), MavlinkVersion::V2));
    receive(&mut b, &frame(&arm(), MavlinkVersion::V2));
    b.run(1, |_| {});
    assert!(armed(&b), "unsigned commands work again: {:?}", b.texts());
}

#[test]
fn the_key_is_stored_after_the_parameters_and_comes_back_at_boot() {
    let (mut b, mut gcs) = keyed_bench();
    assert!(b.sim.vehicle.store_pending(), "a new key is stored");
    let mut image = [0u8; IMAGE_LEN];
    let n = b.sim.vehicle.take_param_image(&mut image).unwrap();
    assert_eq!(n, IMAGE_LEN);
    let keyed = image;
    let stored_at = b.sim.vehicle.signing_timestamp().unwrap();
    assert!(stored_at >= T0);
    // Old firmware reads the parameters of the new image; the new reads old images.
    assert_eq!(ParamSet::default().decode(&image[..n]), Some(common::param::PARAMS.len()));

    let af = common::airframe::Airframe::quad_plus();
    let mut fw = Firmware::new(&af, &image[..n], VehicleConfig::default());
    assert!(fw.vehicle().signing() && fw.vehicle().signing_timestamp() == Some(stored_at));
    // It refuses unsigned frames and takes signed ones at once.
    fw.receive(0, &frame(&heartbeat(), MavlinkVersion::V2));
    fw.receive(0, &signed(&heartbeat(), &mut gcs));
    let s = fw.vehicle().signing_stats();
    assert_eq!((s.unsigned, s.bad_signature, s.replayed), (1, 0, 0), "{s:?}");

    let plain = ParamSet::default().encode(&mut image).unwrap();
    assert!(!Firmware::new(&af, &image[..plain], VehicleConfig::default()).vehicle().signing());
    let mut damaged = keyed;
    damaged[n - 10] ^= 1;
    assert!(!Firmware::new(&af, &damaged[..n], VehicleConfig::default()).vehicle().signing());
}

#[test]
fn a_disarm_stores_the_timestamp_and_the_clock_moves_it() {
    let (mut b, mut gcs) = keyed_bench();
    let mut image = [0u8; IMAGE_LEN];
    b.sim.vehicle.take_param_image(&mut image).unwrap();
    let t = b.sim.vehicle.signing_timestamp().unwrap();
    b.run(100, |_| {});
    assert!(b.sim.vehicle.signing_timestamp().unwrap() >= t + 100_000, "one second is 100000 units");
    receive(&mut b, &signed(&arm(), &mut gcs));
    b.run(1, |_| {});
    receive(&mut b, &signed(&command(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0), &mut gcs));
    b.run(1, |_| {});
    assert!(!armed(&b) && b.sim.vehicle.store_pending(), "{:?}", b.texts());
}
