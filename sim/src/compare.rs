//! `fc-sitl compare`: every controller on every airframe it applies to, over
//! one set of scenarios, in one table: what the thesis set out to do.
//!
//! - `quad-plus`: pole placement, LQR, TV-LQR and PID on the built-in
//!   scenarios (steps on each axis, initial attitude, a disturbance torque,
//!   gusts with sensor noise, a 45 deg recovery, and a roll step while
//!   yawing at 180 deg/s, where the thesis expects the laws to differ);
//! - `quad-tilt`: the scheduled LQR with hysteresis and with eq 30 as
//!   printed, on the same scenarios (but the yaw step: it holds yaw rate, not
//!   heading), through its IMU and estimator, and on document 001's two
//!   scenarios with the plant's state, as the document flies them (both
//!   angles are rows there).
//!
//! Each row: rise time (10-90 %), overshoot, 2 % settling time, steady-state
//! error, peak control effort (N or N m on quad-plus, rad/s of rotor speed
//! change on quad-tilt) and RMS attitude error after the step, of the
//! scenario's axis. Written as `compare.csv` and `compare.md` (with a line
//! per scenario saying which law wins and by how much), and one PNG per
//! scenario and axis with every controller's response.

use super::figure::{Figure, Panel, Series};
use super::fly::{controller_index, fly, write_atomic};
use super::fly_tilt::{SCENARIOS as DOC001, TiltFlight, TiltScenario, fly as fly_tilt, from_built_in, gain_table_for};
use super::scenario::{BUILT_IN, Scenario};
use common::airframe::{Airframe, AirframeKind};
use common::metrics::{AxisMetrics, Step, axis_metrics};
use common::param::{self, ParamSet, controller};
use common::plant::tiltrotor::TiltAirframe;
use common::record::RecordSample;
use fc::control::scheduled::Switching;
use std::path::{Path, PathBuf};

/// Options of `fc-sitl compare`.
#[derive(Clone, Debug, clap::Args)]
pub struct CompareArgs {
    /// Directory for compare.csv, compare.md and the plots.
    #[arg(long, default_value = "compare")]
    pub out: PathBuf,
    /// Airframes to compare (quad-plus, quad-tilt).
    #[arg(long, value_delimiter = ',', default_value = "quad-plus,quad-tilt")]
    pub airframes: Vec<AirframeKind>,
}

/// One line of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub airframe: AirframeKind,
    pub scenario: String,
    pub controller: String,
    pub axis: &'static str,
    pub metrics: AxisMetrics,
    pub effort_unit: &'static str,
}

/// One response for a plot.
#[derive(Clone, Debug)]
struct Trace {
    controller: String,
    points_deg: Vec<(f64, f64)>,
    reference_deg: Vec<(f64, f64)>,
}

const AXES: [&str; 3] = ["roll", "pitch", "yaw"];

fn plus_jobs() -> Vec<(&'static str, &'static str)> {
    BUILT_IN.iter().flat_map(|s| controller::FIXED_ROTOR.iter().map(move |c| (*s, *c))).collect()
}

const TILT_CONTROLLERS: [(&str, Switching); 2] =
    [("scheduled-lqr", Switching::HYSTERESIS), ("scheduled-lqr-eq30", Switching::DOCUMENT)];

/// The scenario's axis on quad-plus: the step's, else roll.
fn primary_axis(s: &Scenario) -> Result<usize, String> {
    Ok(s.step_axis()?.unwrap_or(0))
}

/// A quad-tilt flight's angle as a record (for the shared metrics): the
/// document's angles; the effort is the change of rotor speed from the start.
fn tilt_records(f: &TiltFlight, axis: usize) -> Vec<RecordSample> {
    let w0 = f.samples.first().map(|s| s.rotor_speed_rad_s).unwrap_or([0.0; 4]);
    f.samples
        .iter()
        .map(|s| {
            let effort = (0..4).map(|i| (s.rotor_speed_rad_s[i] - w0[i]).abs()).fold(0.0, f64::max);
            let mut setpoint = s.attitude_rad;
            setpoint[axis] = s.reference_rad[axis];
            RecordSample {
                time_s: s.time_s,
                setpoint_rad: setpoint,
                attitude_rad: s.attitude_rad,
                rate_setpoint_frd_rad_s: [0.0; 3],
                rate_frd_rad_s: s.rate_rad_s,
                control: [effort; 3],
                thrust: f64::NAN,
                esc_pulse_us: [f64::NAN; 4],
                true_attitude_rad: s.attitude_rad,
                accel_frd_m_s2: [f64::NAN; 3],
            }
        })
        .collect()
}

/// The tilt quad's scenario set: the built-in ones it applies to, then document 001's.
fn tilt_scenarios() -> Result<Vec<TiltScenario>, String> {
    let mut v = Vec::new();
    for name in BUILT_IN {
        if let Some(s) = from_built_in(name)? {
            v.push(s);
        }
    }
    v.extend(DOC001);
    Ok(v)
}

