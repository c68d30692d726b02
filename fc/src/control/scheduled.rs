//! The gain-scheduled LQR of document 001 for the thrust-vectoring quad:
//! a table of equilibria with their LQR gains (designed on the host, loaded
//! as data), the law `Omega = Omega_0j - K_j (x - x_ref)`, `alpha = alpha_0j`
//! (the tilts go to the servos), and the choice of `j` by the switching
//! index of eq 30.
//!
//! What the document lacks (model.md item 5):
//! - yaw rate in the loop: `x = [p q r phi theta]`, five states, so that `r`
//!   does not drift when yaw is left free;
//! - switching that does not chatter: the best index must beat the active
//!   one by a margin (hysteresis) and stay best for a dwell time before it
//!   takes over. Near a boundary between two cells the plain rule of eq 30
//!   flips with every bit of noise, and every flip steps the tilts.
//!
//! Angles and rates are the document's: body z up, so `phi` is FRD roll,
//! `theta` and `r` are minus FRD pitch and yaw rate.

use super::AttitudeSetpoint;
use common::frame::Euler;

/// The controller's state `[p q r phi theta]` (the document's z-up body
/// frame: `phi` is FRD roll, `theta`, `q` and `r` are minus FRD pitch,
/// pitch rate and yaw rate).
pub fn state_from_frd(rate_frd_rad_s: [f32; 3], e: Euler<f32>) -> [f32; 5] {
    let w = rate_frd_rad_s;
    [w[0], -w[1], -w[2], e.roll_rad, -e.pitch_rad]
}

/// The reference `[0 0 r phi theta]` of an FRD attitude setpoint: roll and
/// pitch angles, yaw rate (this law holds yaw rate, not heading).
pub fn reference_from_frd(sp: &AttitudeSetpoint) -> [f32; 5] {
    [0.0, 0.0, -sp.rate_frd_rad_s[2], sp.euler_rad[0], -sp.euler_rad[1]]
}

/// Most gain sets a vehicle holds.
pub const MAX_SETS: usize = 25;

/// One equilibrium and its gain, `x = [p q r phi theta]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GainSet {
    pub phi0_rad: f32,
    pub theta0_rad: f32,
    pub rotor_speed0_rad_s: [f32; 4],
    pub tilt0_rad: [f32; 4],
    pub k: [[f32; 5]; 4],
}

/// How sets are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Switching {
    /// Eq 30's weight of the reference's distance.
    pub rho2: f32,
    /// A new set must have an index this much lower than the active one.
    pub margin: f32,
    /// ...for this many consecutive samples.
    pub dwell_samples: u32,
}

impl Switching {
    /// The document's rule, as printed: the lowest index at every sample.
    pub const DOCUMENT: Self = Self { rho2: 0.5, margin: 0.0, dwell_samples: 1 };
    /// With hysteresis: 0.05 (about 3 deg) and 0.1 s.
    pub const HYSTERESIS: Self = Self { rho2: 0.5, margin: 0.05, dwell_samples: 10 };
}

/// What one step commands.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScheduledOutput {
    /// Signed (rotors 1, 3 counter-clockwise seen from above).
    pub rotor_speed_rad_s: [f32; 4],
    pub tilt_rad: [f32; 4],
    /// Index of the active set (0-based).
    pub active: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableError {
    Empty,
    TooMany,
    NotFinite,
}

/// The controller.
#[derive(Clone, Copy, Debug)]
pub struct ScheduledLqr {
    sets: [GainSet; MAX_SETS],
    len: usize,
    switching: Switching,
    active: Option<usize>,
    challenger: Option<(usize, u32)>,
    switches: u32,
    rotor_speed_max_rad_s: f32,
    last: ScheduledOutput,
}

fn finite(s: &GainSet) -> bool {
    let mut ok = s.phi0_rad.is_finite() && s.theta0_rad.is_finite();
    for i in 0..4 {
        ok &= s.rotor_speed0_rad_s[i].is_finite() && s.tilt0_rad[i].is_finite();
        ok &= s.k[i].iter().all(|v| v.is_finite());
    }
    ok
}

impl ScheduledLqr {
    pub fn new(table: &[GainSet], switching: Switching, rotor_speed_max_rad_s: f32) -> Result<Self, TableError> {
        if table.is_empty() {
            return Err(TableError::Empty);
        }
        if table.len() > MAX_SETS {
            return Err(TableError::TooMany);
        }
        if !table.iter().all(finite) {
            return Err(TableError::NotFinite);
        }
        let mut sets = [GainSet::default(); MAX_SETS];
        sets[..table.len()].copy_from_slice(table);
        Ok(Self {
            sets,
            len: table.len(),
            switching,
            active: None,
            challenger: None,
            switches: 0,
            rotor_speed_max_rad_s,
            last: ScheduledOutput::default(),
        })
    }

