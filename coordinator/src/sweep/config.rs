//! Reading a sweep file: the text, `--set` overrides, and layouts named by built-in name or
//! by a path (relative to the sweep file's folder, then to the working directory), read by
//! the command line's one layout reader.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use indoor_core::layout::Layout;
use indoor_core::plan::{Shard, Sweep, parse_sweep};

use crate::model::load_layout_in;

/// The sweep file used when none is named.
pub const DEFAULT_SWEEP: &str = "configs/quick.toml";

/// The sweep file named on the command line, or the default one.
pub fn sweep_path(arg: &Option<PathBuf>) -> PathBuf {
    arg.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_SWEEP))
}

/// A parsed sweep with the text it came from.
pub struct LoadedSweep {
    pub text: String,
    pub overrides: Vec<String>,
    pub sweep: Sweep,
}

pub fn load_sweep(path: &Path, overrides: &[String]) -> Result<LoadedSweep> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read sweep file {}", path.display()))?;
    let sweep = parse_sweep_file(path, &text, overrides)?;
    Ok(LoadedSweep {
        text,
        overrides: overrides.to_vec(),
        sweep,
    })
}

/// Parses a sweep file's text; layout files resolve relative to `path`'s folder first.
pub fn parse_sweep_file(path: &Path, text: &str, overrides: &[String]) -> Result<Sweep> {
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let resolve = |name: &str| -> Result<Layout, String> {
        load_layout_in(name, &[&folder, Path::new("")]).map_err(|e| format!("{e:#}"))
    };
    Ok(parse_sweep(
        &path.display().to_string(),
        text,
        overrides,
        &resolve,
    )?)
}

/// A sweep's id: names its iceoryx2 services, so two sweeps (or two stores of one sweep)
/// never meet. Derived from the fingerprint and the store path.
pub fn sweep_id(sweep: &Sweep) -> String {
    sweep_id_of(&sweep.fingerprint(), Path::new(&sweep.store))
}

/// The sweep id of a store from the sweep's fingerprint (so each shard store, and a merged
/// store, has an id of its own: two shards on one node never share a bus).
pub fn sweep_id_of(fingerprint: &str, store: &Path) -> String {
    let store = std::path::absolute(store).unwrap_or_else(|_| store.to_path_buf());
    let text = format!("{fingerprint}|{}", store.display());
    format!("s{}", &blake3::hash(text.as_bytes()).to_hex()[..15])
}

/// The default store of one shard: beside the sweep's store, `runs/quick.sqlite` →
/// `runs/quick.shard-1-of-3.sqlite` (indices from 0, as `--shard` counts them).
pub fn shard_store_path(store: &Path, shard: Shard) -> PathBuf {
    let stem = store
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    let ext = store
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    store.with_file_name(format!(
        "{stem}.shard-{}-of-{}{ext}",
        shard.index, shard.count
    ))
}
