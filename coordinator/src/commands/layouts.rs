//! `indoor layouts`: the built-in layouts with their game, size, pieces, default dynamics and
//! state count.

use std::io::Write;

use anyhow::{Result, anyhow};

use indoor_core::games::Dynamics;
use indoor_core::layout::{BUILTIN, GameKind, Layout};
use indoor_core::mdp::Mdp;

use crate::model::layout_error;

/// `indoor layouts`: name, game, size, pieces, default dynamics and its state count.
pub fn execute() -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<6} {:<9} {:>7}  {:<18} {:<14} {:>7}",
        "name", "game", "size", "pieces", "default", "states"
    )?;
    for (name, text) in BUILTIN {
        let layout = Layout::parse(name, text).map_err(|e| layout_error(&e))?;
        let count = |c: u8| layout.find(c).len();
        let pieces = match layout.game {
            GameKind::Pacman => format!("{} food, 1 ghost", count(b'.')),
            GameKind::Pong => "2 paddles, 1 ball".to_string(),
            GameKind::Breakout => {
                let n = count(b'B') / 3;
                format!("{n} brick{}", if n == 1 { "" } else { "s" })
            }
        };
        let dynamics = Dynamics::default_for(layout.game);
        let mdp = Mdp::build(&layout, dynamics).map_err(|e| anyhow!("{e}"))?;
        writeln!(
            out,
            "{:<6} {:<9} {:>7}  {:<18} {:<14} {:>7}",
            name,
            layout.game.to_string(),
            format!("{}x{}", layout.width, layout.height),
            pieces,
            dynamics.to_string(),
            mdp.n_states()
        )?;
    }
    writeln!(
        out,
        "(sizes are width x height in cells, walls included; the files are configs/layouts/NAME.lay)"
    )?;
    Ok(())
}
