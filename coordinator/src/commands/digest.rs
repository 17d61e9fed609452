//! `indoor digest [STORE]`: one hash over all results of a store in canonical order (its last
//! line); equal for the same sweep however it was run (workers, kills, resumes, machines).

use anyhow::Result;

use crate::commands::StoreArgs;
use indoor_store::Store;

pub fn execute(args: &StoreArgs) -> Result<()> {
    let path = args.path()?;
    let store = Store::open_read_only(&path)?;
    let counts = store.counts()?;
    say!("{} of {} jobs done", counts.done, counts.total());
    say!("{}", store.digest()?);
    Ok(())
}
