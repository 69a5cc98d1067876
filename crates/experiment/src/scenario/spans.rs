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

thread_local! {
    /// Table lookups made by [`span_of`] on this thread (one per key segment): the work of
    /// placing errors, which must grow linearly with the number of keys reported on (the
    /// tests read it; one increment per lookup, on the error path only).
    #[doc(hidden)]
    pub static LOOKUPS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn count_lookup() {
    LOOKUPS.with(|n| n.set(n.get() + 1));
}

/// The span of the key (or, for an array element, the value) at `path`, or of its deepest
/// existing ancestor.
pub fn span_of(root: &Spanned<DeTable<'_>>, path: &[Segment]) -> Option<Range<usize>> {
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&Spanned<DeValue<'_>>> = None;
    let mut found: Option<Range<usize>> = None;
    for seg in path {
        let next = match (seg, table, value) {
            (Segment::Key(k), Some(t), _) => {
                count_lookup();
                t.get_key_value(k.as_str()).map(|(key, v)| (key.span(), v))
            }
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

/// The value at `path`, if any.
fn value_at<'a, 'i>(root: &'a DeTable<'i>, path: &[Segment]) -> Option<&'a DeValue<'i>> {
    let (first, rest) = path.split_first()?;
    let Segment::Key(k) = first else {
        return None;
    };
    let mut v = root.get(k.as_str())?.get_ref();
    for s in rest {
        v = match (s, v) {
            (Segment::Key(k), DeValue::Table(t)) => t.get(k.as_str())?.get_ref(),
            (Segment::Index(i), DeValue::Array(a)) => a.get(*i)?.get_ref(),
            _ => return None,
        };
    }
    Some(v)
}

/// The value at `path` (the document for an empty path; a boolean `false` where there is
/// none, which no caller asks about).
pub fn value_at_path<'a, 'i>(root: &'a Spanned<DeTable<'i>>, path: &[Segment]) -> &'a DeValue<'i> {
    static NONE: DeValue<'static> = DeValue::Boolean(false);
    value_at(root.get_ref(), path).unwrap_or(&NONE)
}

/// Every descendant of `v` (not `v` itself) with its path below `base`.
fn descendants<'a, 'i>(
    v: &'a DeValue<'i>,
    path: &mut Vec<Segment>,
    out: &mut Vec<(Vec<Segment>, &'a DeValue<'i>)>,
) {
    match v {
        DeValue::Table(t) => {
            for (k, child) in t {
                path.push(Segment::Key(k.get_ref().to_string()));
                out.push((path.clone(), child.get_ref()));
                descendants(child.get_ref(), path, out);
                path.pop();
            }
        }
        DeValue::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                path.push(Segment::Index(i));
                out.push((path.clone(), child.get_ref()));
                descendants(child.get_ref(), path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// Every key and element below `base` (all of the document for an empty `base`), with its
/// path, depth first.
pub fn subtree<'a, 'i>(
    root: &'a Spanned<DeTable<'i>>,
    base: &[Segment],
) -> Vec<(Vec<Segment>, &'a DeValue<'i>)> {
    let mut out = Vec::new();
    let mut path = base.to_vec();
    if base.is_empty() {
        for (k, child) in root.get_ref() {
            path.push(Segment::Key(k.get_ref().to_string()));
            out.push((path.clone(), child.get_ref()));
            descendants(child.get_ref(), &mut path, &mut out);
            path.pop();
        }
    } else if let Some(v) = value_at(root.get_ref(), base) {
        descendants(v, &mut path, &mut out);
    }
    out
}

/// Where below `base` a value described by serde's "invalid type: …" message is, when exactly
/// one value there fits the description. Errors inside an internally tagged table (`kind =
/// …`: a cost, a PPF, a policy) carry the span of the whole table, because serde buffers it
/// before it knows the variant; this finds the offending element again.
pub fn refine_invalid_type(
    root: &Spanned<DeTable<'_>>,
    base: &[Segment],
    message: &str,
) -> Option<Vec<Segment>> {
    if let Some(rest) = message.strip_prefix("invalid length ") {
        // A fixed-size array with an element too few or too many.
        let n: usize = rest.split(',').next()?.trim().parse().ok()?;
        let all = subtree(root, base);
        let mut fits = all
            .iter()
            .filter(|(_, v)| matches!(v, DeValue::Array(a) if a.len() == n));
        let first = fits.next()?;
        return fits.next().is_none().then(|| first.0.clone());
    }
    let (found, variant) = match message.strip_prefix("unknown variant `") {
        Some(rest) => (format!("string {:?}", rest.split('`').next()?), true),
        None => (
            message
                .strip_prefix("invalid type: ")?
                .split(", expected")
                .next()?
                .to_string(),
            false,
        ),
    };
    let float = |text: &str| text.replace('_', "").parse::<f64>().ok();
    let found_float = found
        .strip_prefix("floating point `")
        .and_then(|r| float(r.trim_end_matches('`')));
    let describe = |v: &DeValue<'_>| -> String {
        match v {
            DeValue::String(s) => format!("string {:?}", s.as_ref()),
            DeValue::Boolean(b) if !variant => format!("boolean `{b}`"),
            DeValue::Integer(i) if !variant => format!("integer `{}`", i.as_str()),
            DeValue::Float(f) if !variant => match (float(f.as_str()), found_float) {
                (Some(a), Some(b)) if a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()) => {
                    found.clone()
                }
                _ => "float".into(),
            },
            DeValue::Table(_) if !variant => "map".into(),
            DeValue::Array(_) if !variant => "sequence".into(),
            _ => String::new(),
        }
    };
    let all = subtree(root, base);
    let hits: Vec<&Vec<Segment>> = all
        .iter()
        .filter(|(_, v)| describe(v) == found)
        .map(|(p, _)| p)
        .collect();
    if let [one] = hits.as_slice() {
        return Some((*one).clone());
    }
    // Several fit (sequences, maps, common numbers): the one that is odd among its siblings
    // (`q = [1, [1], 1, 1]`, `rho.1 = [1.0]` among tables, `l = {}` among numbers), or whose
    // enclosing value is; the error is reported at that odd value.
    let category = |v: &DeValue<'_>| match v {
        DeValue::Table(_) => 0,
        DeValue::Array(_) => 1,
        _ => 2,
    };
    let odd_at = |p: &[Segment]| -> bool {
        let Some((_, parent)) = p.split_last() else {
            return false;
        };
        let Some(me) = all
            .iter()
            .find(|(q, _)| q.as_slice() == p)
            .map(|(_, v)| category(v))
        else {
            return false;
        };
        let siblings: Vec<u8> = all
            .iter()
            .filter(|(q, _)| q.len() == p.len() && q.starts_with(parent) && q.as_slice() != p)
            .map(|(_, v)| category(v))
            .collect();
        !siblings.is_empty() && siblings.iter().all(|c| *c != me && *c == siblings[0])
    };
    let mut odd: Vec<Vec<Segment>> = hits
        .into_iter()
        .filter_map(|p| {
            (base.len() + 1..=p.len())
                .map(|n| &p[..n])
                .find(|q| odd_at(q))
                .map(<[Segment]>::to_vec)
        })
        .collect();
    odd.dedup();
    if let [one] = odd.as_slice() {
        return Some(one.clone());
    }
    // Else the one empty table or array among them (`own = {}` where a list was expected).
    let empty: Vec<&Vec<Segment>> = all
        .iter()
        .filter(|(_, v)| describe(v) == found && is_empty(v))
        .map(|(p, _)| p)
        .collect();
    match empty.as_slice() {
        [one] => Some((*one).clone()),
        _ => None,
    }
}

fn is_empty(v: &DeValue<'_>) -> bool {
    match v {
        DeValue::Table(t) => t.is_empty(),
        DeValue::Array(a) => a.is_empty(),
        _ => false,
    }
}

/// The one empty table below `base`: where a "takes exactly one key" error of a one-variant
/// table (`{ sv_max = { … } }`, `{ own = [...] }`) inside an internally tagged table is.
pub fn refine_empty_table(root: &Spanned<DeTable<'_>>, base: &[Segment]) -> Option<Vec<Segment>> {
    let all = subtree(root, base);
    let mut empty = all
        .iter()
        .filter(|(_, v)| matches!(v, DeValue::Table(t) if t.is_empty()));
    let first = empty.next()?;
    empty.next().is_none().then(|| first.0.clone())
}

/// Where below `base` a table lacks `field` while a sibling element of the same array has it
/// (the first such table): the element a "missing field" error inside an internally tagged
/// table is about.
pub fn refine_missing(
    root: &Spanned<DeTable<'_>>,
    base: &[Segment],
    field: &str,
) -> Option<Vec<Segment>> {
    let has = |v: &DeValue<'_>| matches!(v, DeValue::Table(t) if t.get(field).is_some());
    subtree(root, base).into_iter().find_map(|(path, v)| {
        let DeValue::Array(a) = v else {
            return None;
        };
        if !a.iter().any(|e| has(e.get_ref())) {
            return None;
        }
        let i = a
            .iter()
            .position(|e| matches!(e.get_ref(), DeValue::Table(_)) && !has(e.get_ref()))?;
        let mut p = path;
        p.push(Segment::Index(i));
        p.push(Segment::Key(field.to_string()));
        Some(p)
    })
}
