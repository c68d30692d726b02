//! `fc-sitl`: the flight controller on the host.
//!
//! - `fc-sitl design`: gains of the thesis's controllers.

use clap::{Parser, Subcommand};
use fc::sitl::design::{self, DesignArgs};

#[derive(Parser, Debug)]
#[command(name = "fc-sitl", version, about = "Vetor flight controller on the host: design tools and SITL vehicle")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the gains, closed-loop poles and Riccati solutions of a controller.
    Design(DesignArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Design(args) => design::run(args),
    };
    match result {
        Ok(text) => print!("{text}"),
        Err(e) => {
            eprintln!("fc-sitl: {e}");
            std::process::exit(2);
        }
    }
}
