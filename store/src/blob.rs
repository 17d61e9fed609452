//! Blob encodings of the store: little-endian f32 and u64 arrays, zlib-compressed from
//! schema version 3 on, and the digest's value hashing.

use rusqlite::types::ValueRef;

/// A blob compressed as a zlib stream (RFC 1950: `zlib.decompress` in Python reads it).
/// Level 6: the curves of the paper's protocol deflate to 72 % at every level from 1 to 9
/// (measured), and 6 is miniz's default speed.
pub fn zlib(bytes: &[u8]) -> Vec<u8> {
    miniz_oxide::deflate::compress_to_vec_zlib(bytes, 6)
}

/// A zlib stream inflated, refusing (before allocating it) any output above `limit` bytes:
/// a damaged or hostile blob cannot make the reader allocate more than its value can hold.
pub fn unzlib(blob: &[u8], limit: usize) -> Result<Vec<u8>, String> {
    use miniz_oxide::inflate::{TINFLStatus, decompress_to_vec_zlib_with_limit};
    decompress_to_vec_zlib_with_limit(blob, limit).map_err(|e| match e.status {
        TINFLStatus::HasMoreOutput => format!(
            "a compressed blob of {} bytes inflates to more than {limit}",
            blob.len()
        ),
        _ => format!(
            "a compressed blob of {} bytes does not inflate: {e}",
            blob.len()
        ),
    })
}

/// The inflater of a reader of many small blobs whose inflated size is known (a curve's
/// `blocks`, a bitset's length): libdeflate, one state for all of them.
pub struct Inflater(libdeflater::Decompressor);

impl Inflater {
    pub fn new() -> Inflater {
        Inflater(libdeflater::Decompressor::new())
    }

    /// A zlib blob inflated to exactly `len` bytes (more or fewer is an error, and nothing
    /// larger is ever allocated).
    pub fn exact(&mut self, blob: &[u8], len: usize) -> Result<Vec<u8>, String> {
        let mut out = vec![0u8; len];
        match self.0.zlib_decompress(blob, &mut out) {
            Ok(n) if n == len => Ok(out),
            Ok(n) => Err(format!(
                "a compressed blob of {} bytes inflates to {n} bytes where its value has {len} bytes",
                blob.len()
            )),
            Err(e) => Err(format!(
                "a compressed blob of {} bytes does not inflate where its value has {len} bytes: {e}",
                blob.len()
            )),
        }
    }
}

/// Values as little-endian f32 (`np.frombuffer(blob, '<f4')`).
pub fn f32_blob(values: &[f64]) -> Vec<u8> {
    values
        .iter()
        .flat_map(|&v| (v as f32).to_le_bytes())
        .collect()
}

pub fn f32s(blob: &[u8]) -> Result<Vec<f32>, String> {
    if !blob.len().is_multiple_of(4) {
        return Err(format!("an f32 blob of {} bytes", blob.len()));
    }
    Ok(blob
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect())
}

/// Words as little-endian u64 (`np.frombuffer(blob, '<u8')`).
pub fn u64_blob(words: &[u64]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

pub fn u64s(blob: &[u8]) -> Result<Vec<u64>, String> {
    if !blob.len().is_multiple_of(8) {
        return Err(format!("a u64 blob of {} bytes", blob.len()));
    }
    Ok(blob
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect())
}

/// Feeds one stored value to the digest: a type tag, then a fixed-width value or a length
/// and the bytes, so that no two different sequences of values hash alike.
pub fn hash_value(h: &mut blake3::Hasher, v: ValueRef<'_>) {
    match v {
        ValueRef::Null => {
            h.update(b"n");
        }
        ValueRef::Integer(i) => {
            h.update(b"i");
            h.update(&i.to_le_bytes());
        }
        ValueRef::Real(r) => {
            h.update(b"r");
            h.update(&r.to_bits().to_le_bytes());
        }
        ValueRef::Text(t) => {
            h.update(b"t");
            h.update(&(t.len() as u64).to_le_bytes());
            h.update(t);
        }
        ValueRef::Blob(b) => {
            h.update(b"b");
            h.update(&(b.len() as u64).to_le_bytes());
            h.update(b);
        }
    }
}
