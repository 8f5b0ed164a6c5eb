//! Diagnostic: can the ID world model learn ego-motion from the easy validation windows alone?
//! Trains on the first N−800 windows of <dataset_dir>/id_easy and reports v_fwd / v_θ accuracy on
//! the last 800 every 100 updates. Usage:
//! cargo run --release -p playroom-model --example ego_motion_check -- configs/cpu.toml [--set k=v]...
use model::{Batch, Trainer, thresh_action};
use protocol::Config;
use protocol::dataset::IdSet;
use tch::{Kind, Tensor};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sets: Vec<String> = args.iter().skip(1).filter(|a| *a != "--set").cloned().collect();
    let config = Config::load(std::path::Path::new(&args[0]), &sets)?;
    model::init_torch(1);
    tch::manual_seed(0);
    let set = IdSet::load(&std::path::Path::new(&config.evaluation.dataset_dir).join("id_easy"))?;
    let (h, w) = (config.playroom.image_height as i64, config.playroom.image_width as i64);
    let a = config.action_dim() as i64;
    let n = set.len() as i64;
    let frames = Tensor::from_slice(&set.frames).view([n, 3, h, w, 3]);
    let actions = Tensor::from_slice(&set.actions).view([n, 2, a]);
    let masked = Tensor::from_slice(&set.masked_actions).view([n, 2, a]);
    let mut trainer = Trainer::new(&config, tch::Device::Cpu);
    let train_n = n - 800;
    let b = 32;
    for step in 0..=1500 {
        let idx = Tensor::randint(train_n, [b], (Kind::Int64, tch::Device::Cpu));
        let batch = Batch {
            frames: frames.index_select(0, &idx),
            actions: actions.index_select(0, &idx),
            masked_actions: masked.index_select(0, &idx),
            losses: Tensor::zeros([b, config.policy.horizon as i64], (Kind::Float, tch::Device::Cpu)),
        };
        let l = trainer.train_step(&batch).expect("a finite update");
        if step % 100 == 0 {
            let (mut fwd, mut rot) = (0.0, 0.0);
            tch::no_grad(|| {
                for start in (train_n..n).step_by(100) {
                    let len = (n - start).min(100);
                    let batch = Batch {
                        frames: frames.narrow(0, start, len),
                        actions: actions.narrow(0, start, len),
                        masked_actions: masked.narrow(0, start, len),
                        losses: Tensor::zeros([len, config.policy.horizon as i64], (Kind::Float, tch::Device::Cpu)),
                    };
                    let logits = trainer.models.batch_losses(&batch).id_logits; // [B,A,3]
                    let target = thresh_action(&batch.masked_actions.select(1, 1));
                    let right = logits.argmax(-1, false).eq_tensor(&target).to_kind(Kind::Float);
                    fwd += right.select(1, 0).sum(Kind::Float).double_value(&[]);
                    rot += right.select(1, 1).sum(Kind::Float).double_value(&[]);
                }
            });
            println!("step {step:5}  train loss_id {:.4}  held-out acc v_fwd {:.3} v_theta {:.3}", l.id, fwd / 800.0, rot / 800.0);
        }
    }
    Ok(())
}
