//! The crate structure the docs promise (docs/architecture.md): no import circles between
//! the modules of `bench` or of `bridge`, and `bench::analysis` kept pure (it reads the
//! run's files; it imports nothing from the run machinery, the CLI or the report).
//!
//! How it checks: every source file of the library is a module (`a/b.rs` and `a/b/mod.rs`
//! are `a::b`); every path beginning `crate::` or `super::` in the code (in `use` trees,
//! with `{…}` groups, and in expressions) is an edge to the deepest module it names. An
//! edge from a module into its own descendants is composition (a parent declares and
//! re-exports its children) and is not counted; every other edge is. Inline
//! `#[cfg(test)] mod tests { … }` blocks are left out (their `super` is the file itself,
//! and test code may reach anywhere). Circles are the strongly connected components
//! (Tarjan) with more than one module.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module path such as `analysis::faults` (the crate root is the empty string).
type Module = String;

/// Module graph: for each module, the modules it imports, with the first line that does.
type Graph = BTreeMap<Module, BTreeMap<Module, String>>;

/// The module a source file under `src/` is, or `None` for binary roots.
fn module_of(rel: &Path) -> Option<Module> {
    let parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.first().map(String::as_str) == Some("bin") || parts == ["main.rs"] {
        return None;
    }
    let mut names: Vec<String> = parts;
    let last = names.pop()?;
    let stem = last.strip_suffix(".rs")?.to_string();
    if stem != "mod" && stem != "lib" {
        names.push(stem);
    }
    Some(names.join("::"))
}

