use clap::Subcommand;
#[derive(Subcommand, Debug)]
pub enum TemplatesCmd {}
pub fn run(cmd: TemplatesCmd) -> anyhow::Result<()> { match cmd {} }
