//! The routing table under any sequence of frames from any endpoint and
//! peer, as [`gcs::router::Table`] sees them. Checks after each frame:
//! - nothing goes back out of the endpoint it came in on, but to other
//!   peers of a UDP server when the frame is addressed to one of them;
//! - a broadcast goes to every other endpoint, each once, to all peers;
//! - a frame addressed to a system seen goes only where that system was
//!   seen (its latest `ROUTES_PER_SYSTEM` routes); to one not seen,
//!   everywhere but back.

use super::Bytes;
use gcs::frame::Frame;
use gcs::router::{Peers, Route, Table};
use mavlink::dialects::common as m;
use std::collections::HashMap;
use std::net::SocketAddr;

const ENDPOINTS: [usize; 4] = [1, 2, 3, 4];

pub fn check(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mut t = Table::default();
    // Where each system was seen, kept here the simple way.
    let mut seen: HashMap<u8, Vec<Route>> = HashMap::new();
    let mut steps = 0;
    while !b.is_empty() && steps < 2000 {
        steps += 1;
        let op = b.u8();
        let endpoint = ENDPOINTS[(op & 3) as usize];
        // Endpoints 3 and 4 are UDP servers with peers.
        let peer = (endpoint >= 3).then(|| SocketAddr::from(([127, 0, 0, 1], 5000 + (b.u8() % 12) as u16)));
        let from = Route { endpoint, peer };
        let sys = b.pick(&[1, 255, 254], |b| b.u8());
        let target = b.pick(&[0, 1, 255], |b| b.u8());
        let msg = if op & 4 != 0 {
            m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA::default())
        } else {
            m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA { target_system: target, target_component: 0 })
        };
        let mut frame = Frame::encode(sys, b.u8(), b.u8(), msg);
        frame.source = endpoint;
        t.learn(from, &frame);
        let routes = seen.entry(sys).or_default();
        routes.retain(|r| *r != from);
        routes.insert(0, from);
        routes.truncate(gcs::router::ROUTES_PER_SYSTEM);
        let dest = t.destinations(from, &frame, &ENDPOINTS);
        let eps: Vec<usize> = dest.iter().map(|d| d.0).collect();
        let mut unique = eps.clone();
        unique.dedup();
        assert_eq!(unique, eps, "an endpoint twice: {dest:?}");
        let (tsys, _) = frame.target();
        for (ep, peers) in &dest {
            if *ep == endpoint {
                let Peers::Only(list) = peers else { panic!("back out of {ep} to every peer: {dest:?}") };
                let p = from.peer.expect("only a server's peers can be sent back to");
                assert!(!list.contains(&p), "back to the sender {p}");
            }
            if let Peers::Only(list) = peers {
                assert!(!list.is_empty());
                let routes = &seen[&tsys];
                assert!(list.iter().all(|a| routes.contains(&Route { endpoint: *ep, peer: Some(*a) })));
            }
        }
        match seen.get(&tsys).filter(|_| tsys != 0) {
            None => {
                let want: Vec<(usize, Peers)> =
                    ENDPOINTS.iter().filter(|&&e| e != endpoint).map(|&e| (e, Peers::All)).collect();
                assert_eq!(dest, want, "a frame for nobody known goes everywhere but back");
            }
            Some(routes) => {
                for (ep, _) in &dest {
                    assert!(
                        routes.iter().any(|r| r.endpoint == *ep && *r != from),
                        "to {ep} where {tsys} was never seen"
                    );
                }
                for r in routes.iter().filter(|r| **r != from) {
                    assert!(eps.contains(&r.endpoint), "{tsys} was seen on {r:?} but not sent there: {dest:?}");
                }
            }
        }
    }
}
