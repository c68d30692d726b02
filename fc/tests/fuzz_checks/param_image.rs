//! `ParamSet::decode`, the parameter image loader.
//!
//! Input: a mode byte. Even: the rest is the image as stored. Odd: the
//! harness builds an image with a good CRC (so the fuzzer gets past it) from
//! a count and records, each a known name (or 16 raw bytes) and a value
//! (special floats, the range's edges, or raw bits), then optionally a
//! stored signing key with a good CRC. Checked: no panic; on
//! `Some(applied)` every value is finite, in its range and of its type, and
//! `applied` is at most the record count, and what was loaded stores and
//! loads back the same; on `None` nothing changed. Then the firmware boots
//! from the image (`Firmware::new`, the signing key after the parameters
//! included): no panic, and it flies the loaded parameters or the defaults,
//! in range and consistent.

use super::{Bytes, SPECIAL_F32};
use common::airframe::Airframe;
use common::param::{PARAMS, ParamSet, ParamType, ParamValue, check_consistency, crc32};
use common::signing::{self, SigningKey};
use fc::firmware::{Firmware, ParamOrigin};

pub fn check(data: &[u8]) {
    let mut b = Bytes::new(data);
    let image = if b.u8() & 1 == 0 { b.rest().to_vec() } else { build(&mut b) };
    let loaded = load_and_check(&image);
    // Booting designs the controllers (a fraction of a millisecond): only
    // from images that load; the rest boot on the defaults (unit tested).
    // Known while open (VETOR_FUZZ_KNOWN=dot-overflow): designing the LQR
    // laws can overflow in `common::dot` (debug builds panic).
    let lqr = matches!(loaded.i32(common::param::CTRL_TYPE), 1 | 2);
    if ParamSet::image_len(&image).is_some() && !(lqr && super::known("dot-overflow")) {
        boot(&image, &loaded);
    }
}

/// The firmware booting from `image` (the "+" quad): the parameters it
/// flies are the loaded ones, or the defaults after a bad image or one
/// whose design fails; in range and consistent either way.
pub fn boot(image: &[u8], loaded: &ParamSet) {
    let fw = Firmware::new(&Airframe::quad_plus(), image, Default::default());
    let params = fw.vehicle().params();
    check_set(params);
    if let Err(e) = check_consistency(params) {
        panic!("booted on inconsistent parameters: {e}");
    }
    match fw.param_origin() {
        ParamOrigin::Stored => assert_eq!(params, loaded, "booted on other parameters than the image's"),
        ParamOrigin::Defaults => assert!(image.is_empty(), "an image of {} bytes booted as none", image.len()),
        ParamOrigin::DefaultsAfterBadImage => assert_eq!(params, &ParamSet::default()),
    }
}

/// Decode `image` over the defaults and check the result; returns the set.
pub fn load_and_check(image: &[u8]) -> ParamSet {
    let mut ps = ParamSet::default();
    let Some(applied) = ps.decode(image) else {
        assert_eq!(ps, ParamSet::default(), "a refused image changed values");
        return ps;
    };
    let count = u32::from_le_bytes(image[4..8].try_into().unwrap()) as usize;
    assert!(applied <= count, "{applied} applied from {count} records");
    check_set(&ps);
    let mut buf = [0u8; ParamSet::encoded_len()];
    let n = ps.encode(&mut buf).expect("the buffer holds an image");
    let mut back = ParamSet::default();
    assert_eq!(back.decode(&buf[..n]), Some(PARAMS.len()), "a stored set does not load back whole");
    assert_eq!(back, ps, "store and load changed values");
    ps
}

/// Every value finite, in range and of its declared type.
pub fn check_set(ps: &ParamSet) {
    for (i, meta) in PARAMS.iter().enumerate() {
        let v = ps.get(common::param::ParamId(i));
        match (meta.ty, v) {
            (ParamType::Real32, ParamValue::Real(_)) | (ParamType::Int32, ParamValue::Int(_)) => {}
            _ => panic!("{}: {v:?} is not of type {:?}", meta.name, meta.ty),
        }
        let x = v.as_f32();
        assert!(
            x.is_finite() && x >= meta.min && x <= meta.max,
            "{} = {x} outside [{}, {}]",
            meta.name,
            meta.min,
            meta.max
        );
    }
}

/// An image with a good CRC from fuzz input.
fn build(b: &mut Bytes<'_>) -> Vec<u8> {
    let count = b.u8() as usize % 64;
    // The count field may claim another number of records than follow.
    let claimed = if b.u8() & 0x80 == 0 { count as u32 } else { b.u32() };
    let mut out = b"VTP1".to_vec();
    out.extend_from_slice(&claimed.to_le_bytes());
    for _ in 0..count {
        let k = b.u8() as usize;
        let (name, meta) = match PARAMS.get(k % (PARAMS.len() + 1)) {
            Some(meta) => {
                let mut name = [0u8; 16];
                name[..meta.name.len()].copy_from_slice(meta.name.as_bytes());
                (name, Some(meta))
            }
            None => (b.take(16).try_into().unwrap_or([0; 16]), None),
        };
        let value: u32 = match (b.u8() % 8, meta) {
            (0, _) => b.pick(&SPECIAL_F32, Bytes::f32).to_bits(),
            (1, Some(m)) => edge(m.min, b.u8(), m.ty),
            (2, Some(m)) => edge(m.max, b.u8(), m.ty),
            (3, Some(m)) => encode_value(m.default, m.ty),
            (4, Some(m)) => encode_value(m.min + (m.max - m.min) * (b.u8() as f32 / 255.0), m.ty),
            _ => b.u32(),
        };
        out.extend_from_slice(&name);
        out.extend_from_slice(&value.to_le_bytes());
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    // The signing key stored after the parameters, as the vehicle writes it.
    if b.u8() & 1 != 0 {
        let key = SigningKey(core::array::from_fn(|_| b.u8()));
        let timestamp = u64::from(b.u32()) | u64::from(b.u32()) << 32;
        let mut stored = [0u8; signing::STORED_LEN];
        let n = signing::store(&key, timestamp, &mut stored).expect("STORED_LEN holds a key");
        out.extend_from_slice(&stored[..n]);
    }
    // Bytes after it, if the fuzzer wants them.
    out.extend_from_slice(b.rest());
    out
}

/// The value's bits as stored for its type.
fn encode_value(v: f32, ty: ParamType) -> u32 {
    match ty {
        ParamType::Real32 => v.to_bits(),
        ParamType::Int32 => v as i32 as u32,
    }
}

/// A value a few ulps (or integers) either side of a range edge.
fn edge(at: f32, k: u8, ty: ParamType) -> u32 {
    let d = (k % 7) as i32 - 3;
    match ty {
        ParamType::Real32 => {
            let bits = at.to_bits() as i32;
            let step = if at < 0.0 { -d } else { d };
            bits.wrapping_add(step) as u32
        }
        ParamType::Int32 => (at as i32).wrapping_add(d) as u32,
    }
}
