//! `learner export`: one checkpoint of a run (the newest valid one by default) as plain safetensors
//! weights — what `actor selfpred --weights` loads, and what PyTorch opens as it is
//! (`playroom.networks`, shared/gym/python). Written to a temporary name and renamed, like checkpoints.

use std::path::PathBuf;

use anyhow::{Context, Result};
use model::Trainer;

use crate::EvalArgs;
use crate::checkpoint;

/// Options of `learner export`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub run: EvalArgs,
    /// Output file (default: DIR/weights.safetensors).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Entry point of `learner export`; returns the file written.
pub fn export(args: &ExportArgs) -> Result<PathBuf> {
    let config = args.run.load_config()?;
    model::init_torch(1);
    let mut trainer = Trainer::new(&config, tch::Device::Cpu);
    let (path, counters, state) = match &args.run.checkpoint {
        Some(path) => {
            let (c, s) = checkpoint::load(path)?;
            (path.clone(), c, s)
        }
        None => checkpoint::newest(&crate::run_dir::checkpoints(&args.run.run_dir))
            .with_context(|| format!("no valid checkpoint in {}", crate::run_dir::checkpoints(&args.run.run_dir).display()))?,
    };
    trainer.load_state(&state).with_context(|| format!("loading {}", path.display()))?;
    let out = args.out.clone().unwrap_or_else(|| args.run.run_dir.join(crate::run_dir::WEIGHTS_SAFETENSORS));
    protocol::atomic::write(&out, &trainer.models.weights_to_bytes()).with_context(|| format!("writing {}", out.display()))?;
    println!("{}: weights of update {} ({}) -> {}", config.model.variant, counters.policy_version, path.display(), out.display());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::Models;

    #[test]
    fn export_writes_the_checkpoints_weights_and_refuses_an_empty_run() {
        let run = tempfile::tempdir().unwrap();
        let config = protocol::testing::smoke(&[]);
        config.write_resolved(run.path()).unwrap();
        let args =
            ExportArgs { run: EvalArgs { run_dir: run.path().to_path_buf(), checkpoint: None, config: None, sets: vec![] }, out: None };
        assert!(export(&args).is_err(), "no checkpoint yet");

        tch::manual_seed(11);
        let trainer = Trainer::new(&config, tch::Device::Cpu);
        let counters = checkpoint::Counters { policy_version: 7, ..Default::default() };
        checkpoint::save(&crate::run_dir::checkpoints(run.path()), &counters, &trainer.state_to_bytes(), 0).unwrap();
        let out = export(&args).unwrap();
        let mut loaded = Models::new(&config, tch::Device::Cpu);
        loaded.load_weights(&std::fs::read(&out).unwrap()).unwrap();
        for ((name, a), (_, b)) in trainer.models.named_variables().iter().zip(loaded.named_variables()) {
            assert!(a.equal(&b), "{name} differs after export");
        }
    }
}
