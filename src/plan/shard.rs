//! Shards: a sweep's jobs split for several machines.

use serde::{Deserialize, Serialize};

use super::{Job, Plan, Sweep};

/// One part of a sweep split for several machines: shard `index` of `count`, 0-based
/// (`0/3`, `1/3`, `2/3`), the numbering of a Slurm array's `SLURM_ARRAY_TASK_ID` with
/// `--array=0-(count-1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

/// A shard spec that is not `I/N` with 0 <= I < N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {given:?}: {reason}")]
pub struct ShardError {
    pub given: String,
    pub reason: String,
}

impl std::str::FromStr for Shard {
    type Err = ShardError;

    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let err = |reason: &str| ShardError {
            given: s.to_string(),
            reason: reason.to_string(),
        };
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| err("expected I/N, e.g. 0/3 (shards are numbered from 0)"))?;
        let index: u32 = i
            .trim()
            .parse()
            .map_err(|_| err("the index I of I/N is not a whole number"))?;
        let count: u32 = n
            .trim()
            .parse()
            .map_err(|_| err("the count N of I/N is not a whole number"))?;
        if count == 0 {
            return Err(err("the count N must be at least 1"));
        }
        if index >= count {
            return Err(err(&format!(
                "the index must be below the count: shards of {count} are 0/{count} to {}/{count}",
                count - 1
            )));
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard (0 .. count) a job belongs to. A pure function of what identifies the job: its
/// layout and the block of seeds it holds (`first_seed / seeds_per_job`), never of its
/// position in the plan. Within a layout the blocks go round-robin over the shards, from an
/// offset hashed from the layout's name, so every shard gets a near-equal share of every
/// layout's (similar-cost) blocks, and layouts start on different shards.
///
/// Stable under growth: adding seeds adds blocks with higher numbers and moves no existing
/// job (a job whose seed block is completed keeps its block number, hence its shard);
/// adding a layout moves no job of another layout.
pub fn shard_of(layout: &str, first_seed: u64, seeds_per_job: u64, count: u32) -> u32 {
    assert!(
        count > 0 && seeds_per_job > 0,
        "shard_of: count and seeds_per_job >= 1"
    );
    let hash = blake3::hash(layout.as_bytes());
    let offset = u64::from_le_bytes(hash.as_bytes()[..8].try_into().expect("8 bytes"));
    let n = count as u64;
    let block = first_seed / seeds_per_job;
    ((offset % n + block % n) % n) as u32
}

impl Sweep {
    /// The shard a job of this sweep belongs to (see [`shard_of`]).
    pub fn shard_of_job(&self, job: &Job, count: u32) -> u32 {
        let first = &job.runs[0];
        shard_of(
            first.train.layout_name(),
            first.seed,
            self.seeds_per_job,
            count,
        )
    }

    /// The jobs of one shard with their ordinals in the whole plan (so that the shards'
    /// stores merged give the order of a single-machine store).
    pub fn shard_jobs<'p>(&self, plan: &'p Plan, shard: Shard) -> Vec<(u64, &'p Job)> {
        plan.jobs
            .iter()
            .enumerate()
            .filter(|(_, j)| self.shard_of_job(j, shard.count) == shard.index)
            .map(|(i, j)| (i as u64, j))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_specs_parse_and_bad_ones_name_the_value() {
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
        assert_eq!("0/1".parse::<Shard>().unwrap().to_string(), "0/1");
        for bad in ["3/3", "0/0", "1/0", "x/3", "1", "-1/3", "1/3/4", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn blocks_go_round_robin_per_layout_and_adding_seeds_moves_nothing() {
        for count in 1..6u32 {
            let mut per_shard = vec![0u32; count as usize];
            for block in 0..(4 * count as u64) {
                let s = shard_of("v2", block * 5, 5, count);
                assert!(s < count);
                per_shard[s as usize] += 1;
                // A later, larger sweep (more seeds) puts the same block on the same shard.
                assert_eq!(s, shard_of("v2", block * 5, 5, count));
            }
            assert!(per_shard.iter().all(|&n| n == 4), "{per_shard:?}");
        }
        // Consecutive blocks of a layout land on consecutive shards.
        let a = shard_of("p1", 0, 5, 3);
        assert_eq!(shard_of("p1", 5, 5, 3), (a + 1) % 3);
        assert_eq!(shard_of("p1", 15, 5, 3), a);
    }
}
