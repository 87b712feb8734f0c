//! `orchestrator bench sim`: steps per second of the simulators.

use crate::cli::BenchSimArgs;

pub fn run(args: BenchSimArgs) -> anyhow::Result<()> {
    anyhow::bail!("bench sim is being built (scene {}, {} beams)", args.scene, args.beams)
}
