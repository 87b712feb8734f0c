//! TFRecord framing: each record is `u64 length` (little-endian), `u32` masked
//! CRC32C of those 8 bytes, the payload, `u32` masked CRC32C of the payload.
//! Reading stops before a record cut short by a crash (the writer drops it) and
//! fails on a complete record whose checksum does not match.

use std::io::Write;
use std::path::Path;

use super::crc32c::masked_crc32c;
use super::event::Event;
use crate::error::{RunDirError, io_err};

/// Appends one record holding `payload` to `out`.
pub(crate) fn write_record(out: &mut impl Write, payload: &[u8]) -> std::io::Result<()> {
    let len = (payload.len() as u64).to_le_bytes();
    let mut frame = Vec::with_capacity(payload.len() + 16);
    frame.extend_from_slice(&len);
    frame.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    frame.extend_from_slice(payload);
    frame.extend_from_slice(&masked_crc32c(payload).to_le_bytes());
    // One write per record: a crash leaves at most the last one short.
    out.write_all(&frame)
}

/// The complete records of an event file, decoded.
pub(crate) struct Scan {
    /// Each event with the byte offset where its record ends.
    pub events: Vec<(u64, Event)>,
    /// Bytes of complete records (less than the file's size after a torn write).
    pub complete_len: u64,
}

/// Every complete record of `path` (a missing file has none).
pub(crate) fn scan(path: &Path) -> Result<Scan, RunDirError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io_err(path)(e)),
    };
    let bad = |at: usize, message: String| RunDirError::Events {
        path: path.to_owned(),
        message: format!("record at byte {at}: {message}"),
    };
    let (mut at, mut events) = (0usize, Vec::new());
    while bytes.len() - at >= 12 {
        let len_bytes: [u8; 8] = bytes[at..at + 8].try_into().unwrap_or_default();
        let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap_or_default());
        if masked_crc32c(&len_bytes) != crc {
            return Err(bad(at, "length checksum does not match (not an event file, or corrupted)".into()));
        }
        let len = u64::from_le_bytes(len_bytes);
        let Some(end) = usize::try_from(len).ok().and_then(|l| (at + 12).checked_add(l)?.checked_add(4))
        else {
            return Err(bad(at, format!("length {len} is impossible")));
        };
        if end > bytes.len() {
            break; // torn: the writer stopped inside this record
        }
        let payload = &bytes[at + 12..end - 4];
        let crc = u32::from_le_bytes(bytes[end - 4..end].try_into().unwrap_or_default());
        if masked_crc32c(payload) != crc {
            return Err(bad(at, "payload checksum does not match".into()));
        }
        let event = Event::decode(payload).map_err(|m| bad(at, m))?;
        events.push((end as u64, event));
        at = end;
    }
    Ok(Scan { events, complete_len: at as u64 })
}

/// Every event of the event file at `path`, in file order.
pub fn read_events(path: &Path) -> Result<Vec<Event>, RunDirError> {
    Ok(scan(path)?.events.into_iter().map(|(_, e)| e).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensorboard::Scalar;

    fn event(step: i64) -> Event {
        Event {
            wall_time: 5.0,
            step,
            file_version: None,
            scalars: vec![Scalar { tag: "t".into(), value: 1.5 }],
        }
    }

    #[test]
    fn torn_tail_is_left_out_and_bad_crc_is_an_error() {
        let dir = roam_tests::tempdir("tfrecord");
        let path = dir.path().join("events.out.tfevents.x");
        let mut bytes = Vec::new();
        write_record(&mut bytes, &event(1).encode()).unwrap();
        let one = bytes.len() as u64;
        write_record(&mut bytes, &event(2).encode()).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let s = scan(&path).unwrap();
        assert_eq!(s.complete_len, one);
        assert_eq!(s.events.iter().map(|(_, e)| e.step).collect::<Vec<_>>(), [1]);

        let last = bytes.len() - 6;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = scan(&path).err().expect("a flipped bit is refused").to_string();
        assert!(e.contains("payload checksum") && e.contains(&format!("byte {one}")), "{e}");
    }
}
