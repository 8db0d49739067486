//! The contract between the engine and every node, built-in or external.
//!
//! Two things live here, and only these two, so that a plugin author depends on one small crate
//! that changes rarely:
//!
//! - the data model: [`PortType`] (the type system of ports) and [`Value`] (the data that flows
//!   along edges), with its [wire format](Value::encode) — the same bytes are hashed for the
//!   cache, stored on disk and sent across the plugin boundary;
//! - the C ABI of external plugins ([`abi`]) and the [`declare_plugin!`] macro that implements it
//!   for a plugin author, catching panics at the boundary.
//!
//! Its only dependencies are serde and serde_json: a `Value`'s metadata is canonical JSON, a
//! node's manifest crosses the ABI as JSON, and params are a JSON map.

pub mod abi;
mod types;
mod value;

pub use types::{PortType, PortTypeParseError};
pub use value::{
    bytes_to_f32s, f32s_to_bytes, DecodeError, PortError, Value, WIRE_MAGIC, WIRE_VERSION,
};
