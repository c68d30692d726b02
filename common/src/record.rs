//! The flight record: one row per control sample, the same for offline
//! flights (`fc-sitl fly`) and for records the ground station takes.
//!
//! CSV columns carry their unit in the name (`roll_rad`, `esc1_us`); angles
//! are radians, as everywhere inside Vetor.

/// One sample of a flight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RecordSample {
    pub time_s: f64,
    /// Roll, pitch, yaw setpoints.
    pub setpoint_rad: [f64; 3],
    /// Measured (estimated) roll, pitch, yaw.
    pub attitude_rad: [f64; 3],
    pub rate_setpoint_frd_rad_s: [f64; 3],
    pub rate_frd_rad_s: [f64; 3],
    /// Control inputs `[U_roll N, U_pitch N, U_yaw N m]` (NaN where unknown).
    pub control: [f64; 3],
    /// Normalised collective thrust setpoint.
    pub thrust: f64,
    pub esc_pulse_us: [f64; 4],
    /// The plant's true roll, pitch, yaw (simulation only; NaN otherwise).
    pub true_attitude_rad: [f64; 3],
    /// The accelerometer's specific force (FRD; about -g on z in hover):
    /// the thrust the rotors make, against what the ESC map says.
    pub accel_frd_m_s2: [f64; 3],
}

/// CSV header, with units.
pub const CSV_HEADER: &str = "time_s,roll_sp_rad,pitch_sp_rad,yaw_sp_rad,roll_rad,pitch_rad,yaw_rad,\
p_sp_rad_s,q_sp_rad_s,r_sp_rad_s,p_rad_s,q_rad_s,r_rad_s,u_roll_n,u_pitch_n,u_yaw_n_m,thrust,\
esc1_us,esc2_us,esc3_us,esc4_us,roll_true_rad,pitch_true_rad,yaw_true_rad,accel_x_m_s2,accel_y_m_s2,accel_z_m_s2";

/// Number of CSV columns.
pub const CSV_COLUMNS: usize = 27;

/// The columns of records written before the accelerometer's (read with it unknown).
#[cfg(feature = "std")]
const CSV_COLUMNS_NO_ACCEL: usize = 24;

impl RecordSample {
    /// The values in [`CSV_HEADER`] order.
    pub fn values(&self) -> [f64; CSV_COLUMNS] {
        let mut v = [0.0; CSV_COLUMNS];
        v[0] = self.time_s;
        v[1..4].copy_from_slice(&self.setpoint_rad);
        v[4..7].copy_from_slice(&self.attitude_rad);
        v[7..10].copy_from_slice(&self.rate_setpoint_frd_rad_s);
        v[10..13].copy_from_slice(&self.rate_frd_rad_s);
        v[13..16].copy_from_slice(&self.control);
        v[16] = self.thrust;
        v[17..21].copy_from_slice(&self.esc_pulse_us);
        v[21..24].copy_from_slice(&self.true_attitude_rad);
        v[24..27].copy_from_slice(&self.accel_frd_m_s2);
        v
    }

    pub fn from_values(v: &[f64; CSV_COLUMNS]) -> Self {
        let a3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
        Self {
            time_s: v[0],
            setpoint_rad: a3(1),
            attitude_rad: a3(4),
            rate_setpoint_frd_rad_s: a3(7),
            rate_frd_rad_s: a3(10),
            control: a3(13),
            thrust: v[16],
            esc_pulse_us: [v[17], v[18], v[19], v[20]],
            true_attitude_rad: a3(21),
            accel_frd_m_s2: a3(24),
        }
    }
}

/// Write samples as CSV text (header first).
#[cfg(feature = "std")]
pub fn to_csv(samples: &[RecordSample]) -> String {
    let header: Vec<&str> = CSV_HEADER.split(',').collect();
    let mut t = crate::csv::Csv::new(&header);
    for r in samples {
        t.row(r.values().iter().map(|&x| crate::csv::Num(x, None)));
    }
    t.finish()
}

/// Read CSV text written by [`to_csv`].
#[cfg(feature = "std")]
pub fn from_csv(text: &str) -> Result<Vec<RecordSample>, String> {
    let mut lines = text.lines();
    let columns = match lines.next() {
        Some(h) if h.trim() == CSV_HEADER => CSV_COLUMNS,
        Some(h) if CSV_HEADER.split(',').take(CSV_COLUMNS_NO_ACCEL).eq(h.trim().split(',')) => CSV_COLUMNS_NO_ACCEL,
        Some(h) => return Err(format!("unexpected CSV header: {h}")),
        None => return Err("empty record".into()),
    };
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        let mut v = [f64::NAN; CSV_COLUMNS];
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != columns {
            return Err(format!("line {}: {} columns, expected {columns}", n + 2, cells.len()));
        }
        for (i, c) in cells.iter().enumerate() {
            if !c.is_empty() {
                v[i] = c.parse().map_err(|e| format!("line {}, column {}: {e}", n + 2, i + 1))?;
            }
        }
        out.push(RecordSample::from_values(&v));
    }
    Ok(out)
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_with_unknown_cells() {
        let mut s = RecordSample { time_s: 0.01, thrust: 0.3, ..RecordSample::default() };
        s.attitude_rad = [0.1, -0.2, 0.3];
        s.control = [f64::NAN, 1.0, 2.0];
        let text = to_csv(&[s, s]);
        assert!(text.starts_with("time_s,roll_sp_rad"));
        let back = from_csv(&text).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].attitude_rad, s.attitude_rad);
        assert!(back[0].control[0].is_nan());
        assert!(from_csv("a,b\n").is_err());
        // A record from before the accelerometer's columns reads with it unknown.
        let old: String = text
            .lines()
            .map(|l| l.split(',').take(CSV_COLUMNS_NO_ACCEL).collect::<Vec<_>>().join(",") + "\n")
            .collect();
        let back = from_csv(&old).unwrap();
        assert_eq!(back[1].attitude_rad, s.attitude_rad);
        assert!(back[1].accel_frd_m_s2.iter().all(|a| a.is_nan()));
    }
}
