//! Command line and link specifications.

use std::net::SocketAddr;
use std::path::PathBuf;

/// How to reach a MAVLink peer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkSpec {
    /// A serial device (reopened when it disappears).
    Serial { path: String, baud: u32 },
    /// Client of a UDP server (a vehicle such as `fc-sitl run`).
    Udp(SocketAddr),
    /// UDP server: peers are learned from what they send.
    UdpIn(SocketAddr),
    /// Fixed UDP destination (QGroundControl listens on 14550).
    UdpOut(SocketAddr),
    /// TCP client (reconnects).
    Tcp(SocketAddr),
}

impl std::fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkSpec::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
            LinkSpec::Udp(a) => write!(f, "udp:{a}"),
            LinkSpec::UdpIn(a) => write!(f, "udpin:{a}"),
            LinkSpec::UdpOut(a) => write!(f, "udpout:{a}"),
            LinkSpec::Tcp(a) => write!(f, "tcp:{a}"),
        }
    }
}

impl std::str::FromStr for LinkSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, rest) = s.split_once(':').ok_or_else(|| format!("link '{s}': expected KIND:ADDRESS"))?;
        let addr = |r: &str| -> Result<SocketAddr, String> {
            use std::net::ToSocketAddrs;
            r.to_socket_addrs()
                .map_err(|e| format!("link '{s}': bad address '{r}': {e}"))?
                .next()
                .ok_or_else(|| format!("link '{s}': no address for '{r}'"))
        };
        match kind {
            "serial" => {
                let (path, baud) =
                    rest.rsplit_once(':').ok_or_else(|| format!("link '{s}': expected serial:PATH:BAUD"))?;
                let baud = baud.parse().map_err(|_| format!("link '{s}': baud '{baud}' is not a number"))?;
                if path.is_empty() {
                    return Err(format!("link '{s}': empty device path"));
                }
                Ok(LinkSpec::Serial { path: path.into(), baud })
            }
            "udp" => Ok(LinkSpec::Udp(addr(rest)?)),
            "udpin" => Ok(LinkSpec::UdpIn(addr(rest)?)),
            "udpout" => Ok(LinkSpec::UdpOut(addr(rest)?)),
            "tcp" => Ok(LinkSpec::Tcp(addr(rest)?)),
            other => Err(format!("link '{s}': unknown kind '{other}' (serial, udp, udpin, udpout, tcp)")),
        }
    }
}

/// The daemon's options.
#[derive(Clone, Debug, clap::Parser)]
#[command(name = "gcs", version, about = "Vetor ground station: vehicle link, MAVLink router, web API and dashboard")]
pub struct Config {
    /// The vehicle link (serial:PATH:BAUD, udp:HOST:PORT, udpin:, tcp:). Without it a SITL vehicle is started in process.
    #[arg(long)]
    pub link: Option<LinkSpec>,
    /// More endpoints to route to (repeatable).
    #[arg(long = "endpoint")]
    pub endpoints: Vec<LinkSpec>,
    /// Leave out the default endpoints udpout:127.0.0.1:14550 (QGroundControl) and udpin:127.0.0.1:14551.
    #[arg(long)]
    pub no_default_endpoints: bool,
    /// HTTP API and dashboard address (loopback unless --http-public).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// Allow --http on an address other than loopback: anyone who can reach
    /// it can try the API, so every API request then needs the token, reads too.
    #[arg(long)]
    pub http_public: bool,
    /// A host name the API answers to besides IP addresses and localhost
    /// (repeatable): other Host headers are refused, against DNS rebinding.
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_hosts: Vec<String>,
    /// Records, telemetry logs and the API token live here.
    #[arg(long, default_value = "gcs-data")]
    pub data_dir: PathBuf,
    /// API token for requests that change the vehicle or delete data
    /// (default: generated and stored in the data dir). Visible to other
    /// users in `ps`: prefer --token-file or the GCS_TOKEN environment variable.
    #[arg(long)]
    pub token: Option<String>,
    /// Read the API token from this file (mode 0600, not a symbolic link).
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Stream telemetry and records to a rerun viewer (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    pub rerun: Option<String>,
    /// Rotate the telemetry log at this size [MiB].
    #[arg(long, default_value_t = 64)]
    pub tlog_rotate_mib: u64,
    /// Forget UDP peers silent for this long [s].
    #[arg(long, default_value_t = 10.0)]
    pub peer_timeout_s: f64,
    /// System id of the ground station's own messages.
    #[arg(long, default_value_t = 254)]
    pub system_id: u8,
    /// Controller of the built-in SITL vehicle (default: pole-placement on
    /// quad-plus, scheduled-lqr on quad-tilt).
    #[arg(long)]
    pub sitl_controller: Option<String>,
    /// MAVLink 2 signing key: a file (readable by its owner only) of 32 raw
    /// bytes, 64 hex digits, or a passphrase of 8 or more printable ASCII
    /// characters without spaces, which becomes the key by SHA-256 as with
    /// MAVProxy's `signing setup PASSPHRASE`. With it the station signs its
    /// own frames, drops received frames that are unsigned (RADIO_STATUS
    /// excepted), badly signed or replayed, counting them per endpoint in
    /// /api/v1/link, and forwards the others unchanged.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Airframe of the built-in SITL vehicle: quad-plus or quad-tilt.
    #[arg(long, default_value = "quad-plus")]
    pub sitl_airframe: common::airframe::AirframeKind,
    /// The simulator's program for the built-in SITL vehicle (default:
    /// `fc-sitl` beside this executable, as `cargo build` leaves it).
    #[arg(long, value_name = "FILE")]
    pub sitl_program: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_specs_parse_and_print_back() {
        for s in [
            "serial:/dev/ttyACM0:115200",
            "udp:127.0.0.1:14560",
            "udpin:127.0.0.1:14551",
            "udpout:127.0.0.1:14550",
            "tcp:127.0.0.1:5760",
        ] {
            assert_eq!(s.parse::<LinkSpec>().unwrap().to_string(), s);
        }
        assert!("serial:/dev/x:fast".parse::<LinkSpec>().unwrap_err().contains("not a number"));
        assert!("carrier:pigeon".parse::<LinkSpec>().unwrap_err().contains("unknown kind"));
        assert!("udp".parse::<LinkSpec>().unwrap_err().contains("KIND:ADDRESS"));
    }
}
