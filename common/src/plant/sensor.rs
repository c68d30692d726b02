//! MPU-6050 model: white noise from the datasheet noise densities, a constant
//! bias per axis drawn from the seed, full-scale saturation, 16-bit
//! quantisation, and a fixed output data rate (the last sample is held
//! between sample instants, as the chip's registers are).

use crate::frame::Vec3;
use crate::rng::Rng;

const DEG: f64 = core::f64::consts::PI / 180.0;
const G0: f64 = 9.80665;

/// Sensor characteristics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSpec {
    /// Full scale, +-. MPU-6050 FS_SEL=1 (+-500 deg/s): the thesis's rate
    /// range of +-400 deg/s (eq. 3.64) fits.
    pub gyro_range_rad_s: f64,
    /// Full scale, +-. AFS_SEL=2 (+-8 g), assumed.
    pub accel_range_m_s2: f64,
    /// 0.005 deg/s/sqrt(Hz) (datasheet, model.md).
    pub gyro_noise_density_rad_s_rt_hz: f64,
    /// 400 ug/sqrt(Hz) (datasheet, model.md).
    pub accel_noise_density_m_s2_rt_hz: f64,
    /// Standard deviation of the per-axis constant gyro bias (assumed 1 deg/s:
    /// what is left after the chip's factory trim, before estimation).
    pub gyro_bias_sigma_rad_s: f64,
    /// Standard deviation of the per-axis accelerometer bias (assumed 0.05 m/s^2).
    pub accel_bias_sigma_m_s2: f64,
    /// Output data rate (assumed 1 kHz, DLPF on).
    pub sample_rate_hz: f64,
    /// Noise and bias on; off gives ideal (but still quantised) readings.
    pub noisy: bool,
}

impl Default for ImuSpec {
    fn default() -> Self {
        Self {
            gyro_range_rad_s: 500.0 * DEG,
            accel_range_m_s2: 8.0 * G0,
            gyro_noise_density_rad_s_rt_hz: 0.005 * DEG,
            accel_noise_density_m_s2_rt_hz: 400e-6 * G0,
            gyro_bias_sigma_rad_s: 1.0 * DEG,
            accel_bias_sigma_m_s2: 0.05,
            sample_rate_hz: 1000.0,
            noisy: true,
        }
    }
}

/// One reading, in FRD, with the raw register counts it came from.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuSample {
    pub time_s: f64,
    pub gyro_frd_rad_s: Vec3<f64>,
    pub accel_frd_m_s2: Vec3<f64>,
    pub gyro_raw: [i16; 3],
    pub accel_raw: [i16; 3],
}

/// The simulated sensor.
#[derive(Clone, Debug)]
pub struct Mpu6050 {
    spec: ImuSpec,
    rng: Rng,
    gyro_bias_rad_s: Vec3<f64>,
    accel_bias_m_s2: Vec3<f64>,
    next_sample_s: f64,
    latest: ImuSample,
}

/// Counts of a 16-bit signed reading of `value` for a full scale of `range`.
fn quantise(value: f64, range: f64) -> i16 {
    let counts = libm::round(value / range * 32768.0);
    counts.clamp(-32768.0, 32767.0) as i16
}

impl Mpu6050 {
    pub fn new(spec: ImuSpec, rng: Rng) -> Self {
        let mut rng = rng;
        let mut gyro_bias = [0.0; 3];
        let mut accel_bias = [0.0; 3];
        if spec.noisy {
            for i in 0..3 {
                gyro_bias[i] = spec.gyro_bias_sigma_rad_s * rng.gaussian();
                accel_bias[i] = spec.accel_bias_sigma_m_s2 * rng.gaussian();
            }
        }
        Self {
            spec,
            rng,
            gyro_bias_rad_s: gyro_bias,
            accel_bias_m_s2: accel_bias,
            next_sample_s: 0.0,
            latest: ImuSample::default(),
        }
    }

    pub fn spec(&self) -> &ImuSpec {
        &self.spec
    }

    pub fn gyro_bias_rad_s(&self) -> Vec3<f64> {
        self.gyro_bias_rad_s
    }

