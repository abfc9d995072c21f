//! The `lacelab` command line: one subcommand per pipeline stage, each a thin layer over the
//! library crates. Only this binary (and the app) print or touch the terminal.

// The binary is where printing belongs.
#![allow(clippy::print_stdout, clippy::print_stderr)]

mod cli;

use clap::{Parser, Subcommand};

/// Subjective-evaluation experiments on lace and woven curtains.
#[derive(Debug, Parser)]
#[command(name = "lacelab", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the bundled experiment end to end, headless.
    Demo(cli::demo::Args),
    /// Fit the woven BTDF to goniometric CSV or Klems XML data.
    Fit(cli::fit::Args),
    /// Summarise an LBNL Klems BSDF XML file.
    BsdfInfo(cli::bsdf_info::Args),
    /// Make measurements (synthetic goniometer data).
    Measure(cli::measure::Args),
    /// Bake a fitted BTDF into a 2D lookup table.
    Lut(cli::lut::Args),
    /// Simulate a cloth scene.
    Simulate(cli::simulate::Args),
    /// Render a cloth animation with a fabric's look (realtime GPU or accurate CPU path).
    Render(cli::render::Args),
    /// Simulate and render every stimulus of an experiment.
    Bake(cli::bake::Args),
    /// Run a rating session (headless with --answers).
    Session(cli::session::Args),
    /// Run the rating session in participants' browsers (responses in SQLite or PostgreSQL).
    Serve(cli::serve::Args),
    /// Write an online session store out as the window's CSV and metadata files.
    Export(cli::export::Args),
    /// Simulated observers.
    Observers(cli::observers::Args),
    /// Analyse a responses CSV (Scheffé paired comparison).
    Analyze(cli::analyze::Args),
    /// The curtain catalogue: animations, optics, KES values and predicted impressions per fabric.
    Catalog(cli::catalog::Args),
    /// Export or apply the optic→motion model.
    Model(cli::model::Args),
    /// The cheapest settings that meet given accuracies, from the measured trade-off curves.
    Plan(cli::plan::Args),
    /// Measure each stage's quality knob: cost against error.
    Tradeoff(cli::tradeoff::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => cli::demo::run(args),
        Command::Fit(args) => cli::fit::run(args),
        Command::BsdfInfo(args) => cli::bsdf_info::run(args),
        Command::Measure(args) => cli::measure::run(args),
        Command::Lut(args) => cli::lut::run(args),
        Command::Simulate(args) => cli::simulate::run(args),
        Command::Render(args) => cli::render::run(args),
        Command::Bake(args) => cli::bake::run(args),
        Command::Session(args) => cli::session::run(args),
        Command::Serve(args) => cli::serve::run(args),
        Command::Export(args) => cli::export::run(args),
        Command::Observers(args) => cli::observers::run(args),
        Command::Analyze(args) => cli::analyze::run(args),
        Command::Catalog(args) => cli::catalog::run(args),
        Command::Model(args) => cli::model::run(args),
        Command::Plan(args) => cli::plan::run(args),
        Command::Tradeoff(args) => cli::tradeoff::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
