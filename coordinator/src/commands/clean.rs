//! `indoor clean [--dry-run]`: removes the iceoryx2 files (shared memory, node and service
//! files) of sweeps on this machine whose processes are all gone: a killed sweep's stay
//! until that sweep is resumed, and a sweep whose store is damaged never is. A sweep with a
//! live process, or one that may be starting, is listed as kept and left alone.

use anyhow::Result;
use clap::Args;

use indoor_bus::{SweepState, remove_leftovers, sweeps_with_files};

#[derive(Debug, Args)]
pub struct CleanArgs {
    /// List what would be removed, remove nothing.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn execute(args: &CleanArgs) -> Result<()> {
    let sweeps = sweeps_with_files()?;
    for s in &sweeps {
        if let SweepState::Live(pids) = &s.state {
            let pids: Vec<String> = pids.iter().map(i32::to_string).collect();
            say!(
                "kept     {} ({} files; live processes {})",
                s.sweep_id,
                s.files,
                pids.join(", ")
            );
        } else if let SweepState::Unsure(why) = &s.state {
            say!("kept     {} ({} files; {why})", s.sweep_id, s.files);
        }
    }
    let dead = sweeps
        .iter()
        .filter(|s| matches!(s.state, SweepState::Dead { .. }));
    if args.dry_run {
        let mut n = 0;
        for s in dead {
            n += 1;
            say!(
                "would remove {} ({} files, {} bytes{})",
                s.sweep_id,
                s.files,
                s.bytes,
                dead_nodes(&s.state)
            );
        }
        say!("{n} dead sweeps; nothing removed (--dry-run)");
        return Ok(());
    }
    // Each sweep is checked again just before its files go (it may have been resumed).
    let removed = remove_leftovers()?;
    for s in &removed {
        say!(
            "removed  {} ({} files{})",
            s.sweep_id,
            s.files,
            dead_nodes(&s.state)
        );
    }
    say!("{} dead sweeps cleaned", removed.len());
    Ok(())
}

fn dead_nodes(state: &SweepState) -> String {
    match state {
        SweepState::Dead { dead_nodes } if *dead_nodes > 0 => {
            format!("; {dead_nodes} nodes of killed processes")
        }
        _ => String::new(),
    }
}
