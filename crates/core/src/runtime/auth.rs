//! Optional per-session message authentication of the device protocol:
//! HMAC-SHA-256 (RFC 2104, FIPS 180-4), truncated to 128 bits (RFC 2104 §5
//! allows truncation to no less than half the hash).
//!
//! Both ends hold a pre-shared key (a file of at least 32 random bytes,
//! written as hex). At each handshake the runtime draws a fresh 16-byte
//! nonce and sends it in its HEARTBEAT; both ends derive the session's key
//! K_s = HMAC(PSK, "exorehab protocol v2 session" ‖ nonce), and every frame of
//! the session from that HEARTBEAT on carries HMAC(K_s, frame)[..16] after
//! its payload. A frame recorded in an earlier session fails under the new
//! key; within a session the sequence check refuses a replay. The cost per
//! frame is measured by `cargo bench -p exorehab-core --bench protocol`.

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::error::{Error, Result};

/// Bytes of the tag a frame carries.
pub const TAG: usize = 16;
/// Bytes of the handshake's nonce.
pub const NONCE: usize = 16;
/// Fewest bytes a pre-shared key may have.
pub const MIN_KEY: usize = 32;

const LABEL: &[u8] = b"exorehab protocol v2 session";

/// The pre-shared key both ends hold.
#[derive(Clone, PartialEq, Eq)]
pub struct PresharedKey(Vec<u8>);

impl std::fmt::Debug for PresharedKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PresharedKey({} bytes)", self.0.len())
    }
}

impl PresharedKey {
    /// From its hex text (whitespace ignored); `what` names it in errors.
    pub fn from_hex(text: &str, what: &str) -> Result<PresharedKey> {
        let hex: String = text.chars().filter(|c| !c.is_whitespace()).collect();
        let bad = |why: String| Err(Error::argument("key", format!("{what}: {why}")));
        if hex.len() % 2 != 0 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return bad("is not hex (two hex digits per byte)".into());
        }
        let bytes: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).expect("hex digits checked"))
            .collect();
        if bytes.len() < MIN_KEY {
            return bad(format!("{} bytes; a key needs at least {MIN_KEY}", bytes.len()));
        }
        Ok(PresharedKey(bytes))
    }

    /// From a file of hex text; an error names the file.
    pub fn from_file(path: &std::path::Path) -> Result<PresharedKey> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::argument("key", format!("{}: {e}", path.display())))?;
        PresharedKey::from_hex(&text, &path.display().to_string())
    }

    /// The session's key for the handshake's `nonce`.
    pub fn session(&self, nonce: &[u8; NONCE]) -> SessionKey {
        let mut m = Hmac::<Sha256>::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        m.update(LABEL);
        m.update(nonce);
        let k = m.finalize().into_bytes();
        SessionKey { mac: Hmac::<Sha256>::new_from_slice(&k).expect("HMAC takes a key of any length") }
    }
}

/// A session's key, keyed once: a tag costs a clone of the keyed state (no
/// allocation) and two SHA-256 compressions per 64 bytes of frame.
#[derive(Clone)]
pub struct SessionKey {
    mac: Hmac<Sha256>,
}

impl SessionKey {
    /// The tag of `bytes`.
    pub fn tag(&self, bytes: &[u8]) -> [u8; TAG] {
        let mut m = self.mac.clone();
        m.update(bytes);
        let full = m.finalize().into_bytes();
        let mut t = [0u8; TAG];
        t.copy_from_slice(&full[..TAG]);
        t
    }

    /// Whether `tag` is the tag of `bytes` (compared in constant time).
    pub fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(bytes);
        m.verify_truncated_left(tag).is_ok()
    }
}

/// A fresh nonce from the operating system's random source.
pub fn nonce() -> Result<[u8; NONCE]> {
    let mut n = [0u8; NONCE];
    let mut at = 0;
    while at < NONCE {
        // SAFETY: a valid buffer of the length given.
        let r = unsafe { libc::getrandom(n[at..].as_mut_ptr().cast(), NONCE - at, 0) };
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return Err(Error::argument("key", format!("no random nonce: {e}")));
        }
        at += r as usize;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_sha256_matches_rfc_4231_case_2() {
        // RFC 4231 test case 2: key "Jefe", data "what do ya want for nothing?".
        let mut m = Hmac::<Sha256>::new_from_slice(b"Jefe").unwrap();
        m.update(b"what do ya want for nothing?");
        let out = m.finalize().into_bytes();
        let hex: String = out.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
    }

    #[test]
    fn a_tag_verifies_only_its_own_bytes_under_its_own_key() {
        let psk = PresharedKey::from_hex(&"ab".repeat(32), "test").unwrap();
        let (k1, k2) = (psk.session(&[1; NONCE]), psk.session(&[2; NONCE]));
        let t = k1.tag(b"frame");
        assert!(k1.verify(b"frame", &t));
        assert!(!k1.verify(b"frane", &t));
        assert!(!k2.verify(b"frame", &t), "another session's key");
        let mut t2 = t;
        t2[15] ^= 1;
        assert!(!k1.verify(b"frame", &t2));
    }

    #[test]
    fn bad_keys_are_refused_naming_why() {
        assert!(PresharedKey::from_hex("abc", "k").unwrap_err().to_string().contains("not hex"));
        assert!(PresharedKey::from_hex(&"zz".repeat(32), "k").unwrap_err().to_string().contains("not hex"));
        assert!(PresharedKey::from_hex(&"ab".repeat(16), "k").unwrap_err().to_string().contains("16 bytes"));
        assert_ne!(nonce().unwrap(), nonce().unwrap());
    }
}
