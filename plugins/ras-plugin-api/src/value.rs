//! Values and their wire format.
//!
//! A [`Value`] is a typed record: small structured data as canonical JSON (`meta`), large numeric
//! arrays as raw little-endian byte blobs, and child values (`items`, used by lists). Keeping bulk
//! data out of JSON makes hashing and caching run at memory speed, and keeping one format for
//! hashing, disk and the plugin ABI means a value can never hash one way and store another.
//!
//! Wire format (all integers little-endian):
//! ```text
//! value   := MAGIC(4) VERSION(u32) body
//! body    := type_len(u32) type_utf8 meta_len(u64) meta_json
//!            blob_count(u32) { blob_len(u64) blob_bytes }*
//!            item_count(u32) { body }*
//! ```
//! `meta_json` is serialised from a `serde_json::Value`, whose maps are sorted, so equal values
//! always produce equal bytes.

use std::io::{self, Write};
use std::sync::Arc;

use crate::PortType;

/// First bytes of every encoded value (`RASV`), so a stray file is refused, not misread.
pub const WIRE_MAGIC: &[u8; 4] = b"RASV";
/// Wire format version; bumping it invalidates every cache entry (the bytes change).
pub const WIRE_VERSION: u32 = 1;

/// Data flowing along one edge.
#[derive(Clone, Debug, PartialEq)]
pub struct Value {
    /// Port type; decides how `meta` and `blobs` are read.
    pub ty: PortType,
    /// Small structured data, canonical JSON (sorted keys).
    pub meta: serde_json::Value,
    /// Bulk numeric arrays, raw little-endian bytes (shared: cloning a value copies no pixels).
    pub blobs: Vec<Arc<Vec<u8>>>,
    /// Child values (the elements of a `List`).
    pub items: Vec<Value>,
}

/// Why bytes could not be read back as a [`Value`].
#[derive(Debug)]
pub enum DecodeError {
    /// The first four bytes are not [`WIRE_MAGIC`].
    BadMagic,
    /// Written by another wire format version.
    UnsupportedVersion(u32),
    /// The bytes end inside the value.
    Truncated,
    /// The type name does not parse as a [`PortType`].
    BadType(String),
    /// The meta JSON does not parse.
    BadMeta(String),
    /// Bytes left after a complete value.
    TrailingBytes(usize),
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::BadMagic => write!(f, "not a ras value (bad magic)"),
            DecodeError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "wire version {v} is not supported (this build reads {WIRE_VERSION})"
                )
            }
            DecodeError::Truncated => write!(f, "value is truncated"),
            DecodeError::BadType(t) => write!(f, "bad type name in value: {t}"),
            DecodeError::BadMeta(e) => write!(f, "bad metadata JSON in value: {e}"),
            DecodeError::TrailingBytes(n) => write!(f, "{n} unexpected bytes after value"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Why a [`Value`] on a port could not be read as the Rust type of its port type (wrong type,
/// malformed payload). Typed port data (`ras-types`) reports this; the engine turns it into an
/// input error of the node, naming the port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortError {
    /// The port whose value was wrong.
    pub port: String,
    /// What was wrong with it.
    pub message: String,
}

impl PortError {
    /// A [`PortError`] for `port`.
    pub fn new(port: &str, message: impl Into<String>) -> PortError {
        PortError {
            port: port.to_string(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for PortError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "input port `{}`: {}", self.port, self.message)
    }
}

impl std::error::Error for PortError {}

impl Value {
    /// A value whose content is small structured data.
    pub fn json(ty: PortType, meta: serde_json::Value) -> Value {
        Value {
            ty,
            meta,
            blobs: Vec::new(),
            items: Vec::new(),
        }
    }

    /// A list value; `element` is the element type (the list's type is `List<element>`).
    pub fn list(element: PortType, items: Vec<Value>) -> Value {
        Value {
            ty: PortType::list_of(element),
            meta: serde_json::Value::Null,
            blobs: Vec::new(),
            items,
        }
    }

    /// A `Scalar` value (one number, in meta).
    pub fn scalar(x: f64) -> Value {
        Value::json(PortType::Scalar, serde_json::json!(x))
    }

    /// A `Text` value.
    pub fn text(s: impl Into<String>) -> Value {
        Value::json(PortType::Text, serde_json::Value::String(s.into()))
    }

    /// The number of a `Scalar` value (`None` if meta is not a number).
    pub fn as_scalar(&self) -> Option<f64> {
        self.meta.as_f64()
    }

    /// Appends a blob and returns its index.
    pub fn push_blob(&mut self, bytes: Vec<u8>) -> usize {
        self.blobs.push(Arc::new(bytes));
        self.blobs.len() - 1
    }

    /// Total payload size in bytes (blobs and meta, recursively), for reports.
    pub fn payload_bytes(&self) -> usize {
        self.blobs.iter().map(|b| b.len()).sum::<usize>()
            + self.meta.to_string().len()
            + self.items.iter().map(Value::payload_bytes).sum::<usize>()
    }

    /// Writes the wire format. Hashers implement [`Write`], so hashing streams the same bytes
    /// without building them in memory.
    pub fn encode_to<W: Write>(&self, w: &mut W) -> io::Result<()> {
        w.write_all(WIRE_MAGIC)?;
        w.write_all(&WIRE_VERSION.to_le_bytes())?;
        self.encode_body(w)
    }

    /// Encodes to wire bytes (header included): what the cache hashes and stores, and what crosses
    /// the plugin ABI.
    pub fn encode(&self) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(64 + self.blobs.iter().map(|b| b.len() + 8).sum::<usize>());
        self.encode_to(&mut out)
            .expect("writing to a Vec cannot fail");
        out
    }

    fn encode_body<W: Write>(&self, w: &mut W) -> io::Result<()> {
        let ty = self.ty.to_string();
        w.write_all(&(ty.len() as u32).to_le_bytes())?;
        w.write_all(ty.as_bytes())?;
        let meta = serde_json::to_vec(&self.meta).map_err(io::Error::other)?;
        w.write_all(&(meta.len() as u64).to_le_bytes())?;
        w.write_all(&meta)?;
        w.write_all(&(self.blobs.len() as u32).to_le_bytes())?;
        for b in &self.blobs {
            w.write_all(&(b.len() as u64).to_le_bytes())?;
            w.write_all(b)?;
        }
        w.write_all(&(self.items.len() as u32).to_le_bytes())?;
        for item in &self.items {
            item.encode_body(w)?;
        }
        Ok(())
    }

    /// Decodes wire bytes, refusing a wrong magic or version, truncation and trailing bytes.
    pub fn decode(bytes: &[u8]) -> Result<Value, DecodeError> {
        let mut r = Reader { bytes, pos: 0 };
        if r.take(4)? != WIRE_MAGIC {
            return Err(DecodeError::BadMagic);
        }
        let version = r.u32()?;
        if version != WIRE_VERSION {
            return Err(DecodeError::UnsupportedVersion(version));
        }
        let v = r.body()?;
        if r.pos != bytes.len() {
            return Err(DecodeError::TrailingBytes(bytes.len() - r.pos));
        }
        Ok(v)
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).ok_or(DecodeError::Truncated)?;
        let s = self
            .bytes
            .get(self.pos..end)
            .ok_or(DecodeError::Truncated)?;
        self.pos = end;
        Ok(s)
    }

    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn u64(&mut self) -> Result<usize, DecodeError> {
        let v = u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes"));
        usize::try_from(v).map_err(|_| DecodeError::Truncated)
    }

    fn body(&mut self) -> Result<Value, DecodeError> {
        let n = self.u32()? as usize;
        let ty_str =
            std::str::from_utf8(self.take(n)?).map_err(|e| DecodeError::BadType(e.to_string()))?;
        let ty: PortType = ty_str
            .parse()
            .map_err(|_| DecodeError::BadType(ty_str.to_string()))?;
        let n = self.u64()?;
        let meta = serde_json::from_slice(self.take(n)?)
            .map_err(|e| DecodeError::BadMeta(e.to_string()))?;
        let nb = self.u32()? as usize;
        let mut blobs = Vec::with_capacity(nb.min(1024));
        for _ in 0..nb {
            let n = self.u64()?;
            blobs.push(Arc::new(self.take(n)?.to_vec()));
        }
        let ni = self.u32()? as usize;
        let mut items = Vec::with_capacity(ni.min(1024));
        for _ in 0..ni {
            items.push(self.body()?);
        }
        Ok(Value {
            ty,
            meta,
            blobs,
            items,
        })
    }
}

