//! FMU states: what `fmi2GetFMUstate` saves, and its serialized form.
//!
//! The serialized form is
//! `magic (8) | format version (u32) | GUID length (u16) | GUID | payload length (u64) |
//! payload | CRC-32 of everything before (u32)`, little-endian, with the payload encoded by
//! `postcard`. A state holds values only, no pointers, so it can be written to disk and read
//! back by another process.

use crate::model::{Data, Model};
use crate::state::State;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::sync::Arc;

const MAGIC: &[u8; 8] = b"FXFMUST\0";
/// 2: the model's data as parameters, inputs, outputs and state (`fmi2::Data`).
const FORMAT_VERSION: u32 = 2;

/// Everything that `fmi2GetFMUstate` saves and `fmi2SetFMUstate` restores: the state
/// machine's state, time and the model's data. Logging settings are the master's, not the
/// model's, and are not part of it.
#[derive(Clone, Serialize, Deserialize)]
#[serde(bound = "D: Serialize + DeserializeOwned")]
pub struct Core<D> {
    pub state: State,
    pub time: f64,
    pub stop_time: Option<f64>,
    pub last_successful_time: f64,
    pub data: D,
}

/// A model's Built part and the parameters it was built from: equal parameters reuse it.
pub struct BuiltFrom<M: Model> {
    pub parameters: M::Parameters,
    pub built: M::Built,
}

/// The object behind an `fmi2FMUstate` pointer.
pub struct Snapshot<M: Model> {
    pub core: Core<Data<M>>,
    /// The Built part the state runs with (shared, not serialized); `None` before
    /// initialisation.
    pub built: Option<Arc<BuiltFrom<M>>>,
    /// The serialized bytes, made once by `fmi2SerializedFMUstateSize` and reused by
    /// `fmi2SerializeFMUstate`.
    pub bytes: Option<Vec<u8>>,
}

pub fn encode<D: Serialize + DeserializeOwned>(
    guid: &str,
    core: &Core<D>,
) -> Result<Vec<u8>, String> {
    let payload = postcard::to_stdvec(core).map_err(|e| format!("cannot encode the state: {e}"))?;
    let guid_len = u16::try_from(guid.len()).map_err(|_| "GUID too long".to_string())?;
    let mut out = Vec::with_capacity(payload.len() + guid.len() + 32);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&guid_len.to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!(
                "truncated: {} bytes end inside the {what}",
                self.bytes.len()
            ));
        };
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }
}

/// The state in `bytes`, refused unless it was written by the FMU whose interface `guid`
/// identifies; `term` is what the standard calls that string (FMI 2.0's GUID, FMI 3.0's
/// instantiationToken), for the messages.
pub fn decode<D: Serialize + DeserializeOwned>(
    guid: &str,
    term: &str,
    bytes: &[u8],
) -> Result<Core<D>, String> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(MAGIC.len(), "header")? != MAGIC {
        return Err("not a serialized FMU state of this project (wrong magic number)".into());
    }
    let version = u32::from_le_bytes(r.take(4, "header")?.try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(format!(
            "serialized with format version {version}, this FMU reads version {FORMAT_VERSION}"
        ));
    }
    let guid_len = u16::from_le_bytes(r.take(2, "header")?.try_into().expect("2 bytes"));
    let their_guid = r.take(guid_len as usize, term)?;
    if their_guid != guid.as_bytes() {
        return Err(format!(
            "the state belongs to the FMU with {term} {}, not to this one ({guid})",
            String::from_utf8_lossy(their_guid)
        ));
    }
    let len = u64::from_le_bytes(r.take(8, "header")?.try_into().expect("8 bytes"));
    let len = usize::try_from(len).map_err(|_| "payload length out of range".to_string())?;
    let payload = r.take(len, "payload")?;
    let body_end = r.at;
    let crc = u32::from_le_bytes(r.take(4, "checksum")?.try_into().expect("4 bytes"));
    if r.at != bytes.len() {
        return Err(format!(
            "{} unexpected bytes after the checksum",
            bytes.len() - r.at
        ));
    }
    if crc32fast::hash(&bytes[..body_end]) != crc {
        return Err("checksum mismatch: the bytes are corrupt".into());
    }
    postcard::from_bytes(payload).map_err(|e| format!("the payload does not decode: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn core() -> Core<Vec<f64>> {
        Core {
            state: State::StepComplete,
            time: 0.25,
            stop_time: Some(1.0),
            last_successful_time: 0.25,
            data: vec![1.0, f64::MIN_POSITIVE, -0.0],
        }
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let bytes = encode("{g}", &core()).unwrap();
        let back: Core<Vec<f64>> = decode("{g}", "GUID", &bytes).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.data), bits(&core().data));
        assert_eq!(back.time.to_bits(), 0.25f64.to_bits());
        assert_eq!(back.state, State::StepComplete);
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_refused() {
        let bytes = encode("{g}", &core()).unwrap();
        for n in 0..bytes.len() {
            assert!(
                decode::<Vec<f64>>("{g}", "GUID", &bytes[..n]).is_err(),
                "truncated to {n}"
            );
        }
        for i in 0..bytes.len() {
            let mut corrupt = bytes.clone();
            corrupt[i] ^= 0x40;
            assert!(
                decode::<Vec<f64>>("{g}", "GUID", &corrupt).is_err(),
                "flipped byte {i}"
            );
        }
        let err = decode::<Vec<f64>>("{other}", "GUID", &bytes).err().unwrap();
        assert!(err.contains("GUID"), "{err}");
    }
}
