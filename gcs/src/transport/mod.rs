//! Transports: each endpoint turns bytes into checked frames for the router
//! and writes the router's frames out. UDP endpoints are driven by the
//! routing thread itself ([`udp`], [`crate::router::plane`]); serial and
//! TCP links are tasks that hand frames to it through an [`Inlet`]. Frames
//! are decoded by the flight controller's own decoder (resynchronising,
//! counting errors); with a signing key, their signatures are checked here,
//! before routing (see [`crate::signing`]).

pub mod mmsg;
pub mod serial;
pub mod tcp;
pub mod udp;

use crate::config::LinkSpec;
use crate::frame::Frame;
use crate::router::plane::Io;
use crate::router::{EndpointId, EndpointStats, Inbound, Inlet, Outbound, Route};
use crate::signing::Signer;
use common::signing::{Refusal, SETUP_SIGNING_ID};
use fc::link::framer::Decoder;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use tokio::sync::mpsc;

/// What every transport task gets.
#[derive(Clone, Debug)]
pub struct Wiring {
    pub id: EndpointId,
    pub to_router: Inlet,
    pub stats: Arc<EndpointStats>,
    pub peer_timeout: std::time::Duration,
    /// With a signing key: every received frame is checked.
    pub signer: Option<Signer>,
    /// The endpoint's name, for messages.
    pub name: String,
}

impl Wiring {
    /// Decode bytes and hand every frame that passes to the router; how
    /// many did.
    pub async fn ingest(&self, decoder: &mut Decoder, peer: Option<SocketAddr>, bytes: &[u8]) -> usize {
        let mut frames = Vec::new();
        self.decode(decoder, peer, bytes, |f| {
            let mut frame = Frame::from_checked(&f);
            frame.source = self.id;
            frames.push(frame)
        });
        let passed = frames.len();
        for frame in frames {
            let frame = Arc::new(frame);
            let route = Route { endpoint: self.id, peer };
            if !self.to_router.send(Inbound { route, frame }).await {
                break;
            }
        }
        passed
    }

    /// Decode bytes, counting them, and give every frame that passes
    /// [`Self::admit`] to `on_frame`; how many did.
    pub fn decode(
        &self,
        decoder: &mut Decoder,
        peer: Option<SocketAddr>,
        bytes: &[u8],
        mut on_frame: impl FnMut(fc::link::framer::Frame<'_>),
    ) -> usize {
        let before = decoder.stats();
        let (mut frames, mut passed) = (0u64, 0);
        decoder.push(bytes, |f| {
            frames += 1;
            if self.admit(&f, peer) {
                passed += 1;
                on_frame(f);
            }
        });
        let after = decoder.stats();
        let s = &self.stats;
        s.rx_bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        s.rx_frames.fetch_add(frames, Ordering::Relaxed);
        if after.crc_errors != before.crc_errors {
            s.crc_errors.fetch_add((after.crc_errors - before.crc_errors) as u64, Ordering::Relaxed);
        }
        if after.unknown_messages != before.unknown_messages {
            s.unknown_messages.fetch_add((after.unknown_messages - before.unknown_messages) as u64, Ordering::Relaxed);
        }
        passed
    }

    /// Whether a received frame goes on: SETUP_SIGNING never does; with a
    /// key, only correctly signed frames and unsigned RADIO_STATUS do.
    fn admit(&self, f: &fc::link::framer::Frame<'_>, peer: Option<SocketAddr>) -> bool {
        let from = || match peer {
            Some(p) => format!("{} (peer {p})", self.name),
            None => self.name.clone(),
        };
        if f.message_id == SETUP_SIGNING_ID {
            self.stats.setup_signing_dropped.fetch_add(1, Ordering::Relaxed);
            eprintln!(
                "gcs: SETUP_SIGNING from system {} on {} not forwarded (keys go over a direct link only)",
                f.system_id,
                from()
            );
            return false;
        }
        let Some(signer) = &self.signer else { return true };
        let refusal = match signer.check(f.raw, f.message_id) {
            Ok(()) => return true,
            Err(r) => r,
        };
        let counter = match refusal {
            Refusal::Unsigned => &self.stats.unsigned,
            Refusal::BadSignature => &self.stats.bad_signature,
            Refusal::Replayed => &self.stats.replayed,
        };
        // The first refusal of each kind is told; the counters tell the rest.
        if counter.fetch_add(1, Ordering::Relaxed) == 0 {
            eprintln!(
                "gcs: dropped {} frame from system {} on {}: {refusal}",
                crate::frame::name_of(f.message_id),
                f.system_id,
                from()
            );
        }
        false
    }

    pub fn sent(&self, bytes: usize) {
        self.stats.tx_frames.fetch_add(1, Ordering::Relaxed);
        self.stats.tx_bytes.fetch_add(bytes as u64, Ordering::Relaxed);
    }
}

/// Frames queued for a serial or TCP link before they are dropped (counted).
pub const LINK_QUEUE: usize = 16384;

/// Open one endpoint: a UDP socket for the routing thread, or the task of
/// a serial or TCP link fed through a queue.
pub fn open(spec: &LinkSpec, wiring: &Wiring) -> std::io::Result<Io> {
    let queue = || mpsc::channel::<Outbound>(LINK_QUEUE);
    Ok(match spec.clone() {
        LinkSpec::Udp(addr) | LinkSpec::UdpOut(addr) => Io::Udp(udp::UdpEndpoint::client(addr)?),
        LinkSpec::UdpIn(addr) => Io::Udp(udp::UdpEndpoint::server(addr, wiring.peer_timeout)?),
        LinkSpec::Tcp(addr) => {
            let (tx, rx) = queue();
            tokio::spawn(tcp::run(addr, wiring.clone(), rx));
            Io::Queue(tx)
        }
        LinkSpec::Serial { path, baud } => {
            let (tx, rx) = queue();
            serial::spawn(path, baud, wiring.clone(), rx);
            Io::Queue(tx)
        }
    })
}
