//! `indoor export`: an MDP as `states.csv`, `transitions.csv` and `meta.json` (format in
//! docs/export.md).
//!
//! Noise-free, `transitions.csv` is the sparse standard table. With `--sigma` it is the whole
//! δ-environment T_δ, which is dense (every live row reaches every state), so it is written
//! only up to `--max-entries` (rows × states) entries; beyond that the command refuses.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;

use indoor_core::games::StateKind;
use indoor_core::mdp::{ITEM_REWARD, STEP_REWARD, TERMINAL_REWARD};

use crate::model::{self, Built, ModelArgs};

/// Version of the file format described in docs/export.md.
pub const FORMAT_VERSION: u32 = 1;
/// Default limit on the entries of a dense noisy table (about 200 MB of CSV).
const DEFAULT_MAX_DENSE: u64 = 5_000_000;

/// A CSV field in double quotes, inner quotes doubled (RFC 4180).
fn quoted(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Directory to write states.csv, transitions.csv and meta.json into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Largest noisy (dense) table to write, in entries (rows × states).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_DENSE)]
    pub max_entries: u64,
}

pub fn execute(args: &ExportArgs) -> Result<()> {
    let b = model::build(&args.model)?;
    let m = &b.mdp;
    let dense_entries = m.n_rows() as u64 * m.n_states() as u64;
    if b.env.is_some() && dense_entries > args.max_entries {
        bail!(
            "--sigma: the noisy table of {} is dense, {} rows x {} states = {} entries, more than --max-entries {}: raise --max-entries to write it anyway, or export without --sigma for the sparse standard table",
            m.name,
            m.n_rows(),
            m.n_states(),
            dense_entries,
            args.max_entries
        );
    }
    let dir = &args.out;
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    write_states(&b, &dir.join("states.csv"))?;
    let written = write_transitions(&b, &dir.join("transitions.csv"))?;
    write_meta(&b, written, &dir.join("meta.json"))?;
    say!(
        "wrote {} states, {} transitions ({}) to {}",
        m.n_states(),
        written,
        if b.env.is_some() {
            "dense noisy table"
        } else {
            "sparse standard table"
        },
        dir.display()
    );
    Ok(())
}

fn create(path: &Path) -> Result<BufWriter<File>> {
    let f = File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(BufWriter::new(f))
}

fn write_states(b: &Built, path: &Path) -> Result<()> {
    let m = &b.mdp;
    let mut w = create(path)?;
    writeln!(w, "state,kind,items,contents")?;
    for s in 0..m.n_states() {
        writeln!(
            w,
            "{s},{},{},{}",
            m.kind[s].name(),
            m.items[s],
            quoted(&m.game.describe(m.code[s]))
        )?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Writes the table; returns the number of entries (lines after the header).
fn write_transitions(b: &Built, path: &Path) -> Result<u64> {
    let m = &b.mdp;
    let names = m.game.action_names();
    let mut w = create(path)?;
    writeln!(w, "state,action,next_state,probability,reward")?;
    let mut written = 0u64;
    for s in 0..m.n_states() {
        for r in m.rows(s) {
            let action = names[m.row_action[r] as usize];
            match &b.env {
                None => {
                    for e in m.entries(r) {
                        writeln!(
                            w,
                            "{s},{action},{},{},{}",
                            m.next[e], m.prob[e], m.reward[e]
                        )?;
                        written += 1;
                    }
                }
                Some(env) => {
                    for (j, p) in env.dense_row(m, r).into_iter().enumerate() {
                        writeln!(w, "{s},{action},{j},{p},{}", m.reward_of(s, j))?;
                        written += 1;
                    }
                }
            }
        }
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(written)
}

fn write_meta(b: &Built, transitions: u64, path: &Path) -> Result<()> {
    let m = &b.mdp;
    let noise = b.env.as_ref().map(|env| {
        json!({
            "sigma": b.sigma,
            "seed": b.seed,
            "digest": model::noise_digest(m, env),
            "table": "dense: every live (state, action) row lists all states",
            "formula": "T(s'|s,a) = (n p(s'|s,a) + |delta(s,a,s')|) / (n + sum_j |delta(s,a,j)|), n = states, delta ~ Normal(0, sigma)",
        })
    });
    let meta = json!({
        "format": "indoor-mdp-export",
        "format_version": FORMAT_VERSION,
        "generator": format!("indoor {}", env!("CARGO_PKG_VERSION")),
        "game": m.game_kind(),
        "layout": b.layout.name,
        "width": b.layout.width,
        "height": b.layout.height,
        "dynamics": m.dynamics.to_string(),
        "fidelity": b.fidelity.to_string(),
        "sigma": b.sigma,
        "seed": b.seed,
        "noise": noise,
        "mdp_identity": format!("{:016x}", m.identity),
        "states": m.n_states(),
        "live": m.count(StateKind::Live),
        "terminal_win": m.count(StateKind::Win),
        "terminal_lose": m.count(StateKind::Lose),
        "rows": m.n_rows(),
        "nonzeros": m.n_entries(),
        "transitions": transitions,
        "start_state": 0,
        "actions": m.game.action_names(),
        "reward": {
            "step": STEP_REWARD,
            "item": ITEM_REWARD,
            "win": TERMINAL_REWARD,
            "lose": -TERMINAL_REWARD,
            "definition": "r(s,a,s') = -1 + 10 * max(0, items(s) - items(s')) + (500 if s' is win, -500 if s' is lose, else 0)",
        },
        "coordinates": "positions are col,row of the layout text, 0-based, row 0 = first line, walls included",
        "files": {
            "states.csv": "state,kind,items,contents: kind live|win|lose, items = food or bricks left, contents quoted",
            "transitions.csv": "state,action,next_state,probability,reward: one line per (state, action, next state) with probability > 0 (noise-free) or every next state (noisy)",
        },
    });
    let mut w = create(path)?;
    serde_json::to_writer_pretty(&mut w, &meta)?;
    writeln!(w)?;
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