    /// Offer the true rate and specific force at `time_s`; a new sample is
    /// taken when a sample instant has been reached.
    pub fn update(&mut self, time_s: f64, rate_frd_rad_s: Vec3<f64>, specific_force_frd_m_s2: Vec3<f64>) {
        if time_s + 1e-12 < self.next_sample_s {
            return;
        }
        let period = 1.0 / self.spec.sample_rate_hz;
        self.next_sample_s += period * libm::floor((time_s - self.next_sample_s) / period + 1.0);
        let gyro_sigma = self.spec.gyro_noise_density_rad_s_rt_hz * libm::sqrt(self.spec.sample_rate_hz);
        let accel_sigma = self.spec.accel_noise_density_m_s2_rt_hz * libm::sqrt(self.spec.sample_rate_hz);
        let mut s = ImuSample { time_s, ..ImuSample::default() };
        for i in 0..3 {
            let (mut g, mut a) = (rate_frd_rad_s[i], specific_force_frd_m_s2[i]);
            if self.spec.noisy {
                g += self.gyro_bias_rad_s[i] + gyro_sigma * self.rng.gaussian();
                a += self.accel_bias_m_s2[i] + accel_sigma * self.rng.gaussian();
            }
            s.gyro_raw[i] = quantise(g, self.spec.gyro_range_rad_s);
            s.accel_raw[i] = quantise(a, self.spec.accel_range_m_s2);
            s.gyro_frd_rad_s[i] = s.gyro_raw[i] as f64 * self.spec.gyro_range_rad_s / 32768.0;
            s.accel_frd_m_s2[i] = s.accel_raw[i] as f64 * self.spec.accel_range_m_s2 / 32768.0;
        }
        self.latest = s;
    }

    /// The register contents: the most recent sample.
    pub fn read(&self) -> ImuSample {
        self.latest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_saturate_at_full_scale_and_are_quantised() {
        let spec = ImuSpec { noisy: false, ..ImuSpec::default() };
        let mut imu = Mpu6050::new(spec, Rng::new(1));
        imu.update(0.0, [100.0, 0.001, -100.0], [0.0, 0.0, -9.81]);
        let s = imu.read();
        assert_eq!(s.gyro_raw[0], 32767);
        assert_eq!(s.gyro_raw[2], -32768);
        let lsb = spec.gyro_range_rad_s / 32768.0;
        assert!((s.gyro_frd_rad_s[1] - 0.001).abs() <= lsb / 2.0 + 1e-15);
        assert!((s.accel_frd_m_s2[2] + 9.81).abs() < spec.accel_range_m_s2 / 32768.0);
    }

    #[test]
    fn samples_are_held_between_sample_instants() {
        let spec = ImuSpec { sample_rate_hz: 100.0, ..ImuSpec::default() };
        let mut imu = Mpu6050::new(spec, Rng::new(1));
        imu.update(0.0, [0.0; 3], [0.0; 3]);
        let first = imu.read();
        imu.update(0.005, [1.0; 3], [0.0; 3]);
        assert_eq!(imu.read(), first);
        imu.update(0.010, [1.0; 3], [0.0; 3]);
        assert!(imu.read().gyro_frd_rad_s[0] > 0.9);
    }

    #[test]
    fn noise_matches_the_datasheet_density() {
        let spec = ImuSpec { gyro_bias_sigma_rad_s: 0.0, ..ImuSpec::default() };
        let mut imu = Mpu6050::new(spec, Rng::new(3));
        let n = 20000;
        let mut sq = 0.0;
        for k in 0..n {
            imu.update(k as f64 * 1e-3, [0.0; 3], [0.0; 3]);
            sq += imu.read().gyro_frd_rad_s[0].powi(2);
        }
        let sigma = (sq / n as f64).sqrt();
        let want = spec.gyro_noise_density_rad_s_rt_hz * 1000f64.sqrt();
        // Quantisation (LSB 2.7e-4 rad/s) adds a little variance.
        assert!((sigma / want - 1.0).abs() < 0.1, "sigma {sigma} want {want}");
    }
}
