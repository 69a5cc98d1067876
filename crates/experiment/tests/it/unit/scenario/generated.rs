//! Generated bad inputs (issue 14): structure-aware mutations of every embedded scenario file
//! and of `--set` overrides, each validated WITHOUT simulating. Every mutation must end in one
//! of two ways: a scenario that loads (some mutations are legal: an optional key removed, a
//! value that is still in its domain), or a typed [`ScenarioError`] that names a key and a
//! location (or a usage error that names the `--set`). Never a panic. A smaller set of the
//! mutations that load is then run over a short horizon, and no written file may hold a NaN
//! or an infinity.
//!
//! The mutations, for every key at every depth of every embedded file: removed; retyped
//! (string, boolean, table, array); set to 0, -1, 1e308, -1e308, NaN, inf, -inf, 1e-308; for an
//! integer also to -1 and 2^62; arrays shortened, lengthened, emptied; and an unknown key
//! inserted into every table. Every leaf is also overridden by `--set` with each of
//! [`SET_VALUES`], and `--set` writes an unknown key below every table. Pairs of mutations are
//! drawn by proptest on top of that.

use std::panic::{catch_unwind, AssertUnwindSafe};

use proptest::prelude::*;

use experiment::progress::ProgressBar;
use experiment::scenario::spans::dotted;
use experiment::scenario::*;

use experiment::reproduce::run_scenario;
use experiment::scenario::spans::Segment;

/// Every path in a document: tables, arrays and leaves, depth first.
fn paths(v: &toml::Value, prefix: &mut Vec<Segment>, out: &mut Vec<Vec<Segment>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, child) in t {
                prefix.push(Segment::Key(k.clone()));
                out.push(prefix.clone());
                paths(child, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                prefix.push(Segment::Index(i));
                out.push(prefix.clone());
                paths(child, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn get_mut<'a>(v: &'a mut toml::Value, path: &[Segment]) -> Option<&'a mut toml::Value> {
    path.iter().try_fold(v, |v, s| match (s, v) {
        (Segment::Key(k), toml::Value::Table(t)) => t.get_mut(k),
        (Segment::Index(i), toml::Value::Array(a)) => a.get_mut(*i),
        _ => None,
    })
}

/// One structural mutation.
#[derive(Debug, Clone)]
enum Mutation {
    Remove,
    Replace(toml::Value),
    Shorten,
    Lengthen,
    Empty,
    Unknown,
}

fn replacements(v: &toml::Value) -> Vec<Mutation> {
    use toml::Value as V;
    let mut m = vec![
        Mutation::Remove,
        Mutation::Replace(V::String("bogus".into())),
        Mutation::Replace(V::Boolean(true)),
        Mutation::Replace(V::Table(toml::Table::new())),
        Mutation::Replace(V::Array(vec![V::Float(1.0)])),
    ];
    for x in [
        0.0,
        -1.0,
        1e308,
        -1e308,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e-308,
    ] {
        m.push(Mutation::Replace(V::Float(x)));
    }
    match v {
        V::Integer(_) => {
            m.push(Mutation::Replace(V::Integer(-1)));
            m.push(Mutation::Replace(V::Integer(1 << 62)));
        }
        V::Array(_) => m.extend([Mutation::Shorten, Mutation::Lengthen, Mutation::Empty]),
        V::Table(_) => m.push(Mutation::Unknown),
        _ => {}
    }
    m
}

/// Applies `m` at `path`; `false` when the path no longer exists (after an earlier mutation).
fn apply(doc: &mut toml::Value, path: &[Segment], m: &Mutation) -> bool {
    let Some((last, parent_path)) = path.split_last() else {
        return false;
    };
    if let Mutation::Remove = m {
        return match (get_mut(doc, parent_path), last) {
            (Some(toml::Value::Table(t)), Segment::Key(k)) => t.remove(k).is_some(),
            (Some(toml::Value::Array(a)), Segment::Index(i)) if *i < a.len() => {
                a.remove(*i);
                true
            }
            _ => false,
        };
    }
    let Some(target) = get_mut(doc, path) else {
        return false;
    };
    match (m, target) {
        (Mutation::Replace(v), t) => *t = v.clone(),
        (Mutation::Shorten, toml::Value::Array(a)) => {
            a.pop();
        }
        (Mutation::Lengthen, toml::Value::Array(a)) => {
            let first = a.first().cloned().unwrap_or(toml::Value::Float(1.0));
            a.push(first);
        }
        (Mutation::Empty, toml::Value::Array(a)) => a.clear(),
        (Mutation::Unknown, toml::Value::Table(t)) => {
            t.insert("zz_not_a_key".into(), toml::Value::Integer(1));
        }
        _ => return false,
    }
    true
}

/// Values given to `--set` as a user would type them.
const SET_VALUES: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "0",
    "-1",
    "abc",
    "[1, 2]",
    "{ a = 1 }",
    "true",
    "1e-400",
];

