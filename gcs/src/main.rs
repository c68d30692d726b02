//! `gcs`: the Vetor ground-station daemon (link bridge, router, web API).
//!
//! This build knows the airframes and prints them; the link, router and API
//! are not part of it yet.

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "quad-plus".into());
    match common::airframe::Airframe::load(&name) {
        Ok(af) => print!("{}", af.to_toml()),
        Err(e) => {
            eprintln!("gcs: {e}");
            std::process::exit(2);
        }
    }
}