    pub fn sets(&self) -> &[GainSet] {
        &self.sets[..self.len]
    }

    /// The active set (0-based), once a sample has chosen one.
    pub fn active(&self) -> Option<usize> {
        self.active
    }

    /// New switching settings (the active set stays).
    pub fn set_switching(&mut self, switching: Switching) {
        self.switching = switching;
        self.challenger = None;
    }

    /// Forget the active set: the next sample chooses afresh (on arming).
    pub fn reset(&mut self) {
        self.active = None;
        self.challenger = None;
    }

    /// Changes of the active set since the start.
    pub fn switches(&self) -> u32 {
        self.switches
    }

    /// Eq 30 for set `j`: `|x - x0_j| + rho2 |x_ref - x0_j|` over `[p q phi theta]`.
    pub fn index(&self, j: usize, x: &[f32; 5], x_ref: &[f32; 5]) -> f32 {
        let s = &self.sets[j];
        let x0 = [0.0, 0.0, s.phi0_rad, s.theta0_rad];
        let pick = |v: &[f32; 5]| [v[0], v[1], v[3], v[4]];
        let norm = |a: [f32; 4]| libm::sqrtf((0..4).map(|i| (a[i] - x0[i]) * (a[i] - x0[i])).sum::<f32>());
        norm(pick(x)) + self.switching.rho2 * norm(pick(x_ref))
    }

    fn choose(&mut self, x: &[f32; 5], x_ref: &[f32; 5]) -> usize {
        let mut best = 0;
        let mut best_s = f32::INFINITY;
        for j in 0..self.len {
            let s = self.index(j, x, x_ref);
            if s < best_s {
                best = j;
                best_s = s;
            }
        }
        let Some(active) = self.active else {
            self.active = Some(best);
            return best;
        };
        if best == active || best_s >= self.index(active, x, x_ref) - self.switching.margin {
            self.challenger = None;
            return active;
        }
        let held = match self.challenger {
            Some((j, n)) if j == best => n + 1,
            _ => 1,
        };
        if held >= self.switching.dwell_samples {
            self.active = Some(best);
            self.challenger = None;
            self.switches += 1;
            best
        } else {
            self.challenger = Some((best, held));
            active
        }
    }

