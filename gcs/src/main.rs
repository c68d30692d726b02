//! `gcs`: the Vetor ground-station daemon.

use clap::Parser;
use gcs::api::{self, AppState};
use gcs::clock::Clock;
use gcs::config::{Config, LinkSpec};
use gcs::records::{Records, utc_stamp};
use gcs::station::{Builder, Routing, Station};
use std::sync::Arc;
use std::time::Duration;

// One thread for the API and the station's own work; routing has a thread
// of its own (gcs::router::plane), so neither waits for the other.
#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run(Config::parse()).await {
        eprintln!("gcs: {e}");
        std::process::exit(2);
    }
}

async fn shutdown() {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).expect("SIGTERM handler");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

async fn run(cfg: Config) -> Result<(), String> {
    std::fs::create_dir_all(&cfg.data_dir).map_err(|e| format!("data dir {}: {e}", cfg.data_dir.display()))?;
    if !cfg.http.ip().is_loopback() && !cfg.http_public {
        return Err(format!(
            "--http {}: not a loopback address, so others on the network could reach the API; \
             add --http-public to allow it (every API request then needs the token)",
            cfg.http
        ));
    }
    let env_token = std::env::var(gcs::auth::TOKEN_ENV).ok();
    let sources =
        gcs::auth::Sources { file: cfg.token_file.as_deref(), env: env_token.as_deref(), arg: cfg.token.as_deref() };
    if cfg.token.is_some() && cfg.token_file.is_none() && env_token.is_none() {
        eprintln!("gcs: warning: --token is visible to other users in `ps`; prefer --token-file or GCS_TOKEN");
    }
    let (token, new) = gcs::auth::token(&cfg.data_dir, sources).map_err(|e| format!("API token: {e}"))?;
    if new {
        println!("gcs: API token (stored in {}): {token}", cfg.data_dir.join(gcs::auth::TOKEN_FILE).display());
    }
    let signer = match &cfg.signing_key {
        Some(path) => Some(gcs::signing::Signer::new(gcs::signing::load_key(path)?)),
        None => None,
    };
    let mut sitl = None;
    let (vehicle_link, airframe) = match &cfg.link {
        Some(l) => (l.clone(), "unknown".to_string()),
        None => {
            let key = signer.as_ref().map(|s| s.key());
            let program = cfg.sitl_program.clone().unwrap_or_else(gcs::sitl::default_program);
            let s = gcs::sitl::Sitl::start(
                &program,
                &cfg.data_dir,
                cfg.sitl_airframe,
                cfg.sitl_controller.as_deref(),
                key,
            )?;
            let l = LinkSpec::Udp(s.addr);
            sitl = Some(s);
            (l, cfg.sitl_airframe.name().to_string())
        }
    };
    let mut specs = vec![vehicle_link.clone()];
    if !cfg.no_default_endpoints {
        specs.push("udpout:127.0.0.1:14550".parse()?);
        specs.push("udpin:127.0.0.1:14551".parse()?);
    }
    specs.extend(cfg.endpoints.iter().cloned());

    let peer_timeout = Duration::from_secs_f64(cfg.peer_timeout_s.max(0.5));
    let mut station =
        Builder::new(Routing::Thread, signer.clone(), peer_timeout).map_err(|e| format!("router: {e}"))?;
    for spec in &specs {
        station.open(spec).map_err(|e| format!("endpoint {spec}: {e}"))?;
    }
    let tlog_rx = station.tap("tlog");
    #[cfg(feature = "rerun")]
    let mut live = None;
    if let Some(url) = &cfg.rerun {
        #[cfg(feature = "rerun")]
        {
            live = Some(gcs::rerun_sink::spawn_live(url, station.tap("rerun"))?);
        }
        #[cfg(not(feature = "rerun"))]
        return Err(format!("--rerun {url}: this gcs was built without the rerun feature"));
    }
    let clock = Clock::system();
    let tlog = gcs::tlog::spawn(
        cfg.data_dir.join("tlogs"),
        format!("session-{}", utc_stamp(clock.unix_s())),
        cfg.tlog_rotate_mib << 20,
        tlog_rx,
    )
    .map_err(|e| format!("telemetry log: {e}"))?;
    let Station { hub, endpoints, channels } =
        station.start(cfg.system_id, clock).map_err(|e| format!("router thread: {e}"))?;
    let records = Records::new(cfg.data_dir.join("records"), vehicle_link.to_string(), airframe)
        .map_err(|e| format!("records: {e}"))?;
    #[cfg(feature = "rerun")]
    let records = records.with_rerun(live);
    let state = AppState {
        hub,
        access: Arc::new(api::access::Access {
            token,
            reads_need_token: !cfg.http.ip().is_loopback(),
            hosts: cfg.allow_hosts.clone(),
        }),
        endpoints: Arc::new(endpoints),
        records,
        link: Arc::new(vehicle_link.to_string()),
        signing: signer.is_some(),
        tlog: tlog.status(),
        channels: Arc::new(channels),
        streams: Default::default(),
    };
    let state_public = state.access.reads_need_token;
    let app = api::router(state);
    let listener = tokio::net::TcpListener::bind(cfg.http).await.map_err(|e| format!("HTTP {}: {e}", cfg.http))?;
    println!(
        "gcs: vehicle link {vehicle_link}; routing to {}",
        specs[1..].iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")
    );
    if state_public {
        println!("gcs: the API listens beyond loopback: every API request needs the token");
    }
    if signer.is_some() {
        println!("gcs: MAVLink signing on: own frames signed, unsigned and badly signed frames dropped");
    }
    println!(
        "gcs: dashboard and API on http://{}/ (API under /api/v1)",
        listener.local_addr().map_err(|e| e.to_string())?
    );
    // Open event streams would hold a graceful shutdown forever: Ctrl-C ends it here.
    tokio::select! {
        r = axum::serve(listener, app) => r.map_err(|e| e.to_string())?,
        _ = shutdown() => eprintln!("gcs: stopping"),
    }
    drop(sitl);
    // What came before the stop is on the disk before the process ends.
    tlog.close(Duration::from_secs(3));
    Ok(())
}
