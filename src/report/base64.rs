//! Standard base64 (RFC 4648 §4, alphabet `A–Z a–z 0–9 + /`, `=` padding)
//! for the `data:` URIs that inline the report's images.

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// The base64 text of `bytes` (RFC 4648 §4, padded): 4 characters per 3
/// bytes, the last group padded with `=`.
pub fn encode_base64(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let group = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        // A group of n input bytes gives n + 1 significant characters.
        for k in 0..4 {
            if k <= chunk.len() {
                let index = (group >> (18 - 6 * k)) & 0x3f;
                out.push(char::from(ALPHABET[index as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A `data:` URI of `bytes` with the media type `mime` (`image/png`).
pub fn data_uri(mime: &str, bytes: &[u8]) -> String {
    format!("data:{mime};base64,{}", encode_base64(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Brute-force decoder: the index of each character in the alphabet,
    /// 6 bits each, padding dropped.
    fn decode(text: &str) -> Vec<u8> {
        let mut bits = Vec::new();
        for c in text.bytes().filter(|&c| c != b'=') {
            let v = ALPHABET.iter().position(|&a| a == c).unwrap();
            for k in (0..6).rev() {
                bits.push((v >> k) & 1);
            }
        }
        bits.chunks_exact(8)
            .map(|byte| byte.iter().fold(0u8, |acc, &b| (acc << 1) | b as u8))
            .collect()
    }

    #[test]
    fn rfc4648_test_vectors() {
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (plain, coded) in cases {
            assert_eq!(encode_base64(plain.as_bytes()), coded, "{plain:?}");
        }
        assert_eq!(encode_base64(&[0xff, 0xfe, 0xfd]), "//79");
        assert_eq!(data_uri("image/png", b"foo"), "data:image/png;base64,Zm9v");
    }

    #[test]
    fn random_bytes_round_trip_through_the_brute_force_decoder() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for len in 0..200usize {
            let bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
            let text = encode_base64(&bytes);
            assert_eq!(text.len(), len.div_ceil(3) * 4);
            assert_eq!(decode(&text), bytes, "length {len}");
        }
    }
}
