//! A minimal PNG writer (palette images, one byte per pixel) and base64, for the exploration
//! grids: a grid of a large MDP is thousands of tiny rectangles, tens of kilobytes as SVG
//! paths, and a few kilobytes as a PNG (its rows repeat, which deflate folds away). The page
//! stays self-contained: the image is a `data:` URI inside the grid's SVG.

use miniz_oxide::deflate::compress_to_vec_zlib;

/// An image of palette indices, `width` × `height`, row by row.
pub struct Indexed {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

impl Indexed {
    pub fn new(width: usize, height: usize) -> Indexed {
        Indexed {
            width,
            height,
            pixels: vec![0; width * height],
        }
    }

    /// Sets the pixels [x0, x1) × [y0, y1) (clipped to the image) to `index`.
    pub fn fill(&mut self, (x0, x1): (usize, usize), (y0, y1): (usize, usize), index: u8) {
        let (x1, y1) = (x1.min(self.width), y1.min(self.height));
        for y in y0..y1 {
            if x0 < x1 {
                self.pixels[y * self.width + x0..y * self.width + x1].fill(index);
            }
        }
    }

    /// The image as a PNG file: colour type 3 (palette), bit depth 8, no interlace; `palette`
    /// holds the RGB colour of each index.
    pub fn png(&self, palette: &[[u8; 3]]) -> Vec<u8> {
        let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut ihdr = Vec::with_capacity(13);
        ihdr.extend((self.width as u32).to_be_bytes());
        ihdr.extend((self.height as u32).to_be_bytes());
        ihdr.extend([8, 3, 0, 0, 0]);
        chunk(&mut out, b"IHDR", &ihdr);
        chunk(&mut out, b"PLTE", &palette.concat());
        // Filter type 2 (up: each byte minus the one above) on every row but the first: the
        // rows of a grid repeat exactly, so most of them become zeros.
        let mut raw = Vec::with_capacity((self.width + 1) * self.height);
        let mut above: Option<&[u8]> = None;
        for row in self.pixels.chunks_exact(self.width.max(1)) {
            match above {
                None => {
                    raw.push(0);
                    raw.extend_from_slice(row);
                }
                Some(prev) => {
                    raw.push(2);
                    raw.extend(row.iter().zip(prev).map(|(&b, &p)| b.wrapping_sub(p)));
                }
            }
            above = Some(row);
        }
        chunk(&mut out, b"IDAT", &compress_to_vec_zlib(&raw, 6));
        chunk(&mut out, b"IEND", &[]);
        out
    }
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend((data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend(crc.to_be_bytes());
}

/// CRC-32 (ISO 3309, as PNG uses it), bit by bit: the grids' chunks are small.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// `#rrggbb` as RGB.
pub fn rgb(hex: &str) -> [u8; 3] {
    let h = hex.trim_start_matches('#');
    let byte = |i: usize| u8::from_str_radix(h.get(i..i + 2).unwrap_or("00"), 16).unwrap_or(0);
    [byte(0), byte(2), byte(4)]
}

/// Standard base64 with padding (RFC 4648).
pub fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(ABC[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_crc_match_their_references() {
        // RFC 4648's test vectors; CRC-32 of "123456789" is the standard check value.
        for (text, b64) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(text.as_bytes()), b64);
        }
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(rgb("#1a9641"), [0x1a, 0x96, 0x41]);
    }

    #[test]
    fn png_round_trips_through_inflate() {
        let mut img = Indexed::new(5, 3);
        img.fill((1, 3), (0, 2), 2);
        img.fill((4, 9), (2, 9), 1);
        let png = img.png(&[[255, 255, 255], [1, 2, 3], [4, 5, 6]]);
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // Walk the chunks, check each CRC, and inflate IDAT back to the rows.
        let (mut at, mut idat, mut kinds) = (8, Vec::new(), Vec::new());
        while at < png.len() {
            let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
            let body = &png[at + 4..at + 8 + len];
            let crc = u32::from_be_bytes(png[at + 8 + len..at + 12 + len].try_into().unwrap());
            assert_eq!(crc32(body), crc);
            kinds.push(String::from_utf8_lossy(&body[..4]).into_owned());
            if &body[..4] == b"IDAT" {
                idat.extend_from_slice(&body[4..]);
            }
            at += 12 + len;
        }
        assert_eq!(kinds, ["IHDR", "PLTE", "IDAT", "IEND"]);
        let raw = miniz_oxide::inflate::decompress_to_vec_zlib(&idat).unwrap();
        // Rows: unfiltered, then "up" (the difference to the row above).
        assert_eq!(
            raw,
            [
                [0, 0, 2, 2, 0, 0],
                [2, 0, 0, 0, 0, 0],
                [2, 0, 254, 254, 0, 1]
            ]
            .concat()
        );
    }
}