/// What became of one generated input.
enum Verdict {
    Loaded,
    Refused,
    Defect(String),
}

/// The name a message would use for the setting at `key`: its last segment that is not an
/// array index (`controller.cost.rho.1.rho_0` → `rho_0`, `controller.cost.k.2` → `k`).
fn leaf(key: &str) -> &str {
    key.rsplit('.')
        .find(|s| s.parse::<usize>().is_err())
        .unwrap_or(key)
}

fn names_word(text: &str, word: &str) -> bool {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .any(|w| w == word)
}

/// A refusal is good when it is typed and says where: a key and a line of the text, or (for a
/// value given by `--set`) the `--set` itself; a syntax error with its line. And it is about
/// what was mutated (`mutated`, a dotted key): the key itself, a key inside it, or an enclosing
/// section whose message names the setting (a crate's constructor names `p1`, `k[2]`, `rho_0`;
/// a check across keys names both, as `dt … longer than the horizon`).
fn judge_error(
    e: &anyhow::Error,
    lines: usize,
    mutated: &str,
    names: &[String],
    via_set: bool,
) -> Option<String> {
    let text = format!("{e:#}");
    if e.chain()
        .any(|c| c.downcast_ref::<experiment::UsageError>().is_some())
    {
        return (!text.contains("--set")).then(|| format!("usage error names no --set: {text}"));
    }
    let Some(se) = e.chain().find_map(|c| c.downcast_ref::<ScenarioError>()) else {
        return Some(format!("untyped error: {text}"));
    };
    if let ScenarioError::Syntax { line, .. } = se {
        return (*line == 0 || *line > lines + 1).then(|| format!("syntax line {line}: {se}"));
    }
    let Some(key) = se.key() else {
        return Some(format!("no key: {se}"));
    };
    if key.is_empty() {
        return Some(format!("empty key: {se}"));
    }
    let text = se.to_string();
    // Echoing a bad input (`= NaN: must be finite`) is right; a computed NaN is not.
    if ["t = NaN", "t = inf", "t = -inf", "= NaN at", "= inf at"]
        .iter()
        .any(|p| text.contains(p))
    {
        return Some(format!(
            "a computed non-finite number in the message: {text}"
        ));
    }
    if via_set {
        return (!text.starts_with("--set")).then(|| format!("not placed on the --set: {text}"));
    }
    match se.line() {
        Some(l) if l >= 1 && l <= lines + 1 => {}
        Some(l) => return Some(format!("line {l} outside the {lines}-line text: {text}")),
        None => return Some(format!("no line: {text}")),
    }
    let within =
        |inner: &str, outer: &str| inner == outer || inner.starts_with(&format!("{outer}."));
    let about = mutated.is_empty()
        || within(key, mutated)
        || names_word(&text, leaf(mutated))
        || names.iter().any(|n| names_word(&text, n))
        || (within(mutated, key)
            && mutated[key.len()..]
                .split('.')
                .filter(|s| !s.is_empty() && s.parse::<usize>().is_err())
                .any(|s| names_word(&text, s)))
        || (within(mutated, key)
            && !matches!(se, ScenarioError::Rejected { .. })
            && key.split('.').count() + 1 >= mutated.split('.').count());
    (!about).then(|| format!("`{mutated}` mutated, but the error is about `{key}`: {text}"))
}