/// Little-endian `f32` array to bytes (blobs store numeric arrays this way).
pub fn f32s_to_bytes(v: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 4);
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

/// Bytes back to `f32`s; `None` when the length is not a multiple of 4.
pub fn bytes_to_f32s(b: &[u8]) -> Option<Vec<f32>> {
    if !b.len().is_multiple_of(4) {
        return None;
    }
    Some(
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Value {
        let mut v = Value::json(
            PortType::Geometry,
            serde_json::json!({"b": 1, "a": [1.5, "x"]}),
        );
        v.push_blob(f32s_to_bytes(&[1.0, -2.5, 3.25]));
        v.push_blob(vec![]);
        let list = Value::list(
            PortType::Scalar,
            vec![Value::scalar(1.0), Value::scalar(2.0)],
        );
        Value {
            items: vec![list],
            ..v
        }
    }

    #[test]
    fn round_trip() {
        let v = sample();
        let bytes = v.encode();
        let back = Value::decode(&bytes).unwrap();
        assert_eq!(back, v);
        assert_eq!(
            bytes_to_f32s(&back.blobs[0]).unwrap(),
            vec![1.0, -2.5, 3.25]
        );
    }

    #[test]
    fn equal_values_encode_equally_regardless_of_key_order() {
        let a = Value::json(
            PortType::Json,
            serde_json::from_str(r#"{"x":1,"y":2}"#).unwrap(),
        );
        let b = Value::json(
            PortType::Json,
            serde_json::from_str(r#"{"y":2,"x":1}"#).unwrap(),
        );
        assert_eq!(a.encode(), b.encode());
    }

    /// Cached values are decoded and re-hashed downstream, so decode-then-encode must give the
    /// same bytes; float metadata is where a lossy JSON parser would break that.
    #[test]
    fn floats_survive_a_decode_encode_round_trip_bit_for_bit() {
        let mut x = 0.123_456_789_f64;
        let floats: Vec<f64> = (0..2000)
            .map(|i| {
                x = (x * 3.987_654_321 + i as f64 * 1e-7).fract();
                x * 10f64.powi((i % 40) - 20)
            })
            .collect();
        let v = Value::json(PortType::Json, serde_json::json!({ "f": floats }));
        let bytes = v.encode();
        assert_eq!(Value::decode(&bytes).unwrap().encode(), bytes);
    }

    #[test]
    fn corrupt_bytes_are_rejected() {
        let bytes = sample().encode();
        assert!(matches!(
            Value::decode(&bytes[..bytes.len() - 3]),
            Err(DecodeError::Truncated)
        ));
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert!(matches!(Value::decode(&bad), Err(DecodeError::BadMagic)));
        let mut extra = bytes;
        extra.push(0);
        assert!(matches!(
            Value::decode(&extra),
            Err(DecodeError::TrailingBytes(1))
        ));
    }
}
