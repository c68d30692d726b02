//! Component metadata as QGroundControl reads PX4's (MAVLink's
//! COMPONENT_METADATA): a general file that points to the parameter
//! metadata, which describes every parameter of the one table
//! ([`crate::param::PARAMS`]): type, default, range, unit, descriptions,
//! group. `fc-sitl metadata` generates both files from the table into
//! `fc/metadata/` (the parameter file xz-compressed, as PX4 does where
//! flash is short); the vehicle serves those bytes over MAVLink FTP, and a
//! test keeps them equal to a fresh generation. Here: their names and the
//! CRC both sides compute. Here: their names and the
//! CRC both sides compute.

/// The general metadata file, at the root of the vehicle's FTP tree.
pub const GENERAL_FILE: &str = "general.json";
/// The parameter metadata file (xz), beside it.
pub const PARAMETERS_FILE: &str = "parameters.json.xz";
/// COMPONENT_METADATA's URI of the general file.
pub const GENERAL_URI: &str = "mftp://general.json";

/// CRC-32 as MAVLink FTP's CalcFileCRC32 and PX4's metadata CRCs compute
/// it: reflected polynomial 0xEDB88320, initial value 0, no final xor
/// (not zlib's: "123456789" gives 0x2DFD2D88).
pub const fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0u32;
    let mut i = 0;
    while i < bytes.len() {
        crc ^= bytes[i] as u32;
        let mut k = 0;
        while k < 8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
            k += 1;
        }
        i += 1;
    }
    crc
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_crc_is_mavlink_ftps_not_zlibs() {
        assert_eq!(super::crc32(b"123456789"), 0x2DFD_2D88);
    }
}
