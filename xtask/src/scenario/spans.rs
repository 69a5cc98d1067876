//! Where things are in a scenario file: byte offsets to line numbers, a span to the dotted key
//! path it lies in, and a dotted key path to its line. Built on the `toml` crate's spanned
//! document tree ([`toml::de::DeTable`]).

use std::ops::Range;

use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// 1-based `(line, column)` of byte `offset` in `text` (column counted in characters).
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// One segment of a key path: a table key or a 0-based array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Segment {
    /// A table key.
    Key(String),
    /// An array element (0-based).
    Index(usize),
}

/// Dotted form of a path; array indices are written 1-based (`controller.cost.alpha.2`), as
/// every index in this workspace's files and messages.
pub fn dotted(path: &[Segment]) -> String {
    path.iter()
        .map(|s| match s {
            Segment::Key(k) => k.clone(),
            Segment::Index(i) => (i + 1).to_string(),
        })
        .collect::<Vec<_>>()
        .join(".")
}

fn contains(span: &Range<usize>, offset: usize) -> bool {
    span.start <= offset && offset < span.end.max(span.start + 1)
}

/// The key path of the tightest key or value that contains `offset` (empty: none, the
/// document itself). The whole tree is searched: a `[table]` header's span covers only the
/// header, not the keys below it.
pub fn path_at(root: &Spanned<DeTable<'_>>, offset: usize) -> Vec<Segment> {
    struct Best {
        len: usize,
        path: Vec<Segment>,
    }
    fn consider(span: &Range<usize>, offset: usize, path: &[Segment], best: &mut Option<Best>) {
        if contains(span, offset) && best.as_ref().is_none_or(|b| span.len() <= b.len) {
            *best = Some(Best {
                len: span.len(),
                path: path.to_vec(),
            });
        }
    }
    fn walk(v: &DeValue<'_>, offset: usize, path: &mut Vec<Segment>, best: &mut Option<Best>) {
        match v {
            DeValue::Table(t) => {
                for (k, v) in t {
                    path.push(Segment::Key(k.get_ref().to_string()));
                    consider(&k.span(), offset, path, best);
                    consider(&v.span(), offset, path, best);
                    walk(v.get_ref(), offset, path, best);
                    path.pop();
                }
            }
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    path.push(Segment::Index(i));
                    consider(&item.span(), offset, path, best);
                    walk(item.get_ref(), offset, path, best);
                    path.pop();
                }
            }
            _ => {}
        }
    }
    let mut best = None;
    let mut path = Vec::new();
    for (k, v) in root.get_ref() {
        path.push(Segment::Key(k.get_ref().to_string()));
        consider(&k.span(), offset, &path, &mut best);
        consider(&v.span(), offset, &path, &mut best);
        walk(v.get_ref(), offset, &mut path, &mut best);
        path.pop();
    }
    best.map(|b| b.path).unwrap_or_default()
}

/// The span of the key (or, for an array element, the value) at `path`, or of its deepest
/// existing ancestor.
pub fn span_of(root: &Spanned<DeTable<'_>>, path: &[Segment]) -> Option<Range<usize>> {
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&Spanned<DeValue<'_>>> = None;
    let mut found: Option<Range<usize>> = None;
    for seg in path {
        let next = match (seg, table, value) {
            (Segment::Key(k), Some(t), _) => t
                .iter()
                .find(|(key, _)| key.get_ref() == k)
                .map(|(key, v)| (key.span(), v)),
            (Segment::Index(i), _, Some(v)) => match v.get_ref() {
                DeValue::Array(a) => a.get(*i).map(|item| (item.span(), item)),
                _ => None,
            },
            _ => None,
        };
        let Some((span, v)) = next else { break };
        found = Some(span);
        value = Some(v);
        table = match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    found
}

/// The first key named `name` at or below `path` (depth first, in document order), as a
/// full path: serde reports an unknown field inside a tagged table without its position.
pub fn find_key(root: &Spanned<DeTable<'_>>, path: &[Segment], name: &str) -> Option<Vec<Segment>> {
    fn walk(v: &DeValue<'_>, name: &str, path: &mut Vec<Segment>) -> bool {
        match v {
            DeValue::Table(t) => {
                let mut entries: Vec<_> = t.iter().collect();
                entries.sort_by_key(|(k, _)| k.span().start);
                for (k, v) in entries {
                    path.push(Segment::Key(k.get_ref().to_string()));
                    if k.get_ref() == name || walk(v.get_ref(), name, path) {
                        return true;
                    }
                    path.pop();
                }
                false
            }
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    path.push(Segment::Index(i));
                    if walk(item.get_ref(), name, path) {
                        return true;
                    }
                    path.pop();
                }
                false
            }
            _ => false,
        }
    }
    let mut cur = DeValue::Table(root.get_ref().clone());
    for seg in path {
        let next = match (&cur, seg) {
            (DeValue::Table(t), Segment::Key(k)) => t
                .iter()
                .find(|(key, _)| key.get_ref() == k)
                .map(|(_, v)| v.get_ref().clone()),
            (DeValue::Array(a), Segment::Index(i)) => a.get(*i).map(|v| v.get_ref().clone()),
            _ => None,
        };
        cur = next?;
    }
    let mut out = path.to_vec();
    walk(&cur, name, &mut out).then_some(out)
}

/// 1-based line of the key at `path` (or its deepest existing ancestor), if any.
pub fn line_of(text: &str, root: &Spanned<DeTable<'_>>, path: &[Segment]) -> Option<usize> {
    span_of(root, path).map(|s| line_col(text, s.start).0)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "name = \"a\"\n[controller.law]\nk_c = 10.0\nk_e = [1.0, 2.0]\n";

    #[test]
    fn paths_and_lines_round_trip() {
        let root = DeTable::parse(DOC).expect("valid");
        let k_c = DOC.find("10.0").expect("present");
        assert_eq!(dotted(&path_at(&root, k_c)), "controller.law.k_c");
        let second = DOC.find("2.0").expect("present");
        assert_eq!(dotted(&path_at(&root, second)), "controller.law.k_e.2");
        let path = vec![
            Segment::Key("controller".into()),
            Segment::Key("law".into()),
            Segment::Key("k_e".into()),
        ];
        assert_eq!(line_of(DOC, &root, &path), Some(4));
        assert_eq!(line_col(DOC, 0), (1, 1));
        assert_eq!(line_col(DOC, DOC.find("k_c").expect("present")), (3, 1));
    }
}
