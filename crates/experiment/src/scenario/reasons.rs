//! The `[deviations]` table of a scenario file: why a setting departs from the paper's literal
//! configuration, by dotted scenario key. Written flat with quoted keys,
//!
//! ```toml
//! [deviations]
//! "controller.law.k_c" = "SPEC §10: the paper's gains cross the e4 barrier"
//! ```
//!
//! or as nested tables (`[deviations.controller.law]` then `k_c = "…"`); both read as the
//! same flat map, which is how it is written back.

use std::collections::BTreeMap;
use std::fmt;

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::Deserialize;

/// A reason, or a table of reasons below a key.
enum Node {
    Reason(String),
    Table(Vec<(String, Node)>),
}

struct NodeVisitor;

impl<'de> Visitor<'de> for NodeVisitor {
    type Value = Node;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a reason (a string) or a table of reasons by key")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Node, E> {
        Ok(Node::Reason(v.to_string()))
    }

    fn visit_string<E: de::Error>(self, v: String) -> Result<Node, E> {
        Ok(Node::Reason(v))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
        let mut entries = Vec::new();
        while let Some((k, v)) = map.next_entry::<String, Node>()? {
            entries.push((k, v));
        }
        Ok(Node::Table(entries))
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NodeVisitor)
    }
}

fn flatten(prefix: &str, node: Node, out: &mut BTreeMap<String, String>) {
    match node {
        Node::Reason(r) => {
            out.insert(prefix.to_string(), r);
        }
        Node::Table(entries) => {
            for (k, v) in entries {
                let key = if prefix.is_empty() {
                    k
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
    }
}

/// Reads a `[deviations]` table, flat or nested, as a flat map of dotted key -> reason.
///
/// # Errors
/// A value that is neither a string nor a table.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, String>, D::Error> {
    let mut out = BTreeMap::new();
    flatten("", Node::deserialize(d)?, &mut out);
    Ok(out)
}