fn verdict(text: &str, sets: &[String], mutated: &str, names: &[String]) -> Verdict {
    let lines = text.lines().count();
    let r = catch_unwind(AssertUnwindSafe(|| {
        if sets.is_empty() {
            load_str(text, "generated.toml").map_err(anyhow::Error::from)
        } else {
            load_with_sets(text, "generated.toml", sets).map(|(_, s)| s)
        }
    }));
    match r {
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_string()))
                .unwrap_or_default();
            Verdict::Defect(format!("PANIC: {msg}"))
        }
        Ok(Ok(_)) => Verdict::Loaded,
        Ok(Err(e)) => match judge_error(&e, lines, mutated, names, !sets.is_empty()) {
            None => Verdict::Refused,
            Some(d) => Verdict::Defect(d),
        },
    }
}

fn documents() -> Vec<(&'static str, toml::Value)> {
    BUILTIN
        .iter()
        .map(|(n, t)| {
            (
                *n,
                toml::Value::Table(t.parse().expect("embedded file parses")),
            )
        })
        .collect()
}

/// The key names inside a value (a crate's message may name any of them).
fn inner_names(v: &toml::Value) -> Vec<String> {
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    all.iter()
        .filter_map(|p| match p.last() {
            Some(Segment::Key(k)) => Some(k.clone()),
            _ => None,
        })
        .collect()
}

