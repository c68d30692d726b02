//! The MAVLink FTP service. The vehicle serves no files yet: every request
//! is answered with a NAK (ERR_FileNotFound), which makes QGroundControl and
//! MAVSDK fall back at once instead of waiting out their timeouts.

use super::outbound::Outbound;

/// The answer to a FILE_TRANSFER_PROTOCOL request from `(sys, comp)`;
/// opcodes from 128 on are answers (ACK/NAK), never answered.
pub fn answer(seq: u16, session: u8, opcode: u8, sys: u8, comp: u8) -> Option<Outbound> {
    (opcode < 128).then_some(Outbound::FtpNak {
        target_system: sys,
        target_component: comp,
        seq,
        session,
        req_opcode: opcode,
    })
}
