//! Vetor's simulator: the flight controller's `Vehicle` against the plant of
//! `common`, on the host.
//!
//! [`board`] is the SITL board (plant in, ESC commands out, lockstep);
//! [`run`] serves it over UDP and serial (`fc-sitl run`), [`hil_plant`] is
//! the plant for hardware or QEMU in the loop, [`fly`] and [`fly_tilt`] fly
//! [`scenario`]s offline and score them ([`ideal`]: on the documents' own
//! plant), [`compare`] tabulates and plots the controllers, [`sweep`] flies
//! them over model error, [`design`] prints the designs and their margins,
//! [`identify`] estimates the vehicle's model from its records,
//! [`reproduce`] redraws the documents' figures and walks a step through the
//! layers of realism ([`figure`] draws them), and [`mpc`] is the tilt quad's
//! position MPC.
//!
//! It depends on `fc` and `common` and may use the host freely (threads,
//! files, plotting); nothing in `fc`, `common` or `gcs` may depend on it.

pub mod board;
pub mod compare;
pub mod design;
pub mod design_tilt;
pub mod figure;
pub mod fly;
pub mod fly_tilt;
pub mod hil_plant;
pub mod ideal;
pub mod identify;
pub mod metadata;
pub mod mpc;
pub mod reproduce;
pub mod run;
pub mod scenario;
pub mod sweep;

/// `fc-sitl params --json`: the parameter table.
pub fn params_json() -> String {
    let rows: Vec<serde_json::Value> = common::param::PARAMS
        .iter()
        .enumerate()
        .map(|(i, p)| {
            serde_json::json!({
                "name": p.name, "index": i, "type": p.ty.name(), "default": p.default,
                "min": p.min, "max": p.max, "unit": p.unit, "group": p.group, "doc": p.doc,
            })
        })
        .collect();
    serde_json::to_string_pretty(&rows).expect("json") + "\n"
}
