//! `fc-sitl identify RECORD.csv...`: the command line of
//! [`common::identify`] (the method is described there), and `fc-sitl
//! identify --thrust-stand TABLE.csv` of [`common::thrust_stand`].

use common::airframe::Airframe;
pub use common::identify::*;
use serde_json::json;
use std::path::PathBuf;

/// Options of `fc-sitl identify`.
#[derive(Clone, Debug, clap::Args)]
pub struct IdentifyArgs {
    /// Flight records (CSV, as `fc-sitl fly --out` and gcs write them).
    #[arg(required_unless_present = "thrust_stand")]
    pub records: Vec<PathBuf>,
    /// A thrust stand's table instead (columns pulse_us, thrust_n,
    /// torque_n_m and optionally speed_rad_s; one motor driven by
    /// MAV_CMD_DO_MOTOR_TEST): the ESC curve, d/b and, with the speed, b and d.
    #[arg(long, value_name = "TABLE.csv", conflicts_with = "records")]
    pub thrust_stand: Option<PathBuf>,
    /// With --thrust-stand: write the airframe with the fitted ESC curve
    /// and rotor coefficients (TOML, for --airframe and --plant-airframe).
    #[arg(long, value_name = "FILE.toml", requires = "thrust_stand")]
    pub airframe_out: Option<PathBuf>,
    /// The airframe the records' inputs are scaled by (its arm length).
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    #[arg(long)]
    pub json: bool,
    /// Write the estimates as a QGroundControl `.params` file of the model
    /// parameters (MDL_IXX, MDL_IYY, MDL_IZZ, MDL_TAU_M, and THR_HOVER from
    /// records with the accelerometer; MDL_KT and MDL_KD from a thrust
    /// stand), for gcs's import or QGroundControl.
    #[arg(long, value_name = "FILE")]
    pub params_out: Option<PathBuf>,
}

pub fn run(args: &IdentifyArgs) -> Result<String, String> {
    let af = Airframe::load(&args.airframe).map_err(|e| e.to_string())?;
    if let Some(table) = &args.thrust_stand {
        return thrust_stand(args, &af, table);
    }
    let mut records = Vec::new();
    for path in &args.records {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        records.push(common::record::from_csv(&text).map_err(|e| format!("{}: {e}", path.display()))?);
    }
    let found = identified(&af, &records)?;
    let (axes, lag) = (found.axes, found.motor_time_constant_s);
    if let Some(path) = &args.params_out {
        super::fly::write_atomic(path, &found.params_file)?;
    }
    let names = ["roll", "pitch", "yaw"];
    let mut v = serde_json::to_value(&found).map_err(|e| e.to_string())?;
    v["airframe"] = json!(args.airframe);
    v["records"] = json!(args.records.iter().map(|p| p.display().to_string()).collect::<Vec<_>>());
    v["nominal"] = json!({"inertia_kg_m2": af.inertia_kg_m2, "motor_time_constant_s": af.motor_time_constant_s});
    if args.json {
        return Ok(serde_json::to_string_pretty(&v).expect("json") + "\n");
    }
    let mut text = format!("identified from {} record(s) of {}\n", records.len(), args.airframe);
    text += "axis   inertia [kg m^2] (95 %)            nominal    motor lag [ms] (95 %)   delay   residual\n";
    for a in &axes {
        let (i, t) = (a.inertia_kg_m2, a.motor_time_constant_s);
        text += &format!(
            "{:<6} {:.5} ({:.5} .. {:.5})   {:.5}    {:.1} ({:.1} .. {:.1})        {:.0} ms   {:.3}\n",
            names[a.axis],
            i.value,
            i.low,
            i.high,
            af.inertia_kg_m2[a.axis],
            t.value * 1e3,
            t.low * 1e3,
            t.high * 1e3,
            a.delay_s * 1e3,
            a.residual
        );
    }
    text += &format!(
        "motor time constant: {:.1} ms ({:.1} .. {:.1}); nominal {:.1} ms\n",
        lag.value * 1e3,
        lag.low * 1e3,
        lag.high * 1e3,
        af.motor_time_constant_s * 1e3
    );
    match &found.thrust {
        Some(t) => {
            let (k, h) = (t.esc_thrust_scale, t.hover_thrust);
            text += &format!(
                "thrust over the ESC map's: {:.3} ({:.3} .. {:.3}); hover thrust {:.4} ({:.4} .. {:.4}); {} samples\n",
                k.value, k.low, k.high, h.value, h.low, h.high, t.samples
            );
        }
        None => text += "thrust: no record carries both the ESC pulses and the accelerometer\n",
    }
    for note in &found.notes {
        text += &format!("note: {note}\n");
    }
    Ok(text)
}

/// `--thrust-stand`: the table fitted, written as an airframe and as the
/// vehicle's model parameters on request.
fn thrust_stand(args: &IdentifyArgs, af: &Airframe, table: &std::path::Path) -> Result<String, String> {
    use common::thrust_stand::{fit, from_csv};
    let at = |e: String| format!("{}: {e}", table.display());
    let text = std::fs::read_to_string(table).map_err(|e| at(e.to_string()))?;
    let found = fit(&from_csv(&text).map_err(at)?).map_err(at)?;
    let fitted = found.airframe(af)?;
    if let Some(path) = &args.airframe_out {
        let toml = format!(
            "# Vetor: {}'s rotors from the thrust stand table {}\n{}",
            args.airframe,
            table.display(),
            fitted.to_toml()
        );
        super::fly::write_atomic(path, &toml)?;
    }
    let parameters = [("MDL_KT", fitted.thrust_coeff_n_s2_rad2), ("MDL_KD", fitted.drag_coeff_n_m_s2_rad2)];
    if let Some(path) = &args.params_out {
        super::fly::write_atomic(path, &common::identify::params_file(&parameters)?)?;
    }
    if args.json {
        let mut v = serde_json::to_value(&found).map_err(|e| e.to_string())?;
        v["parameters"] =
            json!(parameters.iter().map(|(n, v)| (n.to_string(), *v)).collect::<std::collections::BTreeMap<_, _>>());
        v["table"] = json!(table.display().to_string());
        return Ok(serde_json::to_string_pretty(&v).expect("json") + "\n");
    }
    let e = |x: &Estimate, d: usize| format!("{:.*} ({:.*} .. {:.*})", d, x.value, d, x.low, d, x.high);
    let mut text = format!("thrust stand: {} readings above 1000 us from {}\n", found.rows, table.display());
    text += &format!(
        "ESC curve: thrust = {} x^2 + {} x + {} N (x = pulse - 1000 us); residual {:.3} N RMS\n",
        e(&found.esc_a2_n, 9),
        e(&found.esc_a1_n, 6),
        e(&found.esc_a0_n, 4),
        found.thrust_residual_n
    );
    text += &format!("full thrust {:.3} N; d/b = {} m\n", found.rotor_thrust_max_n, e(&found.yaw_per_thrust_m, 5));
    match (&found.thrust_coeff_n_s2_rad2, &found.drag_coeff_n_m_s2_rad2) {
        (Some(b), Some(d)) => text += &format!("b = {} N s^2, d = {} N m s^2\n", e(b, 9), e(d, 11)),
        _ => text += "no speed column: b kept from the airframe, d = (d/b) b\n",
    }
    Ok(text)
}