/// Reads every library module of the crate whose `src/` directory is given.
fn read_crate(src: &Path) -> Vec<(Module, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
            .map(|e| e.expect("directory entry").path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut modules = Vec::new();
    for f in files {
        let rel = f.strip_prefix(src).expect("under src");
        if let Some(m) = module_of(rel) {
            let text = std::fs::read_to_string(&f)
                .unwrap_or_else(|e| panic!("reading {}: {e}", f.display()));
            modules.push((m, text));
        }
    }
    modules
}

/// The source without comments and without inline `#[cfg(test)] mod … { … }` blocks.
fn code_of(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let trimmed = line.trim_start();
        if trimmed.starts_with("#[cfg(test)]") {
            // An inline test module: skip it up to its closing brace.
            if let Some(next) = lines.peek() {
                let n = next.trim_start();
                if (n.starts_with("mod ") || n.starts_with("pub mod ")) && n.ends_with('{') {
                    let mut depth = 0i32;
                    for l in lines.by_ref() {
                        depth += l.matches('{').count() as i32;
                        depth -= l.matches('}').count() as i32;
                        if depth <= 0 && l.contains('}') {
                            break;
                        }
                    }
                    continue;
                }
            }
        }
        let code = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// Every full path (as its segments) written after `crate::` or `super::` in `code`,
/// resolved against `module`, with `{…}` groups expanded.
fn referenced_paths(module: &str, code: &str) -> Vec<(Vec<String>, usize)> {
    let bytes = code.as_bytes();
    let mut found = Vec::new();
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut i = 0;
    while i < bytes.len() {
        if !code.is_char_boundary(i) {
            i += 1;
            continue;
        }
        let rest = &code[i..];
        let start_ok = i == 0 || !(ident(bytes[i - 1]) || bytes[i - 1] == b'$');
        let base: Option<Vec<String>> = if start_ok && rest.starts_with("crate::") {
            Some(Vec::new())
        } else if start_ok && rest.starts_with("super::") {
            let mut base: Vec<String> = module
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            base.pop();
            Some(base)
        } else {
            None
        };
        let Some(mut base) = base else {
            i += 1;
            continue;
        };
        let line = code[..i].matches('\n').count() + 1;
        // `crate::` and `super::` are both 7 bytes long.
        let mut j = i + 7;
        // Further `super::` segments climb further.
        while code[j..].starts_with("super::") {
            base.pop();
            j += 7;
        }
        let (paths, end) = parse_tree(code, j);
        for p in paths {
            let mut full = base.clone();
            full.extend(p.into_iter().filter(|s| s != "self"));
            found.push((full, line));
        }
        i = end.max(i + 1);
    }
    found
}

/// Parses a path tree at `at` (`a::b`, `a::{b, c::d}`, `{a, b}`): the paths and the end.
fn parse_tree(code: &str, at: usize) -> (Vec<Vec<String>>, usize) {
    let bytes = code.as_bytes();
    let mut i = at;
    let skip_ws = |i: &mut usize| {
        while *i < bytes.len() && bytes[*i].is_ascii_whitespace() {
            *i += 1;
        }
    };
    skip_ws(&mut i);
    if i < bytes.len() && bytes[i] == b'{' {
        i += 1;
        let mut all = Vec::new();
        loop {
            skip_ws(&mut i);
            if i >= bytes.len() {
                return (all, i);
            }
            if bytes[i] == b'}' {
                return (all, i + 1);
            }
            if bytes[i] == b',' {
                i += 1;
                continue;
            }
            let (paths, end) = parse_tree(code, i);
            if end == i {
                // Not a path (e.g. `*`): skip one character.
                i += 1;
            } else {
                all.extend(paths);
                i = end;
            }
        }
    }
    let start = i;
    while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
        i += 1;
    }
    if i == start {
        return (vec![Vec::new()], i);
    }
    let seg = code[start..i].to_string();
    if code[i..].starts_with("::") {
        let (tails, end) = parse_tree(code, i + 2);
        let paths = tails
            .into_iter()
            .map(|t| {
                let mut p = vec![seg.clone()];
                p.extend(t);
                p
            })
            .collect();
        return (paths, end);
    }
    (vec![vec![seg]], i)
}

/// The module graph of one crate's modules.
fn graph_of(modules: &[(Module, String)]) -> Graph {
    let known: BTreeSet<&str> = modules.iter().map(|(m, _)| m.as_str()).collect();
    let mut graph: Graph = BTreeMap::new();
    for (module, text) in modules {
        let edges = graph.entry(module.clone()).or_default();
        for (path, line) in referenced_paths(module, &code_of(text)) {
            // The deepest known module the path names.
            let mut target = None;
            for n in (0..=path.len()).rev() {
                let candidate = path[..n].join("::");
                if known.contains(candidate.as_str()) {
                    target = Some(candidate);
                    break;
                }
            }
            let Some(target) = target else { continue };
            let descendant = module.is_empty() || target.starts_with(&format!("{module}::"));
            if target == *module || descendant {
                continue;
            }
            edges
                .entry(target)
                .or_insert_with(|| format!("module {module}, line {line}: {}", path.join("::")));
        }
    }
    graph
}

/// The strongly connected components with more than one module (Tarjan's algorithm).
fn circles(graph: &Graph) -> Vec<Vec<Module>> {
    struct State<'a> {
        graph: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        on_stack: BTreeSet<&'a str>,
        stack: Vec<&'a str>,
        next: usize,
        out: Vec<Vec<Module>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        s.index.insert(v, s.next);
        s.low.insert(v, s.next);
        s.next += 1;
        s.stack.push(v);
        s.on_stack.insert(v);
        if let Some(edges) = s.graph.get(v) {
            for w in edges.keys() {
                let w = w.as_str();
                if !s.index.contains_key(w) {
                    visit(s, w);
                    let lw = s.low[w];
                    let lv = s.low[v];
                    s.low.insert(v, lv.min(lw));
                } else if s.on_stack.contains(w) {
                    let iw = s.index[w];
                    let lv = s.low[v];
                    s.low.insert(v, lv.min(iw));
                }
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                component.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                component.sort();
                s.out.push(component);
            }
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        on_stack: BTreeSet::new(),
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

/// A readable account of each circle: its modules and the edges that close it.
fn describe(graph: &Graph, found: &[Vec<Module>]) -> String {
    let mut text = String::new();
    for component in found {
        text.push_str(&format!("circle: {}\n", component.join(" <-> ")));
        for a in component {
            for (b, why) in &graph[a] {
                if component.contains(b) {
                    text.push_str(&format!("  {a} -> {b}  ({why})\n"));
                }
            }
        }
    }
    text
}

fn crate_src(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(name)
        .join("src")
}

/// Catches an import circle between modules of `bench` or `bridge` (for example
/// `analysis` importing the supervisor's types while `run` imports `analysis`, or
/// `bridge::decode` and `bridge::io` importing each other): the failure names every
/// module of each circle and the lines that close it.
#[test]
fn bench_and_bridge_have_no_import_circles() {
    let mut report = String::new();
    for name in ["bench", "bridge"] {
        let modules = read_crate(&crate_src(name));
        assert!(
            modules.len() > 5,
            "{name}: only {} modules read — is the source path right?",
            modules.len()
        );
        let graph = graph_of(&modules);
        let found = circles(&graph);
        if !found.is_empty() {
            report.push_str(&format!("{name}:\n{}", describe(&graph, &found)));
        }
    }
    assert!(report.is_empty(), "import circles:\n{report}");
}

/// Catches `bench::analysis` (pure functions of a run's files) importing the run
/// machinery, the CLI or the report, directly or through another module.
#[test]
fn the_analysis_imports_nothing_from_run_cli_or_report() {
    let modules = read_crate(&crate_src("bench"));
    let graph = graph_of(&modules);
    let forbidden = ["run", "cli", "report"];
    let mut bad = Vec::new();
    // Everything reachable from analysis.
    for (m, edges) in &graph {
        if m != "analysis" && !m.starts_with("analysis::") {
            continue;
        }
        let mut seen = BTreeSet::new();
        let mut todo: Vec<(String, String)> = edges
            .iter()
            .map(|(t, why)| (t.clone(), why.clone()))
            .collect();
        while let Some((t, why)) = todo.pop() {
            if !seen.insert(t.clone()) {
                continue;
            }
            let top = t.split("::").next().unwrap_or_default();
            if forbidden.contains(&top) {
                bad.push(format!("{m} reaches {t} (first step: {why})"));
                continue;
            }
            if let Some(next) = graph.get(&t) {
                todo.extend(next.iter().map(|(n, w)| (n.clone(), w.clone())));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Catches a circle check that cannot fail: a synthetic crate with a two-module circle
/// through a `use` group and another through `super::super::` and an expression
/// path is reported with exactly those modules, and the parent-to-child re-export, the
/// inline test module and a comment are not counted as edges.
#[test]
fn the_circle_check_finds_circles() {
    let m = |name: &str, text: &str| (name.to_string(), text.to_string());
    let modules = vec![
        m("", "pub mod a;\npub mod b;\npub mod c;\npub use a::X;\n"),
        m("a", "use crate::{b::{self, Y}, c};\npub struct X;\n"),
        m("b", "pub struct Y;\nfn f() { let _ = crate::a::X; }\n"),
        m("c", "pub mod d;\n// crate::a is only mentioned here\n"),
        m(
            "c::d",
            "use super::super::e::Z;\n#[cfg(test)]\nmod tests {\n    use crate::a::X;\n}\n",
        ),
        m("e", "pub struct Z;\npub fn g() { super::c::d::h(); }\n"),
        m("e::inner", "use super::Z;\n"),
    ];
    let graph = graph_of(&modules);
    let mut found = circles(&graph);
    found.sort();
    let expected: Vec<Vec<Module>> = vec![
        vec!["a".into(), "b".into()],
        vec!["c::d".into(), "e".into()],
    ];
    assert_eq!(found, expected, "{}", describe(&graph, &found));
    // The inline test module's `crate::a` and the comment are no edges.
    assert!(!graph["c::d"].contains_key("a"));
    assert!(!graph["c"].contains_key("a"));
}

/// The real-time flags and the one file allowed to define each as a clap argument.
const RT_FLAGS: [(&str, &str); 5] = [
    ("rt_priority", "shared/src/rt.rs"),
    ("mlock", "shared/src/rt.rs"),
    ("busy_poll", "shared/src/rt.rs"),
    ("pre_spin_us", "shared/src/rt.rs"),
    ("rt_report", "shared/src/rt.rs"),
];

/// The clap fields named `field` in `text`: a `pub field:` line whose attribute block
/// (the lines above it, doc comments included) has an `#[arg(`, with its line number.
fn clap_fields(text: &str, field: &str) -> Vec<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let mut found = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if !l.trim_start().starts_with(&format!("pub {field}:")) {
            continue;
        }
        let attrs = lines[..i]
            .iter()
            .rev()
            .map(|l| l.trim_start())
            .take_while(|l| l.starts_with("///") || l.starts_with("#["));
        if attrs.into_iter().any(|l| l.starts_with("#[arg(")) {
            found.push(i + 1);
        }
    }
    found
}

/// Catches a real-time flag (`--rt-priority`, `--mlock`, `--busy-poll`, `--pre-spin-us`,
/// `--rt-report`) defined again by some command instead of flattening `shared::rt`'s one
/// definition (`bench core` and `bench ipc` had their own `--rt-priority`, with its own
/// range check), and a scan that finds nothing.
#[test]
fn the_real_time_flags_are_defined_once() {
    let mut files = Vec::new();
    for name in ["shared", "plant", "controller", "bench", "bridge"] {
        let src = crate_src(name);
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            for e in std::fs::read_dir(dir).expect("read src").flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    out.push(p);
                }
            }
        }
        walk(&src, &mut files);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut bad = Vec::new();
    for (field, home) in RT_FLAGS {
        let mut defs = Vec::new();
        for f in &files {
            let text = std::fs::read_to_string(f).expect("read source");
            let rel = f
                .strip_prefix(&root)
                .unwrap_or(f)
                .display()
                .to_string()
                .replace("/../", "/");
            for line in clap_fields(&text, field) {
                defs.push(format!("{rel}:{line}"));
            }
        }
        if defs.len() != 1 || !defs[0].starts_with(home) {
            bad.push(format!(
                "--{}: defined at {defs:?}, want once in {home}",
                field.replace('_', "-")
            ));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // The scan itself: a local definition is found, a flattened one is not.
    let local =
        "    /// SCHED_FIFO priority.\n    #[arg(long)]\n    pub rt_priority: Option<i32>,\n";
    let flat = "    #[command(flatten)]\n    pub rt_priority: RtPriority,\n";
    assert_eq!(clap_fields(local, "rt_priority"), vec![3]);
    assert!(clap_fields(flat, "rt_priority").is_empty());
}
