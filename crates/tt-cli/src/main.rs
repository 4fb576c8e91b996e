//! `tt`: fit, compress and render TensorTextures (Vasilescu & Terzopoulos 2004) from BTF image folders.
//!
//! A thin binary: `commands/` holds one file per subcommand (its clap arguments and a `run` that calls one
//! `tt_report` job), `present` prints the jobs' summaries, `progress` draws bars. No numerics live here.
//! A new subcommand is one file under `commands/` plus one variant (and its dispatch arm) below.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

mod commands;
mod present;
mod progress;

use std::process::ExitCode;
use tt_io::budget::MemoryBudget;

use clap::{Parser, Subcommand};

use commands::{compress, demo, eval, fit, info, render, synth, view};

const CONVENTIONS: &str = "\
Conventions: angles are in degrees, given as θ,φ. θ is the polar angle from the surface normal (0 at the
normal, below 90). φ is the azimuth counter-clockwise from the texture's +x axis (image columns); texture +y
points up the image (row 0 is the top). View directions point from the surface to the camera, light directions
from the surface to the light.";

/// TensorTextures: multilinear BTF models from image folders, rendered under any view and light.
#[derive(Debug, Parser)]
#[command(name = "tt", version, about, after_help = CONVENTIONS)]
pub struct Cli {
    /// Hide progress bars (they are also hidden when stderr is not a terminal).
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// Memory budget, e.g. 512M, 4G or 1.5GiB (binary units): inputs needing more are refused before any heavy
    /// work (default: the machine's available memory).
    #[arg(long, global = true, value_name = "SIZE", value_parser = tt_io::budget::parse_size)]
    pub memory: Option<u64>,
    /// The subcommand to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Fit a TensorTexture to a folder of BTF images (full rank unless ranks are given).
    #[command(after_help = CONVENTIONS)]
    Fit(fit::FitArgs),
    /// Reduce the ranks of a stored model without the original images (HOOI on its basis).
    Compress(compress::CompressArgs),
    /// Render a model under a view and a light, on a plane (eq. 8) or a curved surface (eq. 9).
    #[command(after_help = CONVENTIONS)]
    Render(render::RenderArgs),
    /// Compare a model's renders with a folder of reference images (which may lie at novel directions).
    Eval(eval::EvalArgs),
    /// Describe a model file.
    Info(info::InfoArgs),
    /// Write a synthetic BTF image set (procedural mesostructure, ray-cast with parallax and shadows).
    #[command(after_help = CONVENTIONS)]
    Synth(synth::SynthArgs),
    /// Run the whole pipeline on built-in synthetic data: synth, fit, compress, render, eval.
    Demo(demo::DemoArgs),
    /// Serve an interactive WebGL2 viewer of a model on 127.0.0.1 (drag the light, shift-drag the view).
    #[command(after_help = CONVENTIONS)]
    View(view::ViewArgs),
}

/// Runs one parsed command line.
fn run(cli: Cli) -> anyhow::Result<()> {
    let bars = progress::Bars::new(cli.quiet);
    // The one memory budget of this run, passed to every job: --memory, else the available memory now.
    let memory = cli.memory.map_or_else(MemoryBudget::default, MemoryBudget::new);
    match &cli.command {
        Command::Fit(a) => fit::run(a, &bars, memory),
        Command::Compress(a) => compress::run(a, &bars, memory),
        Command::Render(a) => render::run(a, &bars, memory),
        Command::Eval(a) => eval::run(a, &bars, memory),
        Command::Info(a) => info::run(a, memory),
        Command::Synth(a) => synth::run(a, &bars),
        Command::Demo(a) => demo::run(a, &bars, memory),
        Command::View(a) => view::run(a, memory),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, each said once: the library's errors already name their cause in their own
/// message (`cannot open: No such file or directory`), so a cause whose text is already there is not repeated.
fn report(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if msg.is_empty() {
            msg = c;
        } else if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_each_cause_once() {
        // A library error that names its source in its message, as tt-io's do, under a context that does not.
        #[derive(Debug)]
        struct Open {
            source: std::io::Error,
        }
        impl std::fmt::Display for Open {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "m.safetensors: cannot open: {}", self.source)
            }
        }
        impl std::error::Error for Open {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.source)
            }
        }
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = anyhow::Error::new(Open { source: io }).context("cannot render");
        assert_eq!(report(&e), "cannot render: m.safetensors: cannot open: No such file or directory");
        let plain = anyhow::anyhow!("bad input").context("loading x");
        assert_eq!(report(&plain), "loading x: bad input");
    }

    #[test]
    fn cli_is_well_formed() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
