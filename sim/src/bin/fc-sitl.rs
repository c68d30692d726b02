//! `fc-sitl`: the flight controller on the host.
//!
//! - `fc-sitl run`: the SITL vehicle on UDP (and serial), for QGroundControl,
//!   MAVProxy, pymavlink or the `gcs` daemon;
//! - `fc-sitl hil-plant`: the plant for firmware in the loop (QEMU), with
//!   ground stations linked to the firmware through it;
//! - `fc-sitl fly`: an offline lockstep flight of a scenario, with metrics;
//! - `fc-sitl design`: gains of the thesis's controllers (and document 001's);
//! - `fc-sitl compare`: every controller on every airframe, as a table and plots;
//! - `fc-sitl sweep`: Monte-Carlo flights over model error;
//! - `fc-sitl identify`: the vehicle's inertias and motor lag from its flight records;
//! - `fc-sitl reproduce`: the documents' figures, and a step through the layers of realism;
//! - `fc-sitl params`: the parameter table.

use clap::{Parser, Subcommand};
use sim::compare::{self, CompareArgs};
use sim::design::{self, DesignArgs};
use sim::fly::{self, FlyArgs};
use sim::hil_plant::{self, HilPlantArgs};
use sim::identify::{self, IdentifyArgs};
use sim::metadata::{self, MetadataArgs};
use sim::reproduce::{self, ReproduceArgs};
use sim::run::{self, RunArgs};
use sim::sweep::{self, SweepArgs};

#[derive(Parser, Debug)]
#[command(name = "fc-sitl", version, about = "Vetor flight controller on the host: SITL vehicle, flights and design")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the SITL vehicle on a MAVLink link.
    Run(RunArgs),
    /// Run the plant for firmware in the loop, linked to the firmware's UART over TCP.
    HilPlant(HilPlantArgs),
    /// Fly a scenario offline (lockstep) and print per-axis metrics.
    Fly(FlyArgs),
    /// Print the gains, closed-loop poles and Riccati solutions of a controller.
    Design(DesignArgs),
    /// Every controller on every airframe over the scenario set: a table (CSV, Markdown) and plots.
    Compare(CompareArgs),
    /// Monte-Carlo flights over model error, the controller designed on the nominal airframe.
    Sweep(SweepArgs),
    /// The vehicle's inertias, motor lag and delay from its flight records, with intervals.
    Identify(IdentifyArgs),
    /// The documents' figures as PNG with their metrics and corrections, and a roll step through the layers of realism.
    Reproduce(ReproduceArgs),
    /// Write the component metadata files the vehicle serves over MAVLink FTP (from the parameter table).
    Metadata(MetadataArgs),
    /// Print the parameter table.
    Params {
        /// As JSON (the only format).
        #[arg(long)]
        json: bool,
    },
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(args) => run::run(args),
        Command::HilPlant(args) => hil_plant::run(args),
        Command::Fly(args) => fly::run(args),
        Command::Design(args) => design::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::Identify(args) => identify::run(args),
        Command::Metadata(args) => metadata::run(args),
        Command::Params { .. } => Ok(sim::params_json()),
    };
    match result {
        Ok(text) => print!("{text}"),
        Err(e) => {
            eprintln!("fc-sitl: {e}");
            std::process::exit(2);
        }
    }
}
