//! `fc-sitl sweep`: Monte-Carlo flights over model error. Each flight's
//! plant is drawn from the ranges given (inertia, mass, thrust and drag
//! coefficients, motor lag, IMU delay) while the controller is designed on
//! the nominal airframe, as on a real vehicle whose constants are assumed;
//! the flights run on every core. Out: the success rate (stable, and within
//! 1 deg of the setpoint on every axis at the end), percentiles of the step
//! metrics, every draw as CSV, a histogram of the settling times, and the
//! worst draw as an airframe file that `fc-sitl fly --plant-airframe`
//! replays.

use super::fly::{controller_index, fly_model_error, params_with};
use super::scenario::Scenario;
use common::airframe::Airframe;
use common::param::{self, ParamSet};
use common::rng::Rng;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Height the sweep's flights start at [m]: 10 s at 20 % thrust error falls 100 m.
pub const SWEEP_ALTITUDE_M: f64 = 1000.0;

/// Options of `fc-sitl sweep`.
#[derive(Clone, Debug, clap::Args)]
pub struct SweepArgs {
    /// The nominal airframe the controller is designed on.
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    #[arg(long, default_value = "pole-placement")]
    pub controller: String,
    /// Flights.
    #[arg(long, default_value_t = 100)]
    pub n: usize,
    /// The flight (default: the 20 deg attitude recovery, which ends level:
    /// a held tilt accelerates the vehicle sideways for as long as it lasts).
    #[arg(long, default_value = "initial-attitude")]
    pub scenario: String,
    /// Each principal inertia drawn within +- this fraction of nominal.
    #[arg(long, default_value_t = 0.3)]
    pub inertia: f64,
    /// Mass within +- this fraction.
    #[arg(long, default_value_t = 0.2)]
    pub mass: f64,
    /// Rotor thrust coefficient within +- this fraction.
    #[arg(long, default_value_t = 0.2)]
    pub thrust: f64,
    /// Rotor drag coefficient within +- this fraction.
    #[arg(long, default_value_t = 0.2)]
    pub drag: f64,
    /// Motor time constant range [s]: LO,HI.
    #[arg(long, value_delimiter = ',', default_values_t = [0.01, 0.06])]
    pub motor_lag: Vec<f64>,
    /// IMU delay range [s]: LO,HI (at most one sample).
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.01])]
    pub imu_delay: Vec<f64>,
    /// The draws' seed (the same seed, the same draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Extra vehicle parameters, NAME=VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Where sweep.csv, sweep.png and worst.toml go.
    #[arg(long)]
    pub out: PathBuf,
    /// Threads (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

/// The model error of one flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    pub plant: Airframe,
    pub imu_delay_s: f64,
}

/// One flight's outcome.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    pub draw: Draw,
    pub success: bool,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: Option<f64>,
    pub settling_time_s: Option<f64>,
    /// Largest |true attitude - setpoint| over the axes at the last sample [rad].
    pub final_error_rad: f64,
}

/// The ranges draws are taken from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ranges {
    pub inertia: f64,
    pub mass: f64,
    pub thrust: f64,
    pub drag: f64,
    pub motor_lag_s: [f64; 2],
    pub imu_delay_s: [f64; 2],
}

impl Ranges {
    fn check(&self, sample_time_s: f64) -> Result<(), String> {
        let frac = [self.inertia, self.mass, self.thrust, self.drag];
        if !frac.iter().all(|f| f.is_finite() && (0.0..0.9).contains(f)) {
            return Err("--inertia, --mass, --thrust and --drag are fractions within 0..0.9".into());
        }
        let [lo, hi] = self.motor_lag_s;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi && hi <= 1.0) {
            return Err("--motor-lag LO,HI: 0 < LO <= HI <= 1 s".into());
        }
        let [lo, hi] = self.imu_delay_s;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= sample_time_s + 1e-12) {
            return Err(format!("--imu-delay LO,HI: 0 <= LO <= HI <= {sample_time_s} s (one sample)"));
        }
        Ok(())
    }
}

