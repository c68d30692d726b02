//! What a change of the model parameters (MDL_*) does to the "+" quad's
//! attitude laws before it is made: the gains the vehicle designs on board
//! for the parameters in force and for the new ones, and the 10 deg step
//! each pair gives on the new model (gcs's identify view, `fc-sitl design
//! --model`). Host-side (`std`): the prediction allocates.

extern crate std;

use crate::control::state_feedback::Gains;
use crate::params::{PlusLaw, model, plus_law};
use common::design::attitude::Axis;
use common::design::predict::{AxisPlant, Law, StepMetrics, step_metrics, step_response};
use common::param::ParamSet;
use std::{format, string::String, vec::Vec};

/// The step the predictions take: the built-in step scenarios' 10 deg.
pub const PREDICTED_STEP_RAD: f64 = 10.0 * core::f64::consts::PI / 180.0;
/// How long a predicted step runs [s].
const PREDICTED_SPAN_S: f64 = 3.0;

/// One axis's law in its linear form (the time-varying LQR at its gain of
/// the moment: the DARE's at hover unless TVLQR_INIT starts it small).
pub fn axis_laws(law: &PlusLaw) -> [Law; 3] {
    match law {
        PlusLaw::StateFeedback(Gains::PerAxis(k), _) => k.map(|k| Law::StateFeedback { k: k.map(f64::from) }),
        PlusLaw::StateFeedback(Gains::TimeVarying(tv), _) => {
            let k = tv.k();
            core::array::from_fn(|i| Law::StateFeedback { k: [k[(i, 2 * i)] as f64, k[(i, 2 * i + 1)] as f64] })
        }
        PlusLaw::StateFeedback(Gains::Actuated(g), _) => g.k.map(|k| Law::Actuated { k: k.map(f64::from) }),
        // Raw gains: each axis's own entries (the prediction is per axis).
        PlusLaw::StateFeedback(Gains::Full(k), _) => {
            core::array::from_fn(|i| Law::StateFeedback { k: [k[(i, 2 * i)] as f64, k[(i, 2 * i + 1)] as f64] })
        }
        PlusLaw::Pid(c) => core::array::from_fn(|i| {
            let a = c.axes[i];
            Law::CascadedPid {
                angle_p: a.angle_p as f64,
                rate_p: a.rate_p as f64,
                rate_i: a.rate_i as f64,
                rate_d: a.rate_d as f64,
                input_per_accel: c.input_per_accel[i] as f64,
            }
        }),
    }
}

/// The gains of a law, as its user reads them (none for the PID, whose
/// gains are its parameters and do not follow the model).
pub fn gains(law: &Law) -> Vec<f64> {
    match law {
        Law::StateFeedback { k } => k.to_vec(),
        Law::Actuated { k } => k.to_vec(),
        Law::CascadedPid { .. } => Vec::new(),
    }
}

/// A predicted step: its metrics and the angle every sample after it.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    pub metrics: StepMetrics,
    pub angle_rad: Vec<f64>,
}

/// One axis, before and after.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisRetune {
    pub axis: Axis,
    pub k_now: Vec<f64>,
    pub k_new: Vec<f64>,
    /// The law in force on the new model (the vehicle as identified).
    pub predicted_now: Prediction,
    /// The law designed on the new model, on it.
    pub predicted_new: Prediction,
}

/// The 10 deg step of `law` on one axis of the model `ps` names.
pub fn predict(ps: &ParamSet, sample_time_s: f64, axis: Axis, law: Law) -> Result<Prediction, String> {
    let ap = model(ps, sample_time_s as f32);
    let plant = AxisPlant {
        input_gain: ap.input_gain(axis) as f64,
        sample_time_s,
        motor_lag_s: ap.motor_time_constant_s as f64,
    };
    let angle_rad = step_response(plant, law, PREDICTED_STEP_RAD, (PREDICTED_SPAN_S / sample_time_s) as usize)
        .map_err(|e| format!("{}: predicted step: {e}", axis.name()))?;
    Ok(Prediction { metrics: step_metrics(&angle_rad, sample_time_s, PREDICTED_STEP_RAD), angle_rad })
}

/// The laws `now` and `new` make on board (each on its own MDL_*, with
/// its own CTRL_TYPE and weights), each predicted on `new`'s model.
pub fn retune(now: &ParamSet, new: &ParamSet, sample_time_s: f64) -> Result<[AxisRetune; 3], String> {
    let design = |ps: &ParamSet, which: &str| {
        plus_law(ps, &model(ps, sample_time_s as f32))
            .map(|l| axis_laws(&l))
            .map_err(|e| format!("the {which} parameters design no law: {e:?}"))
    };
    let (l_now, l_new) = (design(now, "current")?, design(new, "new")?);
    let mut out = Vec::with_capacity(3);
    for axis in Axis::ALL {
        let i = axis.index();
        out.push(AxisRetune {
            axis,
            k_now: gains(&l_now[i]),
            k_new: gains(&l_new[i]),
            predicted_now: predict(new, sample_time_s, axis, l_now[i])?,
            predicted_new: predict(new, sample_time_s, axis, l_new[i])?,
        });
    }
    Ok(out.try_into().expect("three axes"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::airframe::Airframe;
    use common::param;

    #[test]
    fn more_roll_inertia_than_designed_for_overshoots_and_the_new_design_does_not() {
        let af = Airframe::quad_plus();
        let now = ParamSet::for_airframe(&af).unwrap();
        let mut heavy = now.clone();
        heavy.set(param::MDL_IXX, now.f32(param::MDL_IXX) * 1.3).unwrap();
        let r = retune(&now, &heavy, af.sample_time_s).unwrap();
        let roll = &r[0];
        // Pole placement: the gain scales with the inertia it is designed on.
        assert!((roll.k_new[0] / roll.k_now[0] - 1.3).abs() < 1e-3, "{roll:?}");
        assert!(roll.predicted_now.metrics.overshoot_pct > roll.predicted_new.metrics.overshoot_pct + 1.0);
        // The nose follows the step up, to 10 deg.
        let last = *roll.predicted_new.angle_rad.last().unwrap();
        assert!((last - PREDICTED_STEP_RAD).abs() < 0.01 * PREDICTED_STEP_RAD, "{last}");
        // Pitch and yaw did not change.
        assert_eq!(r[1].k_now, r[1].k_new);
        // A parameter set that designs nothing is named.
        let mut bad = now.clone();
        bad.set(param::CTRL_TYPE, param::controller::SCHEDULED as f32).unwrap();
        assert!(retune(&now, &bad, af.sample_time_s).unwrap_err().contains("new"));
    }
}
