//! The `tensorflow.Event` protocol buffer, hand-encoded: only the fields a scalar
//! summary needs, with their numbers from TensorFlow's `event.proto` and
//! `summary.proto`:
//!
//! ```text
//! message Event   { double wall_time = 1; int64 step = 2;
//!                   oneof what { string file_version = 3; Summary summary = 5; ... } }
//! message Summary { repeated Value value = 1; }
//! message Value   { string tag = 1; oneof value { float simple_value = 2; ... } }
//! ```
//!
//! Decoding skips every other field (any wire type), so a file that TensorFlow or
//! another writer appended to still reads.

/// One scalar of a summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Scalar {
    pub tag: String,
    pub value: f32,
}

/// One event: the file-version header or a summary of scalars.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Seconds since the Unix epoch.
    pub wall_time: f64,
    pub step: i64,
    /// `Some` only in the header event (`brain.Event:2`).
    pub file_version: Option<String>,
    pub scalars: Vec<Scalar>,
}

/// What the first event of every event file says.
pub const FILE_VERSION: &str = "brain.Event:2";

const VARINT: u8 = 0;
const FIXED64: u8 = 1;
const LEN: u8 = 2;
const FIXED32: u8 = 5;

impl Event {
    /// The protocol-buffer bytes of this event.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(32 + 24 * self.scalars.len());
        key(&mut out, 1, FIXED64);
        out.extend_from_slice(&self.wall_time.to_le_bytes());
        key(&mut out, 2, VARINT);
        varint(&mut out, self.step as u64);
        if let Some(v) = &self.file_version {
            bytes_field(&mut out, 3, v.as_bytes());
        }
        if !self.scalars.is_empty() {
            let mut summary = Vec::new();
            for s in &self.scalars {
                let mut value = Vec::with_capacity(s.tag.len() + 8);
                bytes_field(&mut value, 1, s.tag.as_bytes());
                key(&mut value, 2, FIXED32);
                value.extend_from_slice(&s.value.to_le_bytes());
                bytes_field(&mut summary, 1, &value);
            }
            bytes_field(&mut out, 5, &summary);
        }
        out
    }

    /// Reads an event from its protocol-buffer bytes; `Err` says what is malformed.
    pub fn decode(buf: &[u8]) -> Result<Event, String> {
        let mut e = Event { wall_time: 0.0, step: 0, file_version: None, scalars: Vec::new() };
        for field in Fields(buf) {
            match field? {
                (1, Wire::Fixed64(b)) => e.wall_time = f64::from_le_bytes(b),
                (2, Wire::Varint(v)) => e.step = v as i64,
                (3, Wire::Len(b)) => e.file_version = Some(utf8(b, "file_version")?),
                (5, Wire::Len(b)) => e.scalars.extend(decode_summary(b)?),
                _ => {}
            }
        }
        Ok(e)
    }
}

/// The simple-value scalars of a `Summary` (values of other kinds are skipped).
fn decode_summary(buf: &[u8]) -> Result<Vec<Scalar>, String> {
    let mut scalars = Vec::new();
    for field in Fields(buf) {
        if let (1, Wire::Len(value)) = field? {
            let (mut tag, mut simple) = (String::new(), None);
            for f in Fields(value) {
                match f? {
                    (1, Wire::Len(b)) => tag = utf8(b, "tag")?,
                    (2, Wire::Fixed32(b)) => simple = Some(f32::from_le_bytes(b)),
                    _ => {}
                }
            }
            if let Some(value) = simple {
                scalars.push(Scalar { tag, value });
            }
        }
    }
    Ok(scalars)
}

fn utf8(b: &[u8], what: &str) -> Result<String, String> {
    String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
}

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, u64::from(field << 3 | u32::from(wire)));
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, b: &[u8]) {
    key(out, field, LEN);
    varint(out, b.len() as u64);
    out.extend_from_slice(b);
}

/// One field's payload by wire type.
enum Wire<'a> {
    Varint(u64),
    Fixed64([u8; 8]),
    Len(&'a [u8]),
    Fixed32([u8; 4]),
}

/// The fields of one message, in order: `(number, payload)`.
struct Fields<'a>(&'a [u8]);

impl<'a> Iterator for Fields<'a> {
    type Item = Result<(u64, Wire<'a>), String>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.0.is_empty() {
            return None;
        }
        let r = self.field();
        if r.is_err() {
            self.0 = &[];
        }
        Some(r)
    }
}

impl<'a> Fields<'a> {
    fn field(&mut self) -> Result<(u64, Wire<'a>), String> {
        let k = self.varint()?;
        let wire = match (k & 7) as u8 {
            VARINT => Wire::Varint(self.varint()?),
            FIXED64 => Wire::Fixed64(self.take(8)?.try_into().map_err(|_| "short fixed64")?),
            LEN => {
                let n = usize::try_from(self.varint()?).map_err(|_| "length too large")?;
                Wire::Len(self.take(n)?)
            }
            FIXED32 => Wire::Fixed32(self.take(4)?.try_into().map_err(|_| "short fixed32")?),
            w => return Err(format!("field {} has wire type {w}, which this reader does not know", k >> 3)),
        };
        Ok((k >> 3, wire))
    }

    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.0.split_first().ok_or("truncated varint")?;
            self.0 = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("varint longer than 10 bytes".into())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.0.len() < n {
            return Err(format!("field of {n} bytes, only {} left", self.0.len()));
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let e = Event {
            wall_time: 1_765_000_000.25,
            step: 300_000,
            file_version: None,
            scalars: vec![
                Scalar { tag: "episode/return".into(), value: -3.5 },
                Scalar { tag: "episode/length".into(), value: 120.0 },
            ],
        };
        assert_eq!(Event::decode(&e.encode()).unwrap(), e);
        let h = Event { wall_time: 1.0, step: 0, file_version: Some(FILE_VERSION.into()), scalars: vec![] };
        assert_eq!(Event::decode(&h.encode()).unwrap(), h);
    }

    #[test]
    fn known_bytes() {
        // wall_time 1.0, step 1, one value ("a", 1.0), as protoc encodes it.
        let e = Event {
            wall_time: 1.0,
            step: 1,
            file_version: None,
            scalars: vec![Scalar { tag: "a".into(), value: 1.0 }],
        };
        let expected = [
            0x09, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f, 0x10, 0x01, 0x2a, 0x0a, 0x0a, 0x08, 0x0a, 0x01, b'a', 0x15,
            0, 0, 0x80, 0x3f,
        ];
        assert_eq!(e.encode(), expected);
    }

    #[test]
    fn malformed_is_an_error_not_a_panic() {
        let bytes = Event { wall_time: 2.0, step: 7, file_version: None, scalars: vec![] }.encode();
        for cut in 1..bytes.len() {
            let _ = Event::decode(&bytes[..cut]);
        }
        assert!(Event::decode(&[0x0b]).unwrap_err().contains("wire type 3"));
        assert!(Event::decode(&[0x2a, 0x05, 0x01]).unwrap_err().contains("only 1 left"));
    }
}