/// Draw `i` of the sweep seeded `seed`: each flight its own stream, so a
/// draw does not depend on how the flights are shared among threads.
pub fn draw(nominal: &Airframe, r: &Ranges, seed: u64, i: usize) -> Draw {
    let mut rng = Rng::stream(seed, 1000 + i as u64);
    let mut within = |frac: f64| 1.0 + frac * (2.0 * rng.uniform() - 1.0);
    let mut plant = *nominal;
    for j in 0..3 {
        plant.inertia_kg_m2[j] *= within(r.inertia);
    }
    plant.mass_kg *= within(r.mass);
    plant.thrust_coeff_n_s2_rad2 *= within(r.thrust);
    plant.drag_coeff_n_m_s2_rad2 *= within(r.drag);
    let mut between = |[lo, hi]: [f64; 2]| lo + (hi - lo) * rng.uniform();
    plant.motor_time_constant_s = between(r.motor_lag_s);
    Draw { plant, imu_delay_s: between(r.imu_delay_s) }
}

/// Fly one draw.
pub fn fly_draw(nominal: &Airframe, scenario: &Scenario, params: &ParamSet, d: Draw) -> Outcome {
    let axis = scenario.step_axis().ok().flatten().unwrap_or(0);
    let flight = fly_model_error(*nominal, d.plant, scenario, params.clone(), d.imu_delay_s);
    let failed = Outcome {
        draw: d,
        success: false,
        rise_time_s: None,
        overshoot_pct: None,
        settling_time_s: None,
        final_error_rad: f64::INFINITY,
    };
    let Ok(f) = flight else { return failed };
    let Some(last) = f.samples.last() else { return failed };
    let stable = f.samples.iter().all(|s| s.true_attitude_rad.iter().all(|a| a.is_finite()));
    let final_error_rad = (0..3)
        .map(|j| common::frame::wrap_pi(last.true_attitude_rad[j] - last.setpoint_rad[j]).abs())
        .fold(0.0, f64::max);
    let m = f.metrics[axis];
    Outcome {
        draw: d,
        success: stable && final_error_rad < 1f64.to_radians(),
        rise_time_s: m.rise_time_s,
        overshoot_pct: m.overshoot_pct,
        settling_time_s: m.settling_time_s,
        final_error_rad: if stable { final_error_rad } else { f64::INFINITY },
    }
}

/// Fly `n` draws on `jobs` threads; `tick` after each flight.
pub fn sweep(
    nominal: &Airframe,
    scenario: &Scenario,
    params: &ParamSet,
    r: &Ranges,
    (seed, n, jobs): (u64, usize, usize),
    tick: &(dyn Fn() + Sync),
) -> Vec<Outcome> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; n]);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        return;
                    }
                    let o = fly_draw(nominal, scenario, params, draw(nominal, r, seed, i));
                    out.lock().expect("sweep results")[i] = Some(o);
                    tick();
                }
            });
        }
    });
    out.into_inner().expect("sweep results").into_iter().flatten().collect()
}

/// The `p`-th percentile (0..100) of `v`, by nearest rank; `None` if empty.
pub fn percentile(v: &[f64], p: f64) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let k = ((p / 100.0) * s.len() as f64).ceil().max(1.0) as usize - 1;
    Some(s[k.min(s.len() - 1)])
}

/// The worst draw: the failed one furthest from its setpoint, or, if none
/// failed, the one slowest to settle.
pub fn worst(outcomes: &[Outcome]) -> Option<&Outcome> {
    let failed = outcomes.iter().filter(|o| !o.success).max_by(|a, b| a.final_error_rad.total_cmp(&b.final_error_rad));
    failed.or_else(|| {
        outcomes.iter().max_by(|a, b| {
            let s = |o: &Outcome| o.settling_time_s.unwrap_or(f64::INFINITY);
            s(a).total_cmp(&s(b))
        })
    })
}

