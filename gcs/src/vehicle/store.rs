//! The vehicle store: the latest message of each type per (system,
//! component), with its count and measured rate, and the vehicle's state
//! ([`VehicleState`]). One task owns both and answers typed queries (an
//! actor), so the router never waits on readers and no lock is shared.
//!
//! Bounded whatever is sent to the station: at most [`MAX_ENTRIES`]
//! entries (the longest silent gives way, never one of the vehicle's), each
//! history growing only as its message comes, and entries silent for
//! [`MAX_AGE`] forgotten; so `/api/v1/messages` answers in bounded time and size.

use super::state::{ParamEntry, VehicleState};
use crate::clock::Clock;
use crate::frame::Frame;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

/// Arrival times kept per message type for the rate.
const RATE_WINDOW: usize = 256;
const RATE_SPAN: Duration = Duration::from_secs(2);
/// Entries kept at most: every message of the vehicle and its ground
/// stations many times over.
pub const MAX_ENTRIES: usize = 1024;
/// Entries silent this long are forgotten.
pub const MAX_AGE: Duration = Duration::from_secs(60);

#[derive(Debug)]
struct Entry {
    latest: Arc<Frame>,
    count: u64,
    arrivals: VecDeque<Instant>,
}

impl Entry {
    fn rate_hz(&self, now: Instant) -> f64 {
        let recent: Vec<&Instant> = self.arrivals.iter().filter(|t| now.duration_since(**t) < RATE_SPAN).collect();
        match (recent.first(), recent.last()) {
            (Some(a), Some(b)) if recent.len() >= 2 => {
                let span = b.duration_since(**a).as_secs_f64();
                if span > 0.0 { (recent.len() - 1) as f64 / span } else { 0.0 }
            }
            _ => 0.0,
        }
    }

    fn summary(&self, now: Instant) -> MessageSummary {
        MessageSummary {
            latest: self.latest.clone(),
            count: self.count,
            rate_hz: self.rate_hz(now),
            age: self.arrivals.back().map(|t| now.duration_since(*t)).unwrap_or_default(),
        }
    }
}

/// One message type of one sender, as the store keeps it.
#[derive(Clone, Debug)]
pub struct MessageSummary {
    pub latest: Arc<Frame>,
    pub count: u64,
    /// Over the last [`RATE_SPAN`].
    pub rate_hz: f64,
    /// Since the latest.
    pub age: Duration,
}

type Ask = Box<dyn FnOnce(&VehicleState) + Send>;

enum Query {
    All(oneshot::Sender<Vec<MessageSummary>>),
    ByName(String, oneshot::Sender<Vec<MessageSummary>>),
    Latest(u32, oneshot::Sender<Option<Arc<Frame>>>),
    Vehicle(Ask),
}

/// A handle to the store task.
#[derive(Clone, Debug)]
pub struct Store {
    queries: mpsc::Sender<Query>,
    clock: Clock,
}

impl std::fmt::Debug for Query {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Query")
    }
}

