//! The LiPo pack as both sides need it: its open-circuit voltage against
//! the charge left (the SITL pack discharges along it; the vehicle reads
//! the charge left from it), and the current the rotors draw for their
//! thrust (momentum theory: the power of a rotor grows as its thrust to the
//! 3/2).

/// Open-circuit voltage of one LiPo cell [V] against the charge left
/// (0..1), a typical discharge curve at rest.
const OCV_CELL_V: [(f32, f32); 8] =
    [(0.0, 3.30), (0.05, 3.55), (0.10, 3.65), (0.30, 3.75), (0.55, 3.85), (0.75, 3.98), (0.90, 4.10), (1.0, 4.20)];

/// One cell's open-circuit voltage at charge `soc` (clamped to 0..1).
pub fn cell_voltage(soc: f32) -> f32 {
    let s = soc.clamp(0.0, 1.0);
    for w in OCV_CELL_V.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if s <= s1 {
            return v0 + (v1 - v0) * (s - s0) / (s1 - s0);
        }
    }
    OCV_CELL_V[OCV_CELL_V.len() - 1].1
}

/// The charge left (0..1) at one cell's open-circuit voltage (the inverse
/// of [`cell_voltage`], clamped; NaN stays NaN).
pub fn charge_left(cell_v: f32) -> f32 {
    if cell_v.is_nan() {
        return f32::NAN;
    }
    for w in OCV_CELL_V.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if cell_v <= v1 {
            return if cell_v <= v0 { s0 } else { s0 + (s1 - s0) * (cell_v - v0) / (v1 - v0) };
        }
    }
    1.0
}

/// The current the rotors draw [A] for their thrusts [N]: `k` times the sum
/// of each thrust to the 3/2 (`k` = 1 / (efficiency x voltage x
/// sqrt(2 rho A)), about 0.35 A/N^1.5 for 11 inch rotors on 4S).
pub fn rotor_current_a(k_a_per_n15: f32, rotor_thrust_n: &[f32; 4]) -> f32 {
    k_a_per_n15 * rotor_thrust_n.iter().map(|t| t.max(0.0) * libm::sqrtf(t.max(0.0))).sum::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_reads_back_and_a_hovering_quad_draws_about_nine_amps() {
        for s in [0.0, 0.03, 0.2, 0.5, 0.8, 1.0] {
            assert!((charge_left(cell_voltage(s)) - s).abs() < 1e-5, "{s}");
        }
        assert_eq!((cell_voltage(-1.0), cell_voltage(2.0)), (3.30, 4.20));
        assert_eq!((charge_left(3.0), charge_left(4.5)), (0.0, 1.0));
        // 1.39 kg on four rotors.
        let i = rotor_current_a(0.35, &[3.41; 4]);
        assert!((8.0..10.0).contains(&i), "{i}");
    }
}