fn to_csv(outcomes: &[Outcome]) -> String {
    let header = [
        "index",
        "success",
        "ixx_kg_m2",
        "iyy_kg_m2",
        "izz_kg_m2",
        "mass_kg",
        "thrust_coeff",
        "drag_coeff",
        "motor_lag_s",
        "imu_delay_s",
        "rise_time_s",
        "overshoot_pct",
        "settling_time_s",
        "final_error_deg",
    ];
    let mut t = common::csv::Csv::new(&header);
    for (i, o) in outcomes.iter().enumerate() {
        let p = &o.draw.plant;
        let n = |v: f64| common::csv::Num(v, None);
        let opt = |v: Option<f64>| common::csv::Num(v.unwrap_or(f64::NAN), None);
        t.row([
            n(i as f64),
            n(if o.success { 1.0 } else { 0.0 }),
            n(p.inertia_kg_m2[0]),
            n(p.inertia_kg_m2[1]),
            n(p.inertia_kg_m2[2]),
            n(p.mass_kg),
            n(p.thrust_coeff_n_s2_rad2),
            n(p.drag_coeff_n_m_s2_rad2),
            n(p.motor_time_constant_s),
            n(o.draw.imu_delay_s),
            opt(o.rise_time_s),
            opt(o.overshoot_pct),
            opt(o.settling_time_s),
            n(o.final_error_rad.to_degrees()),
        ]);
    }
    t.finish()
}