/// The rows of a tilt scenario: (axis, name, step).
fn tilt_axes(sc: &TiltScenario) -> Vec<(usize, &'static str, Option<Step>)> {
    let deg = |d: f64| d.to_radians();
    if sc.name.starts_with("doc001") {
        return vec![
            (0, "phi", Some(Step { at_s: 0.0, from_rad: deg(sc.initial_deg.0), to_rad: deg(sc.reference_deg.0) })),
            (1, "theta", Some(Step { at_s: 0.0, from_rad: deg(sc.initial_deg.1), to_rad: deg(sc.reference_deg.1) })),
        ];
    }
    if sc.reference_deg.1 != 0.0 {
        return vec![(1, "theta", Some(Step { at_s: sc.step_at_s, from_rad: 0.0, to_rad: deg(sc.reference_deg.1) }))];
    }
    if sc.reference_deg.0 != 0.0 {
        return vec![(0, "phi", Some(Step { at_s: sc.step_at_s, from_rad: 0.0, to_rad: deg(sc.reference_deg.0) }))];
    }
    if sc.initial_deg.0 != 0.0 {
        return vec![(0, "phi", Some(Step { at_s: 0.0, from_rad: deg(sc.initial_deg.0), to_rad: 0.0 }))];
    }
    vec![(0, "phi", None)]
}

/// Fly everything; `tick` after each flight.
pub fn compare(airframes: &[AirframeKind], mut tick: impl FnMut(&str)) -> Result<(Vec<Row>, Vec<Plot>), String> {
    let mut rows = Vec::new();
    let mut plots = Vec::new();
    for airframe in airframes {
        match airframe {
            AirframeKind::QuadPlus => {
                for scenario_name in BUILT_IN {
                    let scenario = Scenario::load(scenario_name)?;
                    let axis = primary_axis(&scenario)?;
                    let mut traces = Vec::new();
                    for c in controller::FIXED_ROTOR {
                        let mut ps = ParamSet::default();
                        ps.set(param::CTRL_TYPE, controller_index(c)? as f32).map_err(|e| e.to_string())?;
                        let flight = fly(Airframe::quad_plus(), &scenario, ps)?;
                        rows.push(Row {
                            airframe: AirframeKind::QuadPlus,
                            scenario: scenario_name.to_string(),
                            controller: c.to_string(),
                            axis: AXES[axis],
                            metrics: flight.metrics[axis],
                            effort_unit: if axis == 2 { "N m" } else { "N" },
                        });
                        traces.push(Trace {
                            controller: c.to_string(),
                            points_deg: flight
                                .samples
                                .iter()
                                .map(|s| (s.time_s, s.attitude_rad[axis].to_degrees()))
                                .collect(),
                            reference_deg: flight
                                .samples
                                .iter()
                                .map(|s| (s.time_s, s.setpoint_rad[axis].to_degrees()))
                                .collect(),
                        });
                        tick(&format!("quad-plus {scenario_name} {c}"));
                    }
                    plots.push(Plot {
                        file: format!("quad-plus-{scenario_name}.png"),
                        title: format!("quad-plus, {scenario_name}: {} (measured)", AXES[axis]),
                        y_label: format!("{} [deg]", AXES[axis]),
                        traces,
                    });
                }
            }
            AirframeKind::QuadTilt => {
                let af = TiltAirframe::quad_tilt();
                let table = gain_table_for(&af, super::fly_tilt::TiltWeights::Bryson)?;
                for sc in tilt_scenarios()? {
                    let flights: Vec<(&str, TiltFlight)> = TILT_CONTROLLERS
                        .iter()
                        .map(|(name, sw)| {
                            let f = fly_tilt(af, &table, &sc, *sw);
                            tick(&format!("quad-tilt {} {name}", sc.name));
                            f.map(|f| (*name, f))
                        })
                        .collect::<Result<_, _>>()?;
                    for (axis, axis_name, step) in tilt_axes(&sc) {
                        let mut traces = Vec::new();
                        for (name, f) in &flights {
                            let rec = tilt_records(f, axis);
                            rows.push(Row {
                                airframe: AirframeKind::QuadTilt,
                                scenario: sc.name.to_string(),
                                controller: name.to_string(),
                                axis: axis_name,
                                metrics: axis_metrics(&rec, axis, step),
                                effort_unit: "rad/s",
                            });
                            traces.push(Trace {
                                controller: name.to_string(),
                                points_deg: rec.iter().map(|s| (s.time_s, s.attitude_rad[axis].to_degrees())).collect(),
                                reference_deg: rec
                                    .iter()
                                    .map(|s| (s.time_s, s.setpoint_rad[axis].to_degrees()))
                                    .collect(),
                            });
                        }
                        let measured = if sc.estimator { "estimated" } else { "plant state" };
                        plots.push(Plot {
                            file: format!("quad-tilt-{}-{axis_name}.png", sc.name),
                            title: format!("quad-tilt, {}: {axis_name} ({measured}; document's frame)", sc.name),
                            y_label: format!("{axis_name} [deg]"),
                            traces,
                        });
                    }
                }
            }
        }
    }
    Ok((rows, plots))
}