    /// One sample: `x` and `x_ref` are `[p q r phi theta]`. A non-finite
    /// state repeats the last command.
    pub fn step(&mut self, x: &[f32; 5], x_ref: &[f32; 5]) -> ScheduledOutput {
        if !(x.iter().all(|v| v.is_finite()) && x_ref.iter().all(|v| v.is_finite())) {
            return self.last;
        }
        let j = self.choose(x, x_ref);
        let s = &self.sets[j];
        let lim = self.rotor_speed_max_rad_s;
        let mut w = [0.0f32; 4];
        for i in 0..4 {
            let du: f32 = (0..5).map(|c| s.k[i][c] * (x[c] - x_ref[c])).sum();
            // The spin direction is the propeller's: never through zero.
            let w0 = s.rotor_speed0_rad_s[i];
            w[i] = if w0 >= 0.0 { (w0 - du).clamp(0.0, lim) } else { (w0 - du).clamp(-lim, 0.0) };
        }
        self.last = ScheduledOutput { rotor_speed_rad_s: w, tilt_rad: s.tilt0_rad, active: j };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<GainSet> {
        let d = 45f32.to_radians();
        let mut v = Vec::new();
        for th in [-d, 0.0, d] {
            for ph in [-d, 0.0, d] {
                v.push(GainSet {
                    phi0_rad: ph,
                    theta0_rad: th,
                    rotor_speed0_rad_s: [200.0, -200.0, 200.0, -200.0],
                    ..Default::default()
                });
            }
        }
        v
    }

    #[test]
    fn the_nearest_design_point_is_chosen_first() {
        let mut c = ScheduledLqr::new(&grid(), Switching::DOCUMENT, 500.0).unwrap();
        let x = [0.0, 0.0, 0.0, -0.6, 0.7];
        assert_eq!(c.step(&x, &x).active, 6, "theta 45, phi -45 is set 7 of Table 1");
        let level = [0.0; 5];
        let mut c = ScheduledLqr::new(&grid(), Switching::DOCUMENT, 500.0).unwrap();
        assert_eq!(c.step(&level, &level).active, 4);
    }

    #[test]
    fn on_a_cell_boundary_the_printed_rule_chatters_and_hysteresis_does_not() {
        // Roll noise of +-0.01 rad around the midpoint between phi0 = 0 and 45 deg.
        let mid = 22.5f32.to_radians();
        let run = |sw: Switching| {
            let mut c = ScheduledLqr::new(&grid(), sw, 500.0).unwrap();
            for k in 0..200 {
                let noise = if k % 2 == 0 { 0.01 } else { -0.01 };
                let x = [0.0, 0.0, 0.0, mid + noise, 0.0];
                c.step(&x, &[0.0, 0.0, 0.0, mid, 0.0]);
            }
            c.switches()
        };
        assert!(run(Switching::DOCUMENT) > 100, "the printed rule flips every sample");
        assert_eq!(run(Switching::HYSTERESIS), 0);
        // A real move across the boundary still switches, once.
        let mut c = ScheduledLqr::new(&grid(), Switching::HYSTERESIS, 500.0).unwrap();
        for k in 0..100 {
            let phi = k as f32 * 0.01;
            c.step(&[0.0, 0.0, 0.0, phi, 0.0], &[0.0, 0.0, 0.0, 1.0, 0.0]);
        }
        assert_eq!(c.switches(), 1);
    }

    #[test]
    fn the_switching_index_is_eq_30_over_the_rates_and_angles() {
        let c = ScheduledLqr::new(&grid(), Switching::DOCUMENT, 500.0).unwrap();
        // Set 6: phi0 45 deg, theta0 0. The yaw rate (index 2) does not enter.
        let x = [0.1, -0.2, 7.0, 0.3, 0.2];
        let x_ref = [0.0, 0.0, 0.0, 0.5, 0.0];
        let d = 45f32.to_radians();
        let want = (0.1f32.powi(2) + 0.2f32.powi(2) + (0.3 - d).powi(2) + 0.2f32.powi(2)).sqrt() + 0.5 * (d - 0.5);
        assert!((c.index(5, &x, &x_ref) - want).abs() < 1e-6, "{} vs {want}", c.index(5, &x, &x_ref));
        // At phi 0.5, theta -0.5 set 3 (theta0 -45, phi0 45 deg) is nearest,
        // and a reference at hover pulls the choice back to the level set 5.
        let x = [0.0, 0.0, 0.0, 0.5, -0.5];
        assert!(c.index(2, &x, &x) < c.index(4, &x, &x));
        assert!(c.index(4, &x, &[0.0; 5]) < c.index(2, &x, &[0.0; 5]));
    }

    #[test]
    fn a_set_is_left_only_for_one_better_by_the_margin_for_the_dwell() {
        // Level first (set 5 of Table 1), then held at phi = 22.5 deg + d,
        // where set 6 (phi0 45 deg) is better by 3 d (rho2 = 0.5, x_ref = x).
        let mid = 22.5f32.to_radians();
        let held_at = |d: f32| {
            let mut c = ScheduledLqr::new(&grid(), Switching::HYSTERESIS, 500.0).unwrap();
            assert_eq!(c.step(&[0.0; 5], &[0.0; 5]).active, 4);
            let x = [0.0, 0.0, 0.0, mid + d, 0.0];
            (1..=100).find(|_| c.step(&x, &x).active == 5)
        };
        assert_eq!(held_at(0.01), None, "better by 0.03, within the 0.05 margin: kept");
        assert_eq!(held_at(0.03), Some(10), "better by 0.09: taken after the 10-sample dwell");
    }

    #[test]
    fn speeds_keep_their_sign_and_limit_and_bad_input_repeats_the_last_command() {
        let mut set = grid()[4];
        set.k = [[0.0, 0.0, 0.0, 1000.0, 0.0]; 4];
        let mut c = ScheduledLqr::new(&[set], Switching::HYSTERESIS, 500.0).unwrap();
        let out = c.step(&[0.0, 0.0, 0.0, 1.0, 0.0], &[0.0; 5]);
        assert_eq!(out.rotor_speed_rad_s, [0.0, -500.0, 0.0, -500.0]);
        assert_eq!(c.step(&[f32::NAN, 0.0, 0.0, 0.0, 0.0], &[0.0; 5]), out);
        assert_eq!(ScheduledLqr::new(&[], Switching::HYSTERESIS, 500.0).err(), Some(TableError::Empty));
        set.k[0][0] = f32::INFINITY;
        assert_eq!(ScheduledLqr::new(&[set], Switching::HYSTERESIS, 500.0).err(), Some(TableError::NotFinite));
    }
}
