//! The component metadata the vehicle serves over MAVLink FTP
//! (`fc/metadata/`, embedded in every board's firmware) is the parameter
//! table's: equal to what `fc-sitl metadata` generates now.

use common::metadata::crc32;

#[test]
fn the_served_metadata_is_a_fresh_generation_of_the_parameter_table() {
    let stale = "stale: run `cargo run -p sim --bin fc-sitl -- metadata` (writes fc/metadata/) and rebuild";
    let served = fc::link::ftp::FILES;
    let fresh = sim::metadata::files().unwrap();
    assert_eq!([served[0].0, served[1].0], [fresh[0].0, fresh[1].0]);
    // The parameter file's text (xz may encode it in other bytes).
    let text = sim::metadata::unxz(served[1].1).unwrap();
    assert_eq!(text, sim::metadata::parameters_json(), "{stale}");
    // The general file names the served parameter file's CRC.
    assert_eq!(std::str::from_utf8(served[0].1).unwrap(), sim::metadata::general_json(crc32(served[1].1)), "{stale}");
    assert_eq!(fc::link::ftp::FILE_CRCS, [crc32(served[0].1), crc32(served[1].1)]);
}