/// Flights `compare` makes for these airframes (for the progress bar).
pub fn flight_count(airframes: &[AirframeKind]) -> usize {
    airframes
        .iter()
        .map(|a| match a {
            AirframeKind::QuadPlus => plus_jobs().len(),
            AirframeKind::QuadTilt => tilt_scenarios().map(|v| v.len()).unwrap_or(0) * TILT_CONTROLLERS.len(),
        })
        .sum()
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

const COLUMNS: [&str; 11] = [
    "airframe",
    "scenario",
    "controller",
    "axis",
    "rise_s",
    "overshoot_pct",
    "settling_s",
    "steady_state_error_deg",
    "peak_effort",
    "effort_unit",
    "rms_error_deg",
];

fn cells(r: &Row) -> [String; 11] {
    let m = &r.metrics;
    [
        r.airframe.to_string(),
        r.scenario.clone(),
        r.controller.clone(),
        r.axis.to_string(),
        cell(m.rise_time_s, 2),
        cell(m.overshoot_pct, 1),
        cell(m.settling_time_s, 2),
        format!("{:.3}", m.steady_state_error_rad.to_degrees()),
        format!("{:.3}", m.peak_effort),
        r.effort_unit.to_string(),
        format!("{:.3}", m.rms_error_rad.to_degrees()),
    ]
}

pub fn to_csv(rows: &[Row]) -> String {
    let mut t = common::csv::Csv::new(&COLUMNS);
    for r in rows {
        t.row(cells(r));
    }
    t.finish()
}

/// Which law wins each scenario, and by how much: the lowest RMS attitude
/// error after the step (of the scenario's axis), against the runner-up.
pub fn verdicts(rows: &[Row]) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let key = |r: &Row| (r.airframe, r.scenario.clone(), r.axis);
        let mut group: Vec<&Row> = rows[i..].iter().take_while(|r| key(r) == key(&rows[i])).collect();
        i += group.len();
        if group.len() < 2 {
            continue;
        }
        group.sort_by(|a, b| a.metrics.rms_error_rad.total_cmp(&b.metrics.rms_error_rad));
        let (w, r) = (group[0], group[1]);
        let (we, re) = (w.metrics.rms_error_rad.to_degrees(), r.metrics.rms_error_rad.to_degrees());
        if re - we < 5e-4 {
            out.push(format!(
                "{} {} ({}): {} and {} tie, RMS error {we:.3} deg.",
                w.airframe, w.scenario, w.axis, w.controller, r.controller
            ));
            continue;
        }
        out.push(format!(
            "{} {} ({}): {} wins, RMS error {we:.3} deg against {}'s {re:.3} ({:.0} % less).",
            w.airframe,
            w.scenario,
            w.axis,
            w.controller,
            r.controller,
            100.0 * (1.0 - we / re.max(1e-12))
        ));
    }
    out
}

pub fn to_markdown(rows: &[Row]) -> String {
    let mut s = format!("| {} |\n|{}\n", COLUMNS.join(" | "), "---|".repeat(COLUMNS.len()));
    for r in rows {
        s += &format!("| {} |\n", cells(r).join(" | "));
    }
    s
}

/// One plot to draw.
#[derive(Clone, Debug)]
pub struct Plot {
    pub file: String,
    title: String,
    y_label: String,
    traces: Vec<Trace>,
}

fn draw(plot: &Plot, path: &Path) -> Result<(), String> {
    let mut series = Vec::new();
    if let Some(first) = plot.traces.first() {
        series.push(Series::reference("reference", first.reference_deg.clone()));
    }
    series.extend(plot.traces.iter().map(|t| Series::line(t.controller.clone(), t.points_deg.clone())));
    let fig = Figure {
        title: plot.title.clone(),
        panels: vec![Panel { y_label: plot.y_label.clone(), series }],
        size_px: Some((960, 540)),
    };
    super::figure::draw(&fig, path)
}

pub fn run(args: &CompareArgs) -> Result<String, String> {
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let total = flight_count(&args.airframes);
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} flights  {msg}").map_err(|e| e.to_string())?,
    );
    let (rows, plots) = compare(&args.airframes, |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    write_atomic(&args.out.join("compare.csv"), to_csv(&rows))?;
    let mut md = to_markdown(&rows);
    md += "\nWho wins each (lowest RMS attitude error after the step, the runner-up beside it):\n\n";
    for v in verdicts(&rows) {
        md += &format!("- {v}\n");
    }
    write_atomic(&args.out.join("compare.md"), &md)?;
    for p in &plots {
        draw(p, &args.out.join(&p.file))?;
    }
    Ok(format!(
        "{md}\n{} flights; {} and {} plots in {}\n",
        total,
        args.out.join("compare.csv").display(),
        plots.len(),
        args.out.display()
    ))
}
