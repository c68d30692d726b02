//! `fc-sitl identify RECORD.csv...`: the command line of
//! [`common::identify`] (the method is described there).

use common::airframe::Airframe;
pub use common::identify::*;
use serde_json::json;
use std::path::PathBuf;

/// Options of `fc-sitl identify`.
#[derive(Clone, Debug, clap::Args)]
pub struct IdentifyArgs {
    /// Flight records (CSV, as `fc-sitl fly --out` and gcs write them).
    #[arg(required = true)]
    pub records: Vec<PathBuf>,
    /// The airframe the records' inputs are scaled by (its arm length).
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    #[arg(long)]
    pub json: bool,
    /// Write the estimates as a QGroundControl `.params` file of the model
    /// parameters (MDL_IXX, MDL_IYY, MDL_IZZ, MDL_TAU_M, and THR_HOVER from
    /// records with the accelerometer), for gcs's import or QGroundControl.
    #[arg(long, value_name = "FILE")]
    pub params_out: Option<PathBuf>,
}

pub fn run(args: &IdentifyArgs) -> Result<String, String> {
    let af = Airframe::load(&args.airframe).map_err(|e| e.to_string())?;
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
    Ok(text)
}
