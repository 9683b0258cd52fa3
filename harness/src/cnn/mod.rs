//! The CNN foothold corrector's offline side: dataset, training (candle), evaluation.
use clap::Args;

#[derive(Args, Debug)]
pub struct TrainArgs {}

#[derive(Args, Debug)]
pub struct EvaluateArgs {}

pub fn train(_a: TrainArgs) -> anyhow::Result<()> {
    anyhow::bail!("hyq train: not implemented yet")
}

pub fn evaluate(_a: EvaluateArgs) -> anyhow::Result<()> {
    anyhow::bail!("hyq evaluate: not implemented yet")
}