fn histogram(outcomes: &[Outcome], title: &str, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    super::figure::register_font();
    const W: u32 = 960;
    const H: u32 = 540;
    let settled: Vec<f64> = outcomes.iter().filter(|o| o.success).filter_map(|o| o.settling_time_s).collect();
    let hi = settled.iter().copied().fold(0.5f64, f64::max) * 1.05;
    const BINS: usize = 30;
    let width = hi / BINS as f64;
    let mut counts = [0u32; BINS];
    for s in &settled {
        counts[((s / width) as usize).min(BINS - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let mut buf = vec![255u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..hi, 0u32..top + top / 10 + 1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("2 % settling time, roll [s] (successful flights)")
            .y_desc("flights")
            .draw()
            .map_err(|e| e.to_string())?;
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                let x0 = i as f64 * width;
                Rectangle::new([(x0, 0), (x0 + width * 0.9, c)], blue.filled())
            }))
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    super::figure::write_png(path, &buf, W, H)
}

pub fn run(args: &SweepArgs) -> Result<String, String> {
    let nominal = Airframe::load(&args.airframe).map_err(|e| e.to_string())?;
    let mut scenario = Scenario::load(&args.scenario)?;
    // High up: a thrust or mass error moves the vehicle vertically (these
    // flights hold thrust, not height), and the ground must not end a flight.
    scenario.altitude_m = scenario.altitude_m.max(SWEEP_ALTITUDE_M);
    let (two, two_d) = (args.motor_lag.as_slice(), args.imu_delay.as_slice());
    let (&[lag_lo, lag_hi], &[d_lo, d_hi]) = (two, two_d) else {
        return Err("--motor-lag and --imu-delay take two values: LO,HI".into());
    };
    let ranges = Ranges {
        inertia: args.inertia,
        mass: args.mass,
        thrust: args.thrust,
        drag: args.drag,
        motor_lag_s: [lag_lo, lag_hi],
        imu_delay_s: [d_lo, d_hi],
    };
    ranges.check(nominal.sample_time_s)?;
    if !(1..=1_000_000).contains(&args.n) {
        return Err("--n must be 1..=1000000".into());
    }
    let mut base = ParamSet::default();
    base.set(param::CTRL_TYPE, controller_index(&args.controller)? as f32).map_err(|e| e.to_string())?;
    let params = params_with(&args.params, base)?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = indicatif::ProgressBar::new(args.n as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} flights").map_err(|e| e.to_string())?);
    let t0 = std::time::Instant::now();
    let outcomes = sweep(&nominal, &scenario, &params, &ranges, (args.seed, args.n, jobs), &|| bar.inc(1));
    let wall_s = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let flown_s = args.n as f64 * scenario.samples as f64 * nominal.sample_time_s;
    let successes = outcomes.iter().filter(|o| o.success).count();
    let rate = successes as f64 / outcomes.len().max(1) as f64;
    let ok: Vec<&Outcome> = outcomes.iter().filter(|o| o.success).collect();
    let pick = |f: fn(&Outcome) -> Option<f64>| ok.iter().filter_map(|o| f(o)).collect::<Vec<f64>>();
    let metrics: [(&str, Vec<f64>); 3] = [
        ("rise_time_s", pick(|o| o.rise_time_s)),
        ("overshoot_pct", pick(|o| o.overshoot_pct)),
        ("settling_time_s", pick(|o| o.settling_time_s)),
    ];
    super::fly::write_atomic(&args.out.join("sweep.csv"), to_csv(&outcomes))?;
    let title =
        format!("{} on {}: {:.1} % of {} flights succeed", args.controller, args.airframe, 100.0 * rate, args.n);
    histogram(&outcomes, &title, &args.out.join("sweep.png"))?;
    let worst = worst(&outcomes).copied();
    if let Some(w) = &worst {
        let (worst_path, scenario_path) = (args.out.join("worst.toml"), args.out.join("scenario.toml"));
        let toml = format!(
            "# The worst draw of `fc-sitl sweep --controller {} --seed {}`: replay with\n\
             # fc-sitl fly --controller {} --scenario {} --plant-airframe {} --imu-delay {}\n{}",
            args.controller,
            args.seed,
            args.controller,
            scenario_path.display(),
            worst_path.display(),
            w.draw.imu_delay_s,
            w.draw.plant.to_toml()
        );
        super::fly::write_atomic(&worst_path, toml)?;
        super::fly::write_atomic(&scenario_path, scenario.to_toml())?;
    }
    let pct = |v: &[f64]| [5.0, 50.0, 95.0].map(|p| percentile(v, p));
    if args.json {
        let m: serde_json::Map<String, serde_json::Value> = metrics
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!({"p5": pct(v)[0], "p50": pct(v)[1], "p95": pct(v)[2]})))
            .collect();
        let v = serde_json::json!({
            "controller": args.controller, "airframe": args.airframe, "scenario": scenario.name, "flights": args.n,
            "seed": args.seed, "successes": successes, "success_rate": rate, "percentiles": m,
            "worst": worst.map(|w| serde_json::json!({"final_error_deg": w.final_error_rad.to_degrees(), "success": w.success,
                "imu_delay_s": w.draw.imu_delay_s, "motor_lag_s": w.draw.plant.motor_time_constant_s})),
            "wall_s": wall_s, "threads": jobs, "real_time_factor": flown_s / wall_s.max(1e-9),
        });
        return Ok(serde_json::to_string_pretty(&v).expect("json") + "\n");
    }
    let mut s = format!(
        "{} flights of {} ({} s each) with {} designed on the nominal {}: {successes} succeed ({:.1} %)\n",
        args.n,
        scenario.name,
        scenario.samples as f64 * nominal.sample_time_s,
        args.controller,
        args.airframe,
        100.0 * rate
    );
    for (name, v) in &metrics {
        let [a, b, c] = pct(v);
        let f = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.3}"));
        s += &format!("  {name:<16} p5 {}  p50 {}  p95 {}\n", f(a), f(b), f(c));
    }
    if let Some(w) = &worst {
        s += &format!(
            "  worst draw: final error {:.2} deg (motor lag {:.3} s, IMU delay {:.4} s) -> {}\n",
            w.final_error_rad.to_degrees(),
            w.draw.plant.motor_time_constant_s,
            w.draw.imu_delay_s,
            args.out.join("worst.toml").display()
        );
    }
    s += &format!(
        "  {:.1} s on {jobs} threads: {:.0}x real time; {} and {}\n",
        wall_s,
        flown_s / wall_s.max(1e-9),
        args.out.join("sweep.csv").display(),
        args.out.join("sweep.png").display()
    );
    Ok(s)
}
