//! `map.packed`: the controller's map inputs (map.origin.x, map.origin.y, map.yaw, then
//! map.height[r,c] row by row) as one String, for masters that pay per connection. A
//! master that moves the map as 5,123 Real connections (libcosim: hash lookups and a
//! copy per connection and step) moves it here as one.
//!
//! The text is [`PREFIX`] and the standard base64 (RFC 4648, padded) of the 5,123 values
//! as little-endian IEEE 754 doubles: exact, NaN (an unknown cell) included, so a trial
//! wired either way takes the same steps.

use crate::map::{MAP_CELLS, MAP_COLS};
use base64::engine::general_purpose::STANDARD;
use base64::Engine;

/// Names the format and its version.
pub const PREFIX: &str = "hyq-map-v1:";
/// The values packed: origin x, y, yaw, then the heights.
pub const VALUES: usize = 3 + MAP_CELLS;
const BYTES: usize = VALUES * 8;
/// The packed text's length, in bytes (ASCII).
pub const LEN: usize = PREFIX.len() + BYTES.div_ceil(3) * 4;

/// The variable's description: the controller's input, or (`output`) the plant's.
pub(crate) fn description(output: bool) -> String {
    let layout = format!("(map.origin.x, map.origin.y, map.yaw, then map.height[r,c] row by row) in one String: '{PREFIX}' and \
        the base64 of their {VALUES} little-endian doubles");
    if output {
        format!("The map outputs {layout}, written with them whenever the window is refreshed: one connection instead of {VALUES}")
    } else {
        format!("The map inputs {layout}. When not empty it replaces those {VALUES} Real inputs, for masters whose cost is per \
            connection; empty, they carry the map")
    }
}

/// Encodes and decodes `map.packed` through a buffer of its own, allocated once, so
/// neither allocates (the strings they write into keep their capacity; [`text_buffer`]).
#[derive(Clone, Debug)]
pub struct Codec {
    bytes: Vec<u8>,
}

impl Default for Codec {
    fn default() -> Self {
        Self { bytes: vec![0; base64::decoded_len_estimate(LEN - PREFIX.len()).max(BYTES)] }
    }
}

/// A String that holds a packed map without growing.
pub fn text_buffer() -> String {
    String::with_capacity(LEN)
}

impl Codec {
    /// `values` (the [`VALUES`] map inputs, in their order) into `out`, replacing its text.
    pub fn encode(&mut self, values: &[f64], out: &mut String) {
        let bytes = &mut self.bytes[..BYTES];
        for (b, v) in bytes.chunks_exact_mut(8).zip(values) {
            b.copy_from_slice(&v.to_le_bytes());
        }
        out.clear();
        out.push_str(PREFIX);
        STANDARD.encode_string(bytes, out);
    }

    /// The values of a packed map into `values` ([`VALUES`] long); `text` passed [`check`].
    pub fn decode(&mut self, text: &str, values: &mut [f64]) -> Result<(), String> {
        let body = text.strip_prefix(PREFIX).ok_or_else(|| prefix_error(text))?;
        let n = STANDARD.decode_slice(body, &mut self.bytes).map_err(|e| format!("map.packed is not base64: {e}"))?;
        if n != BYTES || values.len() != VALUES {
            return Err(format!("map.packed holds {n} bytes, the map's {VALUES} values are {BYTES}"));
        }
        for (v, b) in values.iter_mut().zip(self.bytes.chunks_exact(8)) {
            let mut le = [0; 8];
            le.copy_from_slice(b);
            *v = f64::from_le_bytes(le);
        }
        Ok(())
    }
}

fn prefix_error(text: &str) -> String {
    let start: String = text.chars().take(PREFIX.len()).collect();
    format!("map.packed starts '{start}', not '{PREFIX}'")
}

/// Whether `text` is a packed map the controller can take: the format's prefix and length,
/// base64 throughout, the origin and yaw finite, every height finite or NaN (unknown), as
/// fmi2SetReal would ask of the values one by one. Allocates nothing.
pub fn check(text: &str) -> Result<(), String> {
    let body = text.strip_prefix(PREFIX).ok_or_else(|| prefix_error(text))?;
    if text.len() != LEN {
        return Err(format!("map.packed is {} bytes long; a packed map is {LEN}", text.len()));
    }
    // Whole groups of 4 characters decode to whole groups of 3 bytes: 4096 characters to
    // 3072 bytes, which are 384 whole values.
    let mut chunk = [0u8; 3072];
    let (mut index, mut bytes) = (0, 0);
    for part in body.as_bytes().chunks(4096) {
        let n = STANDARD.decode_slice(part, &mut chunk).map_err(|e| format!("map.packed is not base64: {e}"))?;
        // Padding belongs at the very end only: a short group inside would shift every
        // value after it.
        if n != chunk.len() && bytes + part.len() / 4 * 3 < BYTES {
            return Err(format!("map.packed is padded before its end (near byte {})", bytes + n));
        }
        bytes += n;
        for b in chunk[..n].chunks_exact(8) {
            let mut le = [0; 8];
            le.copy_from_slice(b);
            let v = f64::from_le_bytes(le);
            match index {
                0..=2 if !v.is_finite() => {
                    return Err(format!("map.packed: {} is {v}, not finite", ["map.origin.x", "map.origin.y", "map.yaw"][index]));
                }
                3.. if v.is_infinite() => {
                    let cell = index - 3;
                    return Err(format!("map.packed: map.height[{},{}] is {v}, not finite or NaN", cell / MAP_COLS + 1, cell % MAP_COLS + 1));
                }
                _ => {}
            }
            index += 1;
        }
    }
    if bytes != BYTES {
        return Err(format!("map.packed holds {bytes} bytes, the map's {VALUES} values are {BYTES}"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<f64> {
        (0..VALUES).map(|i| if i % 7 == 5 { f64::NAN } else { i as f64 * 0.013 - 2.0 }).collect()
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let values = sample();
        let (mut codec, mut text) = (Codec::default(), text_buffer());
        codec.encode(&values, &mut text);
        assert_eq!(text.len(), LEN);
        assert_eq!(text.capacity(), LEN, "the text did not grow");
        check(&text).unwrap();
        let mut back = vec![0.0; VALUES];
        codec.decode(&text, &mut back).unwrap();
        assert!(values.iter().zip(&back).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn refuses_what_is_not_a_packed_map() {
        let mut values = sample();
        let (mut codec, mut text) = (Codec::default(), text_buffer());
        codec.encode(&values, &mut text);
        assert!(check(&text[1..]).unwrap_err().contains("not 'hyq-map-v1:'"));
        assert!(check(&text[..LEN - 4]).unwrap_err().contains("bytes long"));
        let mut bad = text.clone();
        bad.replace_range(100..101, "*");
        assert!(check(&bad).unwrap_err().contains("not base64"));
        // The right length, but two bytes too many at the end, or padding inside: what
        // passes the check, decode takes.
        let mut long = text.clone();
        long.replace_range(LEN - 2.., "AA");
        assert!(check(&long).unwrap_err().contains("40986 bytes"), "{:?}", check(&long));
        let mut inner = text.clone();
        let at = PREFIX.len() + 4096;
        inner.replace_range(at - 2..at, "==");
        assert!(check(&inner).is_err());
        values[1] = f64::NAN;
        codec.encode(&values, &mut text);
        assert!(check(&text).unwrap_err().contains("map.origin.y is NaN"));
        values[1] = 0.0;
        values[3 + 64] = f64::INFINITY;
        codec.encode(&values, &mut text);
        assert!(check(&text).unwrap_err().contains("map.height[2,1] is inf"));
    }
}
