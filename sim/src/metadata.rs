//! `fc-sitl metadata --out DIR`: the component metadata files the vehicle
//! serves over MAVLink FTP, generated from the parameter table
//! ([`common::metadata`]): `general.json` and `parameters.json.xz`. The
//! vehicle embeds the copies in `fc/metadata/`; a test keeps them equal to
//! what this writes.

use common::metadata::{GENERAL_FILE, PARAMETERS_FILE, crc32};
use common::param::{PARAMS, ParamMeta, ParamType, controller};
use serde::Serialize;
use std::io::{Read, Write};
use std::path::PathBuf;

/// One parameter as QGroundControl's parameter metadata has it.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Param {
    name: &'static str,
    #[serde(rename = "type")]
    ty: &'static str,
    default: f32,
    min: f32,
    max: f32,
    #[serde(skip_serializing_if = "str::is_empty")]
    units: &'static str,
    short_desc: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    long_desc: Option<&'static str>,
    group: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    decimal_places: Option<u32>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    values: Vec<Choice>,
}

#[derive(Serialize)]
struct Choice {
    value: i32,
    description: String,
}

/// The first sentence of a description (QGroundControl's title line).
fn short(doc: &'static str) -> &'static str {
    match doc.find(". ") {
        Some(i) => &doc[..=i],
        None => doc,
    }
}

/// Digits after the point that show a value of this parameter's size to
/// four significant digits.
fn decimals(p: &ParamMeta) -> Option<u32> {
    if p.ty == ParamType::Int32 {
        return None;
    }
    let size = [p.default, p.max].into_iter().map(f32::abs).filter(|v| *v > 0.0).fold(f32::INFINITY, f32::min);
    let lead = if size.is_finite() { size.log10().floor() as i32 } else { 0 };
    Some((3 - lead).clamp(1, 9) as u32)
}

/// The named choices of an integer parameter: the controllers, or off/on
/// for a switch.
fn choices(p: &ParamMeta) -> Vec<Choice> {
    if p.name == "CTRL_TYPE" {
        return controller::NAMES
            .iter()
            .enumerate()
            .map(|(i, n)| Choice { value: i as i32, description: n.to_string() })
            .collect();
    }
    if p.ty == ParamType::Int32 && p.min == 0.0 && p.max == 1.0 {
        return vec![
            Choice { value: 0, description: "Disabled".into() },
            Choice { value: 1, description: "Enabled".into() },
        ];
    }
    Vec::new()
}

/// The parameter metadata of every parameter, in table order.
pub fn parameters_json() -> String {
    let params: Vec<Param> = PARAMS
        .iter()
        .map(|p| Param {
            name: p.name,
            ty: match p.ty {
                ParamType::Real32 => "Float",
                ParamType::Int32 => "Int32",
            },
            default: p.default,
            min: p.min,
            max: p.max,
            units: p.unit,
            short_desc: short(p.doc),
            long_desc: (short(p.doc).len() < p.doc.len()).then_some(p.doc),
            group: p.group,
            decimal_places: decimals(p),
            values: choices(p),
        })
        .collect();
    // QGroundControl takes version 1 only.
    serde_json::to_string_pretty(&serde_json::json!({ "version": 1, "parameters": params })).expect("json") + "\n"
}

/// The general metadata: the parameter file's URI and CRC (its cache key).
pub fn general_json(parameters_crc: u32) -> String {
    let v = serde_json::json!({
        "version": 1,
        "vendorName": "Vetor",
        "modelName": "Vetor quadrotor",
        "firmwareVersion": env!("CARGO_PKG_VERSION"),
        "metadataTypes": [{ "type": 1, "uri": format!("mftp://{PARAMETERS_FILE}"), "fileCrc": parameters_crc }],
    });
    serde_json::to_string_pretty(&v).expect("json") + "\n"
}

#[derive(Clone, Debug, clap::Args)]
pub struct MetadataArgs {
    /// Where to write the two files.
    #[arg(long, default_value = "fc/metadata")]
    pub out: PathBuf,
}

/// The two files: (name, bytes). xz at its strongest preset, as PX4's.
pub fn files() -> Result<[(&'static str, Vec<u8>); 2], String> {
    let json = parameters_json();
    let mut xz = Vec::new();
    let mut enc = liblzma::write::XzEncoder::new(&mut xz, 9);
    enc.write_all(json.as_bytes()).map_err(|e| format!("xz: {e}"))?;
    enc.finish().map_err(|e| format!("xz: {e}"))?;
    let general = general_json(crc32(&xz)).into_bytes();
    Ok([(GENERAL_FILE, general), (PARAMETERS_FILE, xz)])
}

/// The text of an xz file.
pub fn unxz(bytes: &[u8]) -> Result<String, String> {
    let mut text = String::new();
    liblzma::read::XzDecoder::new(bytes).read_to_string(&mut text).map_err(|e| format!("xz: {e}"))?;
    Ok(text)
}

pub fn run(args: &MetadataArgs) -> Result<String, String> {
    let mut text = String::new();
    for (name, bytes) in files()? {
        let path = args.out.join(name);
        super::fly::write_atomic(&path, &bytes)?;
        text += &format!("{} ({} bytes, CRC32 {:#010x})\n", path.display(), bytes.len(), crc32(&bytes));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_files_describe_every_parameter() {
        let v: serde_json::Value = serde_json::from_str(&parameters_json()).unwrap();
        assert_eq!(v["version"], 1);
        let params = v["parameters"].as_array().unwrap();
        assert_eq!(params.len(), PARAMS.len());
        let omega = params.iter().find(|p| p["name"] == "PP_OMEGA_N").unwrap();
        assert_eq!((omega["type"].as_str(), omega["units"].as_str()), (Some("Float"), Some("rad/s")));
        assert_eq!(omega["default"], 10.0);
        let ctrl = params.iter().find(|p| p["name"] == "CTRL_TYPE").unwrap();
        assert_eq!(ctrl["values"][5]["description"], "robust-lqr");
        // A model parameter of micro-units shows its digits.
        let kt = params.iter().find(|p| p["name"] == "MDL_KT").unwrap();
        assert!(kt["decimalPlaces"].as_u64().unwrap() >= 8, "{kt}");
        let g: serde_json::Value = serde_json::from_str(&general_json(0x1234)).unwrap();
        assert_eq!(g["metadataTypes"][0]["uri"], "mftp://parameters.json.xz");
        assert_eq!(g["metadataTypes"][0]["fileCrc"], 0x1234);
        let xz = &files().unwrap()[1].1;
        assert_eq!(unxz(xz).unwrap(), parameters_json());
    }
}