impl Store {
    /// Start the task; it reads frames from `frames` and time from `clock`.
    pub fn spawn(mut frames: mpsc::Receiver<Arc<Frame>>, clock: Clock) -> Self {
        let (tx, mut queries) = mpsc::channel::<Query>(64);
        tokio::spawn(async move {
            let mut map: BTreeMap<(u8, u8, u32), Entry> = BTreeMap::new();
            let mut vehicle = VehicleState::default();
            let mut last_sweep = clock.now();
            loop {
                tokio::select! {
                    f = frames.recv() => {
                        let Some(f) = f else { return };
                        vehicle.update(&f, &clock);
                        let now = clock.now();
                        if now.duration_since(last_sweep) > Duration::from_secs(1) {
                            map.retain(|_, e| e.arrivals.back().is_some_and(|t| now.duration_since(*t) < MAX_AGE));
                            last_sweep = now;
                        }
                        let key = (f.system_id, f.component_id, f.message_id);
                        if !map.contains_key(&key) && map.len() >= MAX_ENTRIES {
                            // Room for it: the longest silent entry not from the vehicle link goes.
                            let victim = map
                                .iter()
                                .filter(|(_, e)| !e.latest.from_vehicle_link())
                                .min_by_key(|(_, e)| e.arrivals.back().copied())
                                .map(|(k, _)| *k);
                            match victim {
                                Some(k) => { map.remove(&k); }
                                None if !f.from_vehicle_link() => continue,
                                None => {
                                    let k = map.iter().min_by_key(|(_, e)| e.arrivals.back().copied()).map(|(k, _)| *k);
                                    if let Some(k) = k { map.remove(&k); }
                                }
                            }
                        }
                        let e = map.entry(key).or_insert_with(|| Entry {
                            latest: f.clone(),
                            count: 0,
                            // Grown as the message comes: one sent once costs one slot.
                            arrivals: VecDeque::new(),
                        });
                        e.latest = f;
                        e.count += 1;
                        if e.arrivals.len() == RATE_WINDOW {
                            e.arrivals.pop_front();
                        }
                        e.arrivals.push_back(now);
                    }
                    q = queries.recv() => {
                        let Some(q) = q else { return };
                        let now = clock.now();
                        match q {
                            Query::All(reply) => { let _ = reply.send(map.values().map(|e| e.summary(now)).collect()); }
                            Query::Vehicle(ask) => ask(&vehicle),
                            Query::ByName(name, reply) => {
                                let v = map.values().filter(|e| e.latest.name().eq_ignore_ascii_case(&name)).map(|e| e.summary(now)).collect();
                                let _ = reply.send(v);
                            }
                            Query::Latest(id, reply) => {
                                let f = map.values().filter(|e| e.latest.message_id == id).max_by_key(|e| e.arrivals.back().copied()).map(|e| e.latest.clone());
                                let _ = reply.send(f);
                            }
                        }
                    }
                }
            }
        });
        Self { queries: tx, clock }
    }

    pub fn clock(&self) -> Clock {
        self.clock
    }

    pub async fn all(&self) -> Vec<MessageSummary> {
        let (tx, rx) = oneshot::channel();
        let _ = self.queries.send(Query::All(tx)).await;
        rx.await.unwrap_or_default()
    }

    pub async fn by_name(&self, name: &str) -> Vec<MessageSummary> {
        let (tx, rx) = oneshot::channel();
        let _ = self.queries.send(Query::ByName(name.into(), tx)).await;
        rx.await.unwrap_or_default()
    }

    /// The newest frame of a message id from any source.
    pub async fn latest(&self, id: u32) -> Option<Arc<Frame>> {
        let (tx, rx) = oneshot::channel();
        let _ = self.queries.send(Query::Latest(id, tx)).await;
        rx.await.ok().flatten()
    }

    /// `f` of the vehicle's state, read in the store's task (`None` once it is gone).
    pub async fn ask<T: Send + 'static>(&self, f: impl FnOnce(&VehicleState) -> T + Send + 'static) -> Option<T> {
        let (tx, rx) = oneshot::channel();
        let ask: Ask = Box::new(move |s| {
            let _ = tx.send(f(s));
        });
        self.queries.send(Query::Vehicle(ask)).await.ok()?;
        rx.await.ok()
    }

    /// A copy of the vehicle's whole state.
    pub async fn vehicle(&self) -> VehicleState {
        self.ask(VehicleState::clone).await.unwrap_or_default()
    }

    /// The vehicle's (system, component), once a heartbeat was seen.
    pub async fn vehicle_id(&self) -> Option<(u8, u8)> {
        self.ask(|s| s.heartbeat.as_ref().map(|h| (h.system_id, h.component_id))).await.flatten()
    }

    /// Whether the vehicle's last heartbeat says it is armed.
    pub async fn armed(&self) -> bool {
        self.ask(VehicleState::armed).await.unwrap_or(false)
    }

    /// A parameter's cached value.
    pub async fn param(&self, name: &'static str) -> Option<ParamEntry> {
        self.ask(move |s| s.param(name).cloned()).await.flatten()
    }
}
