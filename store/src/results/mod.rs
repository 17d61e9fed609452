//! Results: a job becomes done in the same transaction that writes its checked results and
//! their checksum; runs are read back in canonical order for the report and the digest, after
//! every done job's results were checked against their checksum.
//!
//! Why checksums: SQLite's integrity check proves the file's structure (pages, b-trees,
//! records), not the values in it. Bytes changed inside a blob (a bad sector, a stray write, a
//! copy gone wrong) leave a valid file whose digest and report silently change. Each done
//! job's `jobs.results_checksum` is blake3 over its rows of `runs` and `run_targets` as the
//! digest hashes them, so any such change is found and the job named.
//!
//! Here: `write` (a job's results and its checksum in one transaction), `checksums` (the
//! one encoding the job checksums and the digest hash, the verification, the re-run of
//! damaged jobs), `read` (the runs in canonical order, for the report, the Python package and
//! the merge); the helpers they share.

use crate::*;

mod checksums;
mod read;
mod write;

pub(crate) use checksums::{job_checksum, verify};
pub use read::Verified;

fn corrupt(path: &Path, reason: String) -> StoreError {
    StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    }
}

/// A bitset from a row's length and word-blob columns of a store of schema `version`,
/// checked against each other (the blob inflated to exactly the bytes its length needs).
fn bits(
    r: &rusqlite::Row<'_>,
    columns: (usize, usize),
    place: &values::Place<'_>,
    path: &Path,
    version: u32,
    inflater: &mut blob::Inflater,
) -> Result<BitSet> {
    let raw = raw_bits(r, columns, place, path)?;
    bits_of(raw, place, path, version, inflater)
}

/// A bitset as stored: (column, length, blob), its length checked against the largest MDP.
type RawBits = (&'static str, i64, Vec<u8>);

fn raw_bits(
    r: &rusqlite::Row<'_>,
    (len_col, blob_col): (usize, usize),
    place: &values::Place<'_>,
    path: &Path,
) -> Result<RawBits> {
    let name = if r
        .as_ref()
        .column_name(blob_col)
        .is_ok_and(|n| n.ends_with("visited_states"))
    {
        "visited_states"
    } else {
        "taken_rows"
    };
    let len: i64 = column(r, len_col, place, path)?;
    values::check_bits_len(place, path, name, len)?;
    Ok((name, len, column(r, blob_col, place, path)?))
}

fn bits_of(
    (name, len, blob): RawBits,
    place: &values::Place<'_>,
    path: &Path,
    version: u32,
    inflater: &mut blob::Inflater,
) -> Result<BitSet> {
    let Ok(len) = usize::try_from(len) else {
        return Err(place.corrupt(path, format!("{name}_len {len}")));
    };
    let bytes = values_of(version, blob, len.div_ceil(64) * 8, inflater)
        .map_err(|reason| place.corrupt(path, format!("{name}: {reason}")))?;
    let words =
        blob::u64s(&bytes).map_err(|reason| place.corrupt(path, format!("{name}: {reason}")))?;
    if words.len() != len.div_ceil(64) {
        return Err(place.corrupt(
            path,
            format!(
                "{name}: a bitset of length {len} with {} words",
                words.len()
            ),
        ));
    }
    let bits = BitSet { len, words };
    values::check_bits_within(place, path, name, &bits)?;
    Ok(bits)
}

/// Column `c` of a result row as a `T`, or `Corrupt` naming the table, job, run and column
/// (SQLite stores any type in any column).
fn column<T: rusqlite::types::FromSql>(
    r: &rusqlite::Row<'_>,
    c: usize,
    place: &values::Place<'_>,
    path: &Path,
) -> Result<T> {
    r.get(c).map_err(|e| {
        let name = r.as_ref().column_name(c).unwrap_or("?").to_string();
        place.corrupt(path, format!("{name}: {e}"))
    })
}

/// The most bytes a training-returns blob may inflate to (16 M episodes a run; the paper's
/// runs have 1,000): a damaged blob is refused before it can make the reader allocate more.
const MAX_RETURNS_BYTES: usize = 64 << 20;

/// A curve's or a bitset's blob as its values' bytes, `len` of them: inflated (exactly) in a
/// store of schema version 3 or later; as stored in older ones (the caller checks the length).
fn values_of(
    version: u32,
    blob: Vec<u8>,
    len: usize,
    inflater: &mut blob::Inflater,
) -> Result<Vec<u8>, String> {
    if version < 3 {
        Ok(blob)
    } else {
        inflater.exact(&blob, len)
    }
}

/// The mean of each block of `per_block` consecutive training returns.
fn block_means(returns: &[f64], per_block: usize) -> Vec<f64> {
    if per_block == 0 {
        return Vec::new();
    }
    returns
        .chunks(per_block)
        .map(|b| b.iter().sum::<f64>() / b.len() as f64)
        .collect()
}
