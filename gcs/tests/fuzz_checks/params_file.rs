//! A `.params` file as uploaded to `POST /api/v1/params/import`: any text.
//! Checks: nothing panics; every line is either taken or named in an
//! error, never both, and nothing is taken when any line is wrong; a value
//! taken is finite, within the table's bounds for a name of the table; and
//! the accepted set written out in the export's format reads back the same.

use gcs::vehicle::params::{params_line, parse_params_file};

pub fn check(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let meaningful = text.lines().filter(|l| !l.trim().is_empty() && !l.trim().starts_with('#')).count();
    match parse_params_file(&text) {
        Ok(values) => {
            assert_eq!(values.len(), meaningful, "a line was neither taken nor refused");
            let mut out = String::new();
            for (name, v) in &values {
                let meta = common::param::find(name)
                    .map(|id| &common::param::PARAMS[id.0])
                    .unwrap_or_else(|| panic!("{name} is not in the table"));
                assert!(v.is_finite(), "{name} = {v}");
                assert!(meta.check(*v).is_ok(), "{name} = {v} is outside its bounds");
                out += &params_line(1, 1, name, *v, 9);
            }
            let back = parse_params_file(&out).expect("the accepted values read back");
            assert_eq!(back, values, "written out and read back, the values differ");
        }
        Err(errors) => {
            assert!(!errors.is_empty() && errors.len() <= meaningful, "{} errors for {meaningful} lines", errors.len());
            assert!(errors.iter().all(|e| e.starts_with("line ")), "an error that names no line: {errors:?}");
        }
    }
}
