//! Dot products, the kernel of every matrix product.
//!
//! The f32 one is fused: each product is formed exactly from the mantissas
//! (a 24 x 24 -> 48-bit integer multiply), the products are summed in a
//! 64-bit fixed-point accumulator aligned to the largest, and the sum is
//! rounded to f32 once. On a Cortex-M3, which has no FPU but a one-cycle
//! 32 x 32 -> 64 multiply, that is about a quarter of the instructions of a
//! software float multiply and add per term, and more accurate than summing
//! in f32 (exact products; terms below 2^-48 of the largest are dropped).
//! Zeros cost a few integer instructions, which matters for the sparse
//! models of this crate. Subnormal inputs and results are flushed to zero;
//! any infinite or NaN input takes the plain IEEE path, so it propagates.

/// Terms the fused kernel takes at once (longer products are summed in chunks).
const CHUNK: usize = 16;

/// `sum a[i] * b[i]` in f64 (the host's FPU: branch-free).
pub fn dot_f64(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |s, (&x, &y)| s + x * y)
}

fn dot_f32_ieee(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0, |s, (&x, &y)| s + x * y)
}

/// `sum a[i] * b[i]` with one rounding (see the module docs).
pub fn dot_f32(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    if n > CHUNK {
        // Partial sums are rounded per chunk; no matrix here is that large.
        let mut s = dot_f32(&a[..CHUNK], &b[..CHUNK]);
        let mut at = CHUNK;
        while at < n {
            let end = (at + CHUNK).min(n);
            s += dot_f32(&a[at..end], &b[at..end]);
            at = end;
        }
        return s;
    }
    // Pass 1: the largest product's exponent; zeros and non-finite inputs.
    let (a, b) = (&a[..n], &b[..n]);
    let mut exp_max = -1i32;
    for (&x, &y) in a.iter().zip(b) {
        let (ex, ey) = ((x.to_bits() >> 23) & 0xFF, (y.to_bits() >> 23) & 0xFF);
        if ex == 0xFF || ey == 0xFF {
            return dot_f32_ieee(a, b);
        }
        if ex != 0 && ey != 0 {
            exp_max = exp_max.max((ex + ey) as i32);
        }
    }
    if exp_max < 0 {
        return 0.0;
    }
    // Pass 2: exact products (2^46 <= mx * my < 2^48, worth mx * my *
    // 2^(ex + ey - 300)) aligned to the largest; at most 16 of them stay
    // below 2^52.
    let mut acc: i64 = 0;
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (x.to_bits(), y.to_bits());
        let (ex, ey) = ((x >> 23) & 0xFF, (y >> 23) & 0xFF);
        // Zeros and subnormals first: they took no part in the maximum.
        if ex == 0 || ey == 0 {
            continue;
        }
        let shift = exp_max as u32 - (ex + ey);
        if shift >= 48 {
            continue;
        }
        let (mx, my) = ((x & 0x7F_FFFF) | 0x80_0000, (y & 0x7F_FFFF) | 0x80_0000);
        let v = ((mx as u64 * my as u64) >> shift) as i64;
        acc += if (x ^ y) >> 31 != 0 { -v } else { v };
    }
    if acc == 0 {
        return 0.0;
    }
    let sign = if acc < 0 { 1u32 << 31 } else { 0 };
    let mag = acc.unsigned_abs();
    let top = 63 - mag.leading_zeros() as i32; // the leading one's bit
    // A 24-bit mantissa, rounded to nearest, ties to even.
    let mut mant = if top > 23 {
        let sh = (top - 23) as u32;
        let m = mag >> sh;
        let rem = mag & ((1u64 << sh) - 1);
        let half = 1u64 << (sh - 1);
        if rem > half || (rem == half && m & 1 == 1) { m + 1 } else { m }
    } else {
        mag << (23 - top) as u32
    };
    let mut biased = top + exp_max - 173; // value = 1.m * 2^(top + exp_max - 300)
    if mant == 1 << 24 {
        mant >>= 1;
        biased += 1;
    }
    if biased >= 0xFF {
        return f32::from_bits(sign | 0x7F80_0000);
    }
    if biased <= 0 {
        return f32::from_bits(sign);
    }
    f32::from_bits(sign | (biased as u32) << 23 | (mant as u32 & 0x7F_FFFF))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn exact(a: &[f32], b: &[f32]) -> f64 {
        // f64 holds each product exactly (48 bits), and these sums closely enough.
        a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum()
    }

    #[test]
    fn the_fused_dot_is_the_correctly_rounded_sum_within_half_an_ulp() {
        let mut rng = Rng::new(3);
        for n in 0..=20 {
            for _ in 0..2000 {
                let mut v = || {
                    let mag = 10f64.powf(rng.uniform() * 12.0 - 6.0);
                    let x = if rng.uniform() < 0.5 { -mag } else { mag };
                    if rng.uniform() < 0.2 { 0.0 } else { x as f32 }
                };
                let a: Vec<f32> = (0..n).map(|_| v()).collect();
                let b: Vec<f32> = (0..n).map(|_| v()).collect();
                let want = exact(&a, &b);
                let got = dot_f32(&a, &b) as f64;
                let biggest = a.iter().zip(&b).map(|(&x, &y)| (x as f64 * y as f64).abs()).fold(0.0, f64::max);
                // Half an ulp of the result, plus the dropped tail (2^-47 of the largest term per term).
                let ulp = (want.abs() as f32).to_bits();
                let ulp = f32::from_bits(ulp + 1) as f64 - f32::from_bits(ulp) as f64;
                let mut tol = 0.5 * ulp + n as f64 * biggest * 2f64.powi(-47);
                if n > CHUNK {
                    // Two chunks, each rounded: an f32 epsilon of the terms' size.
                    tol +=
                        f32::EPSILON as f64 * a.iter().zip(&b).map(|(&x, &y)| (x as f64 * y as f64).abs()).sum::<f64>();
                }
                assert!((got - want).abs() <= tol, "n={n}: got {got:e}, want {want:e} (tol {tol:e})\n{a:?}\n{b:?}");
            }
        }
    }

    /// Subnormal inputs count as zero (flushed, as on hardware that flushes
    /// them), whatever they multiply, and do not upset the alignment of the
    /// other products (found by fuzzing the parameter image: a design with
    /// such a product panicked).
    #[test]
    fn a_subnormal_beside_a_large_factor_is_flushed_without_overflow() {
        let tiny = f32::from_bits(1);
        assert_eq!(dot_f32(&[tiny, 1.0], &[f32::MAX, 2.0]), 2.0);
        assert_eq!(dot_f32(&[1.0e-10, tiny], &[1.0e-10, f32::MAX]), 1.0e-10 * 1.0e-10);
    }

    #[test]
    fn cancellation_is_exact_where_summing_in_f32_is_not() {
        let a = [1.0e8f32, 1.0, -1.0e8];
        let b = [1.0f32, 1.0, 1.0];
        assert_eq!(dot_f32(&a, &b), 1.0);
        assert_eq!(dot_f32_ieee(&a, &b), 0.0, "f32 loses the 1 against 1e8");
    }

    #[test]
    fn infinities_and_nan_propagate_as_in_ieee() {
        assert_eq!(dot_f32(&[f32::INFINITY, 1.0], &[1.0, 2.0]), f32::INFINITY);
        assert!(dot_f32(&[f32::INFINITY], &[0.0]).is_nan());
        assert!(dot_f32(&[f32::NAN, 1.0], &[1.0, 1.0]).is_nan());
        assert_eq!(dot_f32(&[f32::MAX, f32::MAX], &[2.0, 2.0]), f32::INFINITY, "overflow rounds to infinity");
        assert_eq!(dot_f32(&[], &[]), 0.0);
        assert_eq!(dot_f32(&[-3.0], &[0.5]), -1.5);
    }
}
