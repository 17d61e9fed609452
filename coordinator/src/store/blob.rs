//! Blob encodings of the store: little-endian f32 and u64 arrays, and the digest's value
//! hashing.

use rusqlite::types::ValueRef;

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