/// One generated document: `(file, dotted key, mutation, text, key names inside the key)`.
type Generated = (&'static str, String, String, String, Vec<String>);

/// Every single mutation of every embedded file.
fn single_mutations() -> Vec<Generated> {
    let mut out = Vec::new();
    for (name, doc) in documents() {
        let mut all = vec![Vec::new()];
        paths(&doc, &mut Vec::new(), &mut all);
        for path in all {
            let Some(v) = get_mut(&mut doc.clone(), &path).cloned() else {
                continue;
            };
            let mut ms = replacements(&v);
            if path.is_empty() {
                ms = vec![Mutation::Unknown];
            }
            for m in ms {
                let mut d = doc.clone();
                if apply(&mut d, &path, &m) {
                    if let Ok(text) = toml::to_string(&d) {
                        out.push((name, dotted(&path), format!("{m:?}"), text, inner_names(&v)));
                    }
                }
            }
        }
    }
    out
}

/// Every `--set` override of every leaf (and an unknown key below every table).
fn set_overrides() -> Vec<(&'static str, String)> {
    let mut out = Vec::new();
    for (name, doc) in documents() {
        let mut all = Vec::new();
        paths(&doc, &mut Vec::new(), &mut all);
        for path in all {
            let key = dotted(&path);
            match get_mut(&mut doc.clone(), &path) {
                Some(toml::Value::Table(_)) => out.push((name, format!("{key}.zz_not_a_key=1"))),
                Some(toml::Value::Array(_)) => {
                    out.push((name, format!("{key}=[]")));
                    out.push((name, format!("{key}=nan")));
                }
                Some(_) => out.extend(SET_VALUES.iter().map(|v| (name, format!("{key}={v}")))),
                None => {}
            }
        }
        out.push((name, "zz_not_a_key=1".into()));
        out.push((name, "run..horizon=1".into()));
        out.push((name, "=1".into()));
        out.push((name, "run.horizon".into()));
    }
    out
}

/// Refusals that are typed and placed on the right line but name an enclosing key, because the
/// value sits inside an internally tagged table (serde buffers it and the error carries the
/// table's span) and nothing in the message singles it out: `own = [1.0]` (a list of numbers
/// where a list of PPF tables belongs) is reported at `controller.cost`. Listed, not hidden:
/// each is checked to be refused with that key.
const KNOWN_IMPRECISE: [(&str, &str, &str); 1] = [(
    "controller.cost.reference_ppf.own",
    "Replace(Array([Float(1.0)]))",
    "controller.cost",
)];

fn report(defects: &[String], checked: usize) {
    assert!(
        defects.is_empty(),
        "{} of {checked} generated inputs were defects (first 20):\n{}",
        defects.len(),
        defects
            .iter()
            .take(20)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn ten_thousand_generated_bad_inputs_are_refused_with_key_and_place_never_a_panic() {
    let started = std::time::Instant::now();
    let singles = single_mutations();
    let sets = set_overrides();
    let mut defects = Vec::new();
    let (mut loaded, mut refused, mut imprecise) = (0usize, 0usize, 0usize);
    for (file, key, m, text, names) in &singles {
        match verdict(text, &[], key, names) {
            Verdict::Loaded => loaded += 1,
            Verdict::Refused => refused += 1,
            Verdict::Defect(d)
                if KNOWN_IMPRECISE.iter().any(|(k, mm, about)| {
                    k == key && mm == m && d.contains(&format!("the error is about `{about}`"))
                }) =>
            {
                imprecise += 1;
            }
            Verdict::Defect(d) => defects.push(format!("{file}: {key} {m}: {d}")),
        }
    }
    for (file, set) in &sets {
        let text = builtin(file).expect("embedded");
        match verdict(text, std::slice::from_ref(set), "", &[]) {
            Verdict::Loaded => loaded += 1,
            Verdict::Refused => refused += 1,
            Verdict::Defect(d) => defects.push(format!("{file}: --set {set}: {d}")),
        }
    }
    let checked = singles.len() + sets.len();
    eprintln!(
        "generated bad inputs: {checked} ({} mutated files, {} --set), {refused} refused, {loaded} loaded, {imprecise} known imprecise, {} defects, {:.1} s",
        singles.len(),
        sets.len(),
        defects.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(checked >= 10_000, "only {checked} generated inputs");
    report(&defects, checked);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

    /// Two mutations at once, anywhere: still a load or a located, typed refusal.
    #[test]
    fn pairs_of_mutations_are_refused_with_key_and_place(
        file in 0..BUILTIN.len(), a in any::<prop::sample::Index>(), b in any::<prop::sample::Index>(),
        ma in any::<prop::sample::Index>(), mb in any::<prop::sample::Index>(),
    ) {
        let (_, mut doc) = documents().swap_remove(file);
        let mut all = Vec::new();
        paths(&doc, &mut Vec::new(), &mut all);
        for (p, m) in [(a, ma), (b, mb)] {
            let path = p.get(&all).clone();
            if let Some(v) = get_mut(&mut doc, &path).cloned() {
                let ms = replacements(&v);
                apply(&mut doc, &path, m.get(&ms));
            }
        }
        if let Ok(text) = toml::to_string(&doc) {
            if let Verdict::Defect(d) = verdict(&text, &[], "", &[]) {
                prop_assert!(false, "{}", d);
            }
        }
    }
}

/// Words of a written text file that spell a non-finite number.
fn non_finite_words(text: &str) -> Vec<String> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.' | '_')))
        .filter(|w| {
            let l = w.trim_start_matches(['+', '-']).to_ascii_lowercase();
            l == "nan" || l == "inf" || l == "infinity"
        })
        .map(str::to_string)
        .collect()
}

#[test]
fn generated_inputs_that_load_run_and_write_no_nan_or_infinity() {
    // Mutated numeric values that still load, spread over every file, run for 0.05 s.
    let picks: Vec<Generated> = single_mutations()
        .into_iter()
        .filter(|(_, key, m, _, _)| {
            (m.contains("Float(1e308)") || m.contains("Float(1e-308)") || m.contains("Float(0.0)"))
                && !key.starts_with("run.horizon")
                && !key.starts_with("output")
        })
        .collect();
    let root = std::env::temp_dir().join(format!("xtask-generated-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let pb = ProgressBar::hidden();
    let (mut ran, mut defects) = (0usize, Vec::new());
    for (file, key, m, text, _) in picks.iter().step_by(3) {
        let sets = [
            "run.horizon=0.05".to_string(),
            format!("output.figures={}", ran % 4 == 0),
        ];
        let Ok((_, s)) = load_with_sets(text, "generated.toml", &sets) else {
            continue;
        };
        let out = root.join(ran.to_string());
        let r = catch_unwind(AssertUnwindSafe(|| run_scenario(&s, &out, &pb)));
        ran += 1;
        match r {
            Err(_) => defects.push(format!("{file}: {key} {m}: PANIC in the run")),
            Ok(Err(_)) => {} // a hard error writes nothing; what matters is what is written
            Ok(Ok(_)) => {
                for entry in walk(&out) {
                    let Ok(t) = std::fs::read_to_string(&entry) else {
                        continue; // PNG
                    };
                    let bad = non_finite_words(&t);
                    if !bad.is_empty() {
                        defects.push(format!(
                            "{file}: {key} {m}: {} holds {:?}",
                            entry.display(),
                            &bad[..bad.len().min(3)]
                        ));
                    }
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    eprintln!("generated runs: {ran}, {} defects", defects.len());
    assert!(ran >= 30, "only {ran} generated runs");
    report(&defects, ran);
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn the_word_scan_finds_non_finite_numbers_and_nothing_else() {
    assert_eq!(
        non_finite_words("t,x\n0.1,NaN\n0.2,-inf\n"),
        vec!["NaN", "-inf"]
    );
    assert!(non_finite_words("information, infeasible, nano, rho_inf, 1e-5").is_empty());
}

/// Whether dotted key `inner` is `outer` or below it.
fn is_below(inner: &str, outer: &str) -> bool {
    inner == outer || inner.starts_with(&format!("{outer}."))
}

/// A crate's constructor error about a mutated leaf names that leaf's key (or a key on the
/// way to it, when the value replaced a whole table or array) — not only the section that was
/// being built, at the section's line. Every single mutation of every embedded file that a
/// crate refuses is checked; the ones that name a section are counted and must be those of
/// errors that name no setting (a CARE with no stabilising solution, a plant whose inertia is
/// not positive definite, a PPF shape across parameters).
#[test]
fn constructor_refusals_name_the_mutated_key() {
    let mut rejected = 0usize;
    let mut section_only = Vec::new();
    for (file, key, m, text, _) in single_mutations() {
        let Err(e) = load_str(&text, "generated.toml") else {
            continue;
        };
        let ScenarioError::Rejected {
            key: named, error, ..
        } = &e
        else {
            continue;
        };
        rejected += 1;
        // A check across keys names the other one of a pair (`rho_inf` above `rho_0`): a
        // sibling of the mutated key.
        let parent = |k: &str| {
            k.rsplit_once('.')
                .map_or(String::new(), |(p, _)| p.to_string())
        };
        // A derived quantity (`Q[1] = k[1] / (alpha[1] rho[1](t))^2` of an LQR start) names
        // the settings it comes from in its message.
        if is_below(named, &key)
            || (is_below(&key, named) && named.contains('.'))
            || (named.contains('.') && parent(named) == parent(&key))
            || (named.contains('.') && names_word(&e.to_string(), leaf(&key)))
        {
            continue;
        }
        // An error without a setting's name can only name its section; and a table given as
        // an array (`sv_max = [1.0]`, read by serde as the table's fields in order) leaves the
        // setting's name nowhere in the file.
        // A derived quantity (`initial_weights.lqr_pp: Q[1] = k[1] / (alpha[1] rho[1](t))^2`
        // of an LQR start) is no field: its error names no setting in typed form, and it is
        // reported at its section.
        // A removed key whose default another setting refuses (the policy-iteration rule
        // refuses the law's default `k_c = 100` and `leakage = 0`) has no line in the file:
        // its section's line is the place, and the message must name the setting.
        let removed_and_named = m == "Remove" && names_word(&e.to_string(), leaf(&key));
        if rejected_setting(error).is_none()
            || removed_and_named
            || (m.starts_with("Replace(Array(") && !named.contains('.'))
        {
            continue;
        }
        section_only.push(format!("{file}: {key} {m}: {e}"));
    }
    eprintln!(
        "constructor refusals: {rejected}, {} naming a section or another key although the error names a setting",
        section_only.len()
    );
    assert!(rejected > 100, "only {rejected} constructor refusals");
    report(&section_only, rejected);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Any number of unknown keys in any known table: the first is reported, with work linear
    /// in their number.
    #[test]
    fn many_unknown_keys_are_located_in_linear_work(
        n in 1usize..3_000, table in 0usize..3,
    ) {
        let header = ["[controller.law]", "[controller.buffer]", "[run]"][table];
        let base = builtin("otcp").expect("embedded");
        let extra: String = (0..n).map(|i| format!("zz{i:06} = 1\n")).collect();
        let text = if base.contains(&format!("{header}\n")) {
            base.replacen(&format!("{header}\n"), &format!("{header}\n{extra}"), 1)
        } else {
            format!("{base}\n{header}\n{extra}")
        };
        spans::LOOKUPS.with(|c| c.set(0));
        let e = load_str(&text, "generated.toml").expect_err("unknown keys");
        let lookups = spans::LOOKUPS.with(std::cell::Cell::get);
        prop_assert!(e.key().is_some_and(|k| k.ends_with("zz000000")), "{}", e);
        prop_assert!(lookups <= 10 * n + 100, "{} lookups for {} keys", lookups, n);
    }

    /// Reads stop at their limit whatever the size of what is read: at the limit it fits, one
    /// byte beyond it is refused with the count.
    #[test]
    fn bounded_reads_refuse_exactly_beyond_the_limit(limit in 0u64..5_000, extra in 0u64..3) {
        let data = vec![b'a'; usize::try_from(limit + extra).expect("small")];
        match experiment::limits::read_limited(&data[..], limit) {
            Ok(t) => prop_assert!(extra == 0 && t.len() as u64 == limit),
            Err(experiment::limits::Limited::TooBig(n)) => prop_assert!(extra > 0 && n == limit + 1),
            Err(experiment::limits::Limited::Io(m)) => prop_assert!(false, "{}", m),
        }
    }
}

/// Special files where a scenario file is expected: every kind is refused with what it is,
/// at once (none blocks), and a regular file behind any number of links is read.
#[cfg(unix)]
#[test]
fn special_files_are_refused_without_blocking() {
    let dir = std::env::temp_dir().join(format!("generated-special-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp");
    let fifo = dir.join("fifo");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo")
        .success());
    let sock = dir.join("sock");
    let _listener = std::os::unix::net::UnixListener::bind(&sock).expect("socket");
    let file = dir.join("file.toml");
    std::fs::write(&file, builtin("otcp").expect("embedded")).expect("write");
    let mut link = file.clone();
    for i in 0..5 {
        let next = dir.join(format!("link{i}.toml"));
        std::os::unix::fs::symlink(&link, &next).expect("link");
        link = next;
    }
    let dangling = dir.join("dangling.toml");
    std::os::unix::fs::symlink(dir.join("absent"), &dangling).expect("link");
    for (path, what) in [
        (fifo.clone(), "FIFO"),
        (sock.clone(), "socket"),
        ("/dev/null".into(), "character device"),
        ("/dev/zero".into(), "character device"),
        (dir.clone(), "folder"),
        (dangling.clone(), "no such file"),
    ] {
        let arg = path.to_str().expect("utf-8");
        let e = scenario_text(arg).expect_err(arg);
        assert!(e.to_string().contains(what), "{arg}: {e}");
        let e = experiment::limits::read_text(&path, 1 << 20).expect_err(arg);
        assert!(e.contains(what) || what == "folder", "{arg}: {e}");
    }
    let (text, _) = scenario_text(link.to_str().expect("utf-8")).expect("through links");
    assert_eq!(text, builtin("otcp").expect("embedded"));
    let _ = std::fs::remove_dir_all(&dir);
}
