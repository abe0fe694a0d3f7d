//! The sealed form of beltsim's binary files (run records, checkpoints, partial aggregates):
//! the format version, a CRC-32 of the payload and the payload, in bincode. A file of another
//! version is named as such before anything else is decoded, and a corrupt one (a torn write, a
//! flipped bit, random bytes) is recognised by its checksum, not by whatever its bytes happen to
//! decode to.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize)]
struct Envelope {
    /// Format version; first, so that any later layout is still recognised by it.
    version: u32,
    /// CRC-32 (IEEE) of `payload`.
    checksum: u32,
    /// The bincode encoding of the value.
    payload: Vec<u8>,
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Encode `value` sealed with `version`.
pub fn seal<T: Serialize>(value: &T, version: u32) -> Result<Vec<u8>> {
    let payload = bincode::serde::encode_to_vec(value, config())?;
    let env = Envelope {
        version,
        checksum: crc32fast::hash(&payload),
        payload,
    };
    Ok(bincode::serde::encode_to_vec(&env, config())?)
}

/// Decode a sealed `what` (e.g. "run record") of `version` from the bytes of `path`.
pub fn open<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    version: u32,
    path: &Path,
    what: &str,
) -> Result<T> {
    let name = path.display();
    let Ok((found, _)) = bincode::serde::decode_from_slice::<u32, _>(bytes, config()) else {
        bail!("{name}: not a {what} (empty or unreadable)");
    };
    if found != version {
        bail!("{name}: a {what} of format version {found}; this beltsim reads version {version}");
    }
    let Ok((env, used)) = bincode::serde::decode_from_slice::<Envelope, _>(bytes, config()) else {
        bail!("{name}: a corrupt {what} (truncated or not of this format)");
    };
    if used != bytes.len() {
        bail!(
            "{name}: a corrupt {what} ({} bytes after its end)",
            bytes.len() - used
        );
    }
    let sum = crc32fast::hash(&env.payload);
    if sum != env.checksum {
        bail!(
            "{name}: a corrupt {what} (checksum {sum:08x}, the file says {:08x})",
            env.checksum
        );
    }
    match bincode::serde::decode_from_slice::<T, _>(&env.payload, config()) {
        Ok((v, n)) if n == env.payload.len() => Ok(v),
        _ => bail!("{name}: a {what} whose payload does not decode (written by another build?)"),
    }
}

/// Seal `value` with `version` and write it to `path` with the atomic writer (its folder
/// created if need be), so that a writer killed on the way leaves the previous file; `what`
/// (e.g. "run record") names it in errors. Returns the file's size in bytes.
pub fn save<T: Serialize>(path: &Path, value: &T, version: u32, what: &str) -> Result<usize> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
    }
    let bytes = seal(value, version).with_context(|| format!("encode a {what}"))?;
    crate::atomic::write_atomic(path, &bytes)?;
    Ok(bytes.len())
}

/// Read the sealed `what` of `version` at `path` ([`open`]); `Ok(None)` if there is no file.
pub fn load<T: serde::de::DeserializeOwned>(
    path: &Path,
    version: u32,
    what: &str,
) -> Result<Option<T>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    open(&bytes, version, path, what).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_value_opens_and_every_corruption_is_named() {
        let p = Path::new("x.bin");
        let value = (7u32, vec![1.5f64, -2.25, 1e300], String::from("belt"));
        let bytes = seal(&value, 3).expect("seal");
        let back: (u32, Vec<f64>, String) = open(&bytes, 3, p, "test file").expect("open");
        assert_eq!(back, value);
        let msg = |b: &[u8]| {
            format!(
                "{:#}",
                open::<(u32, Vec<f64>, String)>(b, 3, p, "test file").expect_err("corrupt")
            )
        };
        // Another version is named by its number.
        let other = seal(&value, 2).expect("seal");
        assert!(
            msg(&other).contains("format version 2; this beltsim reads version 3"),
            "{}",
            msg(&other)
        );
        // Every single flipped bit past the version is caught (checksum, length or layout).
        for i in 1..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                let e = msg(&b);
                assert!(
                    e.contains("corrupt") || e.contains("version") || e.contains("does not decode"),
                    "byte {i} bit {bit}: {e}"
                );
            }
        }
        // Truncation, trailing bytes, random bytes, nothing.
        assert!(msg(&bytes[..bytes.len() - 1]).contains("corrupt"));
        let mut long = bytes.clone();
        long.push(0);
        assert!(msg(&long).contains("bytes after its end"));
        assert!(msg(&[]).contains("not a test file"));
        let mut state = 0x1234_5678_9abc_def0u64;
        for len in 0..200 {
            let noise: Vec<u8> = (0..len)
                .map(|_| (beltsim_physics::rng::splitmix64(&mut state) >> 56) as u8)
                .collect();
            assert!(open::<(u32, Vec<f64>, String)>(&noise, 3, p, "test file").is_err());
        }
    }
}
