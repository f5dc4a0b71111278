//! The README and `docs/` stay usable: the README stays a short front door, every
//! relative link and every `docs/…` path they name resolves to a file, `docs/README.md`
//! indexes every page, every command they quote for `bench`, `plant`, `controller` or
//! `sensor-bridge` names a subcommand and flags that the binary's `--help` still has and
//! parses as written, and every quoted `sh` block runs, in a short form, in a folder laid
//! out like a clone (`every_quoted_command_runs_in_short_form`; what is not run is listed
//! with its reason).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The README's length limit (issue 20: a front door, not a manual).
const README_MAX_LINES: usize = 250;

/// The workspace root (this crate lives in `bench/`).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// `README.md` and every `docs/*.md`, as (path, text).
fn pages() -> Vec<(PathBuf, String)> {
    let root = root();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("read docs/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
        .into_iter()
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, t)
        })
        .collect()
}

/// `page`'s path from the workspace root, as the failures name it.
fn relative(root: &Path, page: &Path) -> String {
    page.strip_prefix(root)
        .unwrap_or(page)
        .display()
        .to_string()
}

/// The text outside fenced code blocks.
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The targets of the Markdown links `[text](target)` in `text` (outside code fences).
fn link_targets(text: &str) -> Vec<String> {
    let p = prose(text);
    let mut v = Vec::new();
    let mut rest = p.as_str();
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(end) = rest.find(')') {
            v.push(rest[..end].trim().to_string());
            rest = &rest[end..];
        }
    }
    v
}

/// The `docs/NAME.md` paths named in backticks in `text` (repository-relative).
fn named_docs_paths(text: &str) -> Vec<String> {
    let mut v = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("`docs/") {
        rest = &rest[i + 1..];
        if let Some(end) = rest.find('`') {
            let p = &rest[..end];
            if p.ends_with(".md") && !p.contains(' ') {
                v.push(p.to_string());
            }
            rest = &rest[end..];
        }
    }
    v
}

/// Catches a README that has grown back into a manual.
#[test]
fn the_readme_stays_a_front_door() {
    let t = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let n = t.lines().count();
    assert!(
        n <= README_MAX_LINES,
        "README.md has {n} lines, the limit is {README_MAX_LINES}: move the detail to docs/"
    );
}

/// Catches a link or a named `docs/…` page that points at a file that was moved,
/// renamed or never written.
#[test]
fn every_relative_link_and_docs_path_resolves() {
    let root = root();
    let mut broken = Vec::new();
    for (page, text) in pages() {
        let dir = page.parent().unwrap_or(&root).to_path_buf();
        for target in link_targets(&text) {
            if target.starts_with("http://")
                || target.starts_with("https://")
                || target.starts_with("mailto:")
                || target.starts_with('#')
            {
                continue;
            }
            let file = target.split('#').next().unwrap_or("");
            if !dir.join(file).exists() {
                broken.push(format!("{}: link ({target})", page.display()));
            }
        }
        for p in named_docs_paths(&text) {
            if !root.join(&p).exists() {
                broken.push(format!("{}: `{p}`", page.display()));
            }
        }
    }
    assert!(broken.is_empty(), "unresolved:\n{}", broken.join("\n"));
}

/// Catches a docs page that was added but not listed in the index, or an index that
/// lists one that is gone (the latter also by the link check).
#[test]
fn the_docs_index_lists_every_page() {
    let root = root();
    let index = std::fs::read_to_string(root.join("docs/README.md")).expect("docs/README.md");
    let linked = link_targets(&index);
    let mut missing = Vec::new();
    for (page, _) in pages() {
        let Some(name) = page.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        if page.parent() != Some(root.join("docs").as_path()) || name == "README.md" {
            continue;
        }
        if !linked.iter().any(|l| l == name) {
            missing.push(name.to_string());
        }
    }
    assert!(
        missing.is_empty(),
        "docs/README.md does not list: {}",
        missing.join(", ")
    );
}

/// One quoted command: which program, its words (subcommands and arguments) and flags.
#[derive(Debug)]
struct Quoted {
    origin: String,
    program: &'static str,
    words: Vec<String>,
}

/// The program a token runs, by its file name (`$B/bench`, `target/release/plant`, …).
fn program_of(token: &str) -> Option<&'static str> {
    let base = token.rsplit('/').next().unwrap_or(token);
    match base {
        "bench" => Some("bench"),
        "plant" => Some("plant"),
        "controller" => Some("controller"),
        "sensor-bridge" => Some("sensor-bridge"),
        _ => None,
    }
}

/// The commands quoted in `sh` code blocks of `text`: continuation lines joined, shell
/// variables set earlier in the block substituted, comments dropped, one command per
/// `;`/`&&`/`&` segment. `cargo run -p CRATE [--bin BIN] -- …` counts as the binary.
fn quoted_commands(origin: &str, text: &str) -> Vec<Quoted> {
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut vars: BTreeMap<String, String> = BTreeMap::new();
    let mut pending = String::new();
    for (no, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("```") {
            in_sh = !in_sh && (t == "```sh" || t == "```bash");
            vars.clear();
            continue;
        }
        if !in_sh {
            continue;
        }
        let code = match line.find(" #") {
            Some(i) => &line[..i],
            None if t.starts_with('#') => "",
            None => line,
        };
        if let Some(c) = code.trim_end().strip_suffix('\\') {
            pending.push_str(c);
            pending.push(' ');
            continue;
        }
        pending.push_str(code);
        let full = std::mem::take(&mut pending);
        let mut segment: Vec<String> = Vec::new();
        let tokens = full
            .replace(';', " ; ")
            .split_whitespace()
            .map(str::to_string)
            .collect::<Vec<_>>();
        for tok in tokens.into_iter().chain(std::iter::once(";".into())) {
            if tok == ";" || tok == "&&" || tok == "&" || tok == "||" {
                let seg = std::mem::take(&mut segment);
                if let Some(q) = parse_segment(&format!("{origin}:{}", no + 1), &seg, &mut vars) {
                    out.push(q);
                }
                continue;
            }
            segment.push(tok);
        }
    }
    out
}

/// One shell segment: a variable assignment (remembered) or perhaps a quoted command.
fn parse_segment(
    origin: &str,
    seg: &[String],
    vars: &mut BTreeMap<String, String>,
) -> Option<Quoted> {
    let first = seg.first()?;
    if let Some((k, v)) = first.split_once('=') {
        if seg.len() == 1 && !k.is_empty() && k.chars().all(|c| c.is_ascii_uppercase() || c == '_')
        {
            vars.insert(k.to_string(), v.to_string());
            return None;
        }
    }
    let subst = |s: &str| {
        let mut s = s.to_string();
        for (k, v) in vars.iter() {
            s = s.replace(&format!("${k}"), v);
        }
        s
    };
    let seg: Vec<String> = seg.iter().map(|s| subst(s)).collect();
    let (program, rest) = if seg[0] == "cargo" {
        if seg.get(1).map(String::as_str) != Some("run") || seg.iter().any(|s| s == "--example") {
            return None;
        }
        let sep = seg.iter().position(|s| s == "--")?;
        let krate = seg
            .iter()
            .position(|s| s == "-p")
            .and_then(|i| seg.get(i + 1))?;
        let bin = seg
            .iter()
            .position(|s| s == "--bin")
            .and_then(|i| seg.get(i + 1));
        (program_of(bin.unwrap_or(krate))?, &seg[sep + 1..])
    } else {
        (program_of(&seg[0])?, &seg[1..])
    };
    let words = rest
        .iter()
        .map(|w| w.trim_matches(|c| c == '[' || c == ']').to_string())
        .filter(|w| !w.is_empty())
        .collect();
    Some(Quoted {
        origin: origin.to_string(),
        program,
        words,
    })
}

/// The `bench` command line for a program's subcommand path (bench re-enters itself as
/// each role, with the role's own command line).
fn bench_args(program: &str, path: &[String]) -> Vec<String> {
    let mut v = Vec::new();
    if program != "bench" {
        v.push(program.to_string());
    }
    v.extend(path.iter().cloned());
    v.push("--help".into());
    v
}

/// Whether `help` (a clap help text) is the help of subcommand `word`: its usage line
/// names it (a positional value such as `out/run` is shown as `<DIR>` instead).
fn is_help_of(help: &str, word: &str) -> bool {
    help.lines()
        .find_map(|l| l.strip_prefix("Usage: "))
        .is_some_and(|u| u.split_whitespace().any(|t| t == word))
}

/// Catches a command quoted in the README or docs whose subcommand or flag was renamed
/// or removed: each one's `--help` must succeed and list every flag the quote uses.
#[test]
fn every_quoted_command_names_existing_subcommands_and_flags() {
    let root = root();
    let mut quoted = Vec::new();
    for (page, text) in pages() {
        let rel = relative(&root, &page);
        quoted.extend(quoted_commands(&rel, &text));
    }
    assert!(
        quoted.len() >= 10,
        "found only {} quoted commands: the parser lost them",
        quoted.len()
    );
    let mut help_cache: BTreeMap<Vec<String>, (bool, String)> = BTreeMap::new();
    let mut help = |args: Vec<String>| {
        help_cache
            .entry(args.clone())
            .or_insert_with(|| {
                let o = common::bench().args(&args).output().expect("spawn bench");
                (
                    o.status.success(),
                    String::from_utf8_lossy(&o.stdout).into_owned(),
                )
            })
            .clone()
    };
    let mut bad = Vec::new();
    for q in &quoted {
        if q.words.first().is_some_and(|w| w == "--help") {
            continue;
        }
        let mut path: Vec<String> = Vec::new();
        let mut text = String::new();
        for w in q.words.iter().take_while(|w| !w.starts_with('-')) {
            let mut next = path.clone();
            next.push(w.clone());
            let (ok, t) = help(bench_args(q.program, &next));
            if !ok || !is_help_of(&t, w) {
                break;
            }
            path = next;
            text = t;
        }
        if path.is_empty() {
            bad.push(format!(
                "{}: `{} {}`: no such subcommand",
                q.origin,
                q.program,
                q.words.join(" ")
            ));
            continue;
        }
        for w in &q.words {
            let Some(flag) = w.strip_prefix("--") else {
                continue;
            };
            let flag = flag.split('=').next().unwrap_or(flag);
            if flag.is_empty() || flag == "help" {
                continue;
            }
            let listed = text
                .split(|c: char| c.is_whitespace() || c == ',')
                .any(|t| t == format!("--{flag}"));
            if !listed {
                bad.push(format!(
                    "{}: `{} {}`: no flag --{flag}",
                    q.origin,
                    q.program,
                    path.join(" ")
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} stale commands:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// The words of a quoted command up to a pipe or a redirection, shell quotes removed.
fn command_words(words: &[String]) -> Vec<String> {
    words
        .iter()
        .take_while(|w| !(w.starts_with('|') || w.starts_with('>') || w.starts_with("2>")))
        .map(|w| w.trim_matches(|c| c == '"' || c == '\'').to_string())
        .filter(|w| !w.is_empty())
        .collect()
}

/// A placeholder the prose explains (`N`, `FILE`, `LAT,LON`, `$OUT`): not a value clap
/// could check.
fn is_placeholder(w: &str) -> bool {
    w.starts_with('$')
        || w.starts_with('<')
        || (w.chars().any(|c| c.is_ascii_uppercase())
            && w.chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || "_,.".contains(c)))
}

/// `words` as a command line to parse: a flag whose value is a placeholder is left out
/// with its value, a positional placeholder (`decode FILE`) stands as a plain word, an
/// ellipsis (`…`) is dropped, and of alternatives (`arma|exact|pid`) the first is taken.
fn without_placeholders(words: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for w in words {
        if w == "…" || w == "..." {
            continue;
        }
        if is_placeholder(w) {
            if out.last().is_some_and(|f| f.starts_with("--")) {
                out.pop();
            } else {
                out.push("placeholder".to_string());
            }
            continue;
        }
        match w.split_once('|') {
            Some((first, _)) if !first.is_empty() => out.push(first.to_string()),
            _ => out.push(w.clone()),
        }
    }
    out
}

/// Whether `program words…` is a command line its binary accepts: parsed in process
/// by the binary's own clap definition (value types and ranges clap checks, conflicts,
/// required arguments); `bench plant|controller|vessel|sensor-bridge …` as the role's.
fn parse_as(program: &str, words: &[String]) -> Result<(), String> {
    use clap::Parser;
    if program == "bench" {
        let role = match words.first().map(String::as_str) {
            Some("plant" | "vessel") => Some("plant"),
            Some("controller") => Some("controller"),
            Some("sensor-bridge") => Some("sensor-bridge"),
            _ => None,
        };
        if let Some(r) = role {
            return parse_as(r, &words[1..]);
        }
    }
    let argv = std::iter::once(program.to_string()).chain(words.iter().cloned());
    let r = match program {
        "bench" => bench::cli::Cli::try_parse_from(argv).map(drop),
        "plant" => plant::cli::Cli::try_parse_from(argv).map(drop),
        "controller" => controller::cli::Cli::try_parse_from(argv).map(drop),
        "sensor-bridge" => plant::sensor_bridge::Cli::try_parse_from(argv).map(drop),
        other => return Err(format!("unknown program {other}")),
    };
    match r {
        Ok(()) => Ok(()),
        // --help, --version.
        Err(e) if !e.use_stderr() => Ok(()),
        Err(e) => Err(e.to_string().lines().next().unwrap_or_default().to_string()),
    }
}

/// Catches a command quoted in the README or docs that its binary no longer accepts as
/// written (short of running it): a value of the wrong type, two flags that now
/// conflict, a required argument added, a positional argument removed. Each quote is
/// parsed in process by its binary's own command-line definition, flags whose value is
/// a placeholder the prose explains (`--steps N`) left out.
#[test]
fn every_quoted_command_parses_as_written() {
    let root = root();
    let mut n = 0;
    let mut bad = Vec::new();
    for (page, text) in pages() {
        let rel = relative(&root, &page);
        for q in quoted_commands(&rel, &text) {
            let words = without_placeholders(&command_words(&q.words));
            n += 1;
            if let Err(e) = parse_as(q.program, &words) {
                bad.push(format!(
                    "{}: `{} {}`: {e}",
                    q.origin,
                    q.program,
                    words.join(" ")
                ));
            }
        }
    }
    assert!(
        n >= 10,
        "found only {n} quoted commands: the parser lost them"
    );
    assert!(
        bad.is_empty(),
        "{} of {n} quoted commands do not parse:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

// ---------------------------------------------------------------------------------
// Running the quoted commands, in their short form.

/// Shell blocks (or, in a synopsis block, single lines) that are not run here, and why:
/// (page, the start of the block's or line's first command, reason). Every entry must
/// still match a block, so a stale one is noticed.
const NOT_RUN: &[(&str, &str, &str)] = &[
    (
        "README.md",
        "cargo test --workspace",
        "the test suite itself",
    ),
    (
        "docs/recorder.md",
        "PROPTEST_CASES=",
        "the test suite's own fuzz tests",
    ),
    (
        "docs/running.md",
        "cargo bench",
        "a criterion benchmark (a release build of its own)",
    ),
    (
        "docs/performance.md",
        "valgrind",
        "a profiling recipe (valgrind is not installed)",
    ),
    (
        "docs/timing.md",
        "cargo mutants",
        "a mutation run of about an hour",
    ),
    (
        "docs/sweep.md",
        "sudo scripts/slurm/cluster.sh up",
        "tests/sweep_slurm.rs runs it on a single-node Slurm cluster",
    ),
    (
        "docs/sweep.md",
        "export BENCH=$HOME/bin/bench",
        "a real cluster's partition and scratch space",
    ),
    (
        "docs/sweep.md",
        "hq submit",
        "needs HyperQueue (not installed)",
    ),
];

/// A fenced `sh`/`bash` block: where it starts and its logical lines (continuations
/// joined, comments dropped), each with its line number.
#[derive(Debug)]
struct ShBlock {
    page: String,
    line: usize,
    lines: Vec<(usize, String)>,
}

/// The `sh`/`bash` blocks of `text`.
fn sh_blocks(page: &str, text: &str) -> Vec<ShBlock> {
    let mut out = Vec::new();
    let mut cur: Option<ShBlock> = None;
    let mut pending = String::new();
    let mut pending_at = 0;
    for (no, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("```") {
            match cur.take() {
                Some(b) => out.push(b),
                None if t == "```sh" || t == "```bash" => {
                    cur = Some(ShBlock {
                        page: page.to_string(),
                        line: no + 1,
                        lines: Vec::new(),
                    })
                }
                None => {}
            }
            continue;
        }
        let Some(b) = cur.as_mut() else { continue };
        let code = match line.find(" #") {
            Some(i) => &line[..i],
            None if t.starts_with('#') => "",
            None => line,
        };
        if pending.is_empty() {
            pending_at = no + 1;
        }
        if let Some(c) = code.trim_end().strip_suffix('\\') {
            pending.push_str(c.trim());
            pending.push(' ');
            continue;
        }
        pending.push_str(code.trim());
        let full = std::mem::take(&mut pending);
        if !full.trim().is_empty() {
            b.lines.push((pending_at, full.trim().to_string()));
        }
    }
    out
}

/// Whether a token is a synopsis's: an optional part (`[--json]`), an alternative
/// (`arma|exact`, a bare `|` between two forms), an ellipsis, or a placeholder the prose
/// explains (`N`, `FILE`, `HOST:PORT`) — not a shell variable (`$B`).
fn is_synopsis_token(w: &str) -> bool {
    w.starts_with('[')
        || w.ends_with(']')
        || w == "…"
        || w.contains("HOST:PORT")
        || w.contains("file:PATH")
        || (!w.starts_with('$') && is_placeholder(w))
}

/// A value for a placeholder, by the flag it follows (or, positional, the subcommand).
fn placeholder_value(flag: &str, instance: &str) -> Option<String> {
    let v = match flag {
        "--scenario" => "scenarios/dp-disturbed-noisy.toml",
        "--controller" => "arma",
        "--horizon" => "2",
        "--steps" => "300",
        "--samples" => "200",
        "--rt-priority" => "10",
        "--instance" => return Some(instance.to_string()),
        "--datum" => "55.7,12.6",
        "--replay-speed" => "20",
        "--rate-hz" => "50",
        "--newton-iterations" => "2",
        "--csv" => "out/placeholder.csv",
        "--markdown" => "out/placeholder.md",
        "decode" => "bridge/tests/data/real_sentences.nmea",
        _ => return None,
    };
    Some(v.to_string())
}

/// A synopsis line as one command to run: optional parts taken, the first of each set of
/// alternatives, placeholders given a value ([`placeholder_value`]) or, with none known,
/// their flag left out.
fn fill_synopsis(line: &str, instance: &str) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut depth = 0i32;
    let mut skip_group = false;
    let mut skip_next = false;
    for raw in line.split_whitespace() {
        let opens = raw.chars().take_while(|&c| c == '[').count() as i32;
        let closes = raw.chars().rev().take_while(|&c| c == ']').count() as i32;
        let w = raw.trim_matches(|c| c == '[' || c == ']');
        depth += opens;
        let was_skipping = skip_group;
        if raw == "|" {
            if depth > 0 {
                skip_group = true;
            } else {
                skip_next = true;
            }
        }
        depth -= closes;
        if skip_group && depth <= 0 {
            skip_group = false;
        }
        if raw == "|" || was_skipping || w.is_empty() || w == "…" || w == "..." {
            continue;
        }
        if std::mem::take(&mut skip_next) {
            continue;
        }
        let w = w.replace("HOST:PORT", "127.0.0.1:47199");
        if !w.starts_with('$') && is_placeholder(&w) {
            let key = out.last().cloned().unwrap_or_default();
            match placeholder_value(&key, instance) {
                Some(v) => out.push(v),
                None if key.starts_with("--") => {
                    out.pop();
                }
                None => out.push(w),
            }
            continue;
        }
        match w.split_once('|') {
            Some((first, _)) if !first.is_empty() => out.push(first.to_string()),
            _ => out.push(w),
        }
    }
    out.join(" ")
}

/// The short form of one shell line: every quoted run made short enough for the suite
/// (at most 3 s of `--duration`, 300 `--steps`, 200 `--samples`, one seed, one start,
/// the first current and direction of a grid, one `--tune-pid` round, `repeat 1`), a
/// `bench run` without a length given 300 ticks, `bench core` 2000 steps, `bench ipc`
/// 200 samples, `bench monitor` one snapshot (`--once`; the terminal UI is
/// `tests/monitor.rs`'s), a `--realtime` run 3 ticks; literal instance names made
/// unique to this test process.
fn short_form(line: &str, suffix: &str) -> String {
    let toks: Vec<String> = line.split_whitespace().map(str::to_string).collect();
    let num = |s: &str| s.parse::<f64>().ok();
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        let t = toks[i].clone();
        let next = toks.get(i + 1).cloned();
        let mut push2 = |a: String, b: String| {
            out.push(a);
            out.push(b);
        };
        match (t.as_str(), next) {
            ("--duration" | "--duration-s", Some(v)) if num(&v).is_some_and(|x| x > 3.0) => {
                push2(t, "3".into());
                i += 2;
            }
            ("--steps", Some(v)) if num(&v).is_some_and(|x| x > 300.0) => {
                push2(t, "300".into());
                i += 2;
            }
            ("--samples", Some(v)) if num(&v).is_some_and(|x| x > 200.0) => {
                push2(t, "200".into());
                i += 2;
            }
            ("--seeds", Some(v)) => {
                let s = match v.split_once('-') {
                    Some((a, _)) => format!("{a}-{a}"),
                    None => "1".into(),
                };
                push2(t, s);
                i += 2;
            }
            ("--starts" | "--tune-pid", Some(_)) => {
                push2(t, "1".into());
                i += 2;
            }
            ("--currents" | "--directions", Some(v)) => {
                let first = v.split(',').next().unwrap_or(&v).to_string();
                push2(t, first);
                i += 2;
            }
            ("repeat", Some(v)) if num(&v).is_some() => {
                push2(t, "1".into());
                i += 2;
            }
            ("--instance", Some(v)) if !v.starts_with('$') => {
                push2(t, format!("{v}-{suffix}"));
                i += 2;
            }
            _ => {
                match t.split_once('=') {
                    Some(("I", v)) if !v.is_empty() => out.push(format!("I={v}-{suffix}")),
                    _ => out.push(t),
                }
                i += 1;
            }
        }
    }
    // Per command: the additions that need to know the program and subcommand.
    let mut result: Vec<String> = Vec::new();
    let mut seg: Vec<String> = Vec::new();
    let flush = |seg: &mut Vec<String>, result: &mut Vec<String>| {
        let mut s = std::mem::take(seg);
        let head = s
            .iter()
            .position(|w| w != "do" && w != "then" && !w.contains('='))
            .unwrap_or(0);
        let prog = s.get(head).and_then(|w| program_of(w));
        let words: Vec<String> = s.iter().skip(head + 1).cloned().collect();
        let (prog, words) = match (s.get(head).map(String::as_str), prog) {
            (Some("cargo"), _) if words.first().is_some_and(|w| w == "run") => {
                let after = |f: &str| {
                    let k = words.iter().position(|w| w == f)?;
                    words.get(k + 1).cloned()
                };
                let prog = after("--bin").or_else(|| after("-p"));
                match words.iter().position(|w| w == "--") {
                    Some(p) => (prog.and_then(|b| program_of(&b)), words[p + 1..].to_vec()),
                    None => (None, words),
                }
            }
            (_, p) => (p, words),
        };
        let end = s
            .iter()
            .position(|w| w.starts_with('>') || w.starts_with("2>"))
            .unwrap_or(s.len());
        let has = |f: &str| words.iter().any(|w| w == f);
        let sub = words.first().map(String::as_str);
        let mut add: Vec<&str> = Vec::new();
        if prog == Some("bench") {
            match sub {
                Some("run") if has("--realtime") && !has("--steps") => add.extend(["--steps", "3"]),
                Some("run") if !has("--steps") && !has("--duration") => {
                    add.extend(["--steps", "300"])
                }
                Some("core") if !has("--steps") => add.extend(["--steps", "2000"]),
                Some("ipc") if !has("--samples") => add.extend(["--samples", "200"]),
                Some("monitor") if !has("--once") => add.push("--once"),
                _ => {}
            }
        }
        if prog == Some("bench") && sub == Some("run") && has("--realtime") {
            if let Some(k) = s.iter().position(|w| w == "--steps") {
                if let Some(v) = s.get_mut(k + 1) {
                    *v = "3".into();
                }
            }
        }
        for (k, a) in add.into_iter().enumerate() {
            s.insert(end + k, a.to_string());
        }
        result.extend(s);
    };
    for t in out {
        if matches!(t.as_str(), ";" | "&&" | "&" | "||" | "|") || t.ends_with(';') {
            let (body, sep) = match t.strip_suffix(';') {
                Some(b) if !b.is_empty() => (Some(b.to_string()), ";".to_string()),
                _ => (None, t),
            };
            if let Some(b) = body {
                seg.push(b);
            }
            flush(&mut seg, &mut result);
            result.push(sep);
        } else {
            seg.push(t);
        }
    }
    flush(&mut seg, &mut result);
    result.join(" ")
}

/// The `NAME=value` assignments of a shell line (at the start of a command), which the
/// page's later blocks may use (`$B`, `$I`), as a reader's shell would keep them.
fn assignments(line: &str) -> Vec<String> {
    let mut v = Vec::new();
    let mut at_start = true;
    for t in line.split_whitespace() {
        if at_start {
            if let Some((k, _)) = t.split_once('=') {
                if !k.is_empty() && k.chars().all(|c| c.is_ascii_uppercase() || c == '_') {
                    v.push(t.to_string());
                }
            }
        }
        at_start = matches!(t, ";" | "&&" | "&" | "||" | "|");
    }
    v
}

/// The program, its role and subcommand of a command line: `bench …`, `plant …`,
/// `cargo run -p CRATE [--bin BIN] -- …`, `$B/sensor-bridge …`.
fn role_of(cmd: &str) -> Option<(&'static str, String)> {
    let w: Vec<&str> = cmd.split_whitespace().collect();
    let (prog, rest): (&'static str, Vec<&str>) = if w.first() == Some(&"cargo") {
        let after = |f: &str| w.iter().position(|x| *x == f).and_then(|k| w.get(k + 1));
        let name = after("--bin").or_else(|| after("-p"))?;
        let sep = w.iter().position(|x| *x == "--")?;
        (program_of(name)?, w[sep + 1..].to_vec())
    } else {
        (program_of(w.first()?)?, w[1..].to_vec())
    };
    Some((prog, rest.first()?.to_string()))
}

/// A synopsis line of one loop role, with the peers it needs to run (the by-hand blocks
/// show them): a plant gets a controller, a controller a plant, a sensor bridge a
/// controller and the simulated NMEA vessel on the ports it names; a role given no length
/// is given one (`--steps`; the bridge monitor `--duration-s 3`). Any other line as it is.
fn with_peers(cmd: &str) -> String {
    let Some((prog, sub)) = role_of(cmd) else {
        return cmd.to_string();
    };
    let w: Vec<&str> = cmd.split_whitespace().collect();
    let value = |f: &str| {
        w.iter()
            .position(|x| *x == f)
            .and_then(|k| w.get(k + 1))
            .copied()
    };
    let instance = value("--instance").unwrap_or("doc");
    let steps = |n: u32| {
        if value("--steps").is_some() {
            String::new()
        } else {
            format!(" --steps {n}")
        }
    };
    match (prog, sub.as_str()) {
        ("plant", "run") if value("--nmea-out").is_none() => format!(
            "controller run --instance {instance} &\nsleep 0.3\n{cmd}{}\nwait",
            steps(400)
        ),
        ("controller", "run") => {
            format!("{cmd} &\nsleep 0.3\nplant run --instance {instance} --steps 300\nwait")
        }
        ("sensor-bridge", "run") => {
            let port = |url: Option<&str>| {
                url.and_then(|u| u.rsplit(':').next())
                    .unwrap_or("0")
                    .to_string()
            };
            let nmea = port(value("--nmea-in"));
            let cmds = port(value("--commands-out"));
            format!(
                "controller run --instance {instance} --scenario dp-disturbed &\n\
                 plant run --scenario dp-disturbed --rate-hz 50 --steps 300 \
                 --nmea-out udp://127.0.0.1:{nmea} --nmea-cmd-in udp://127.0.0.1:{cmds} \
                 --nmea-datum 55.7,12.6 --startup-timeout 60 &\nsleep 0.5\n{cmd}{}\nwait",
                // 6 s at the bridge's default 10 Hz, 1.2 s at the vessel's 50 Hz.
                steps(if value("--rate-hz").is_some() {
                    300
                } else {
                    60
                })
            )
        }
        ("sensor-bridge", "monitor") if value("--duration-s").is_none() => {
            format!("{cmd} --duration-s 3")
        }
        _ => cmd.to_string(),
    }
}

/// A folder laid out like a clone for the quoted commands to run in: the repository's
/// input folders linked, `target/release` and `target/tune` (and `bin/`, put first on
/// `PATH`) holding `bench`, `plant`, `controller` and `sensor-bridge` as the test's
/// `bench` (which is each role), `docs/figures` and `out/` its own.
fn sandbox(dir: &Path) {
    let root = root();
    let _ = std::fs::remove_dir_all(dir);
    for d in [
        "target/release",
        "target/tune",
        "bin",
        "docs/figures",
        "out",
    ] {
        std::fs::create_dir_all(dir.join(d)).expect("sandbox folder");
    }
    for d in ["scenarios", "sweeps", "vessels", "scripts", "bridge"] {
        std::os::unix::fs::symlink(root.join(d), dir.join(d)).expect("sandbox link");
    }
    let bench = env!("CARGO_BIN_EXE_bench");
    for (name, role) in [
        ("bench", ""),
        ("plant", "plant"),
        ("controller", "controller"),
        ("sensor-bridge", "sensor-bridge"),
    ] {
        let script = format!("#!/bin/sh\nexec '{bench}' {role} \"$@\"\n");
        for d in ["target/release", "target/tune", "bin"] {
            let p = dir.join(d).join(name);
            std::fs::write(&p, &script).expect("wrapper");
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        }
    }
}

/// The prelude of every script: fail on the first failing command, `cargo build` a no-op
/// (the binaries are built), `cargo run -p CRATE [--bin BIN] -- …` the binary, any other
/// cargo command refused (it must be in [`NOT_RUN`]), and `wait` failing if a background
/// job failed.
const PRELUDE: &str = r#"set -eo pipefail
cargo() {
  case "$1" in
    build) return 0 ;;
    run) shift; local bin="" krate=""
         while [ $# -gt 0 ] && [ "$1" != "--" ]; do
           case "$1" in -p) krate="$2"; shift ;; --bin) bin="$2"; shift ;; esac; shift
         done
         [ $# -gt 0 ] && shift
         "${bin:-$krate}" "$@" ;;
    *) echo "cargo $1: not run by the docs test (add it to NOT_RUN)" >&2; return 97 ;;
  esac
}
wait() {
  local rc=0 j
  for j in $(jobs -p); do builtin wait "$j" || rc=$?; done
  return $rc
}
"#;

/// How one quoted block or line went.
#[derive(Debug)]
enum Outcome {
    /// Ran to the end with exit 0, in this many seconds.
    Ran(f64),
    /// In [`NOT_RUN`], for this reason.
    NotRun(&'static str),
    /// Failed: why, and the end of its output.
    Failed(String),
}

/// Runs `script` (after the prelude) with bash in `dir`, in its own process group, for
/// at most `limit`; whatever it left running is stopped.
fn run_script(dir: &Path, script: &str, limit: Duration) -> Outcome {
    use std::os::unix::process::CommandExt;
    let path_var = format!(
        "{}:{}",
        dir.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let log = dir.join("out/.script.log");
    let file = std::fs::File::create(&log).expect("script log");
    let err = file.try_clone().expect("script log");
    let start = Instant::now();
    let mut child = match Command::new("bash")
        .arg("-c")
        .arg(format!("{PRELUDE}{script}\nwait\n"))
        .current_dir(dir)
        .env("PATH", path_var)
        .stdin(std::process::Stdio::null())
        .stdout(file)
        .stderr(err)
        .process_group(0)
        .spawn()
    {
        Ok(c) => c,
        Err(e) => return Outcome::Failed(format!("spawn bash: {e}")),
    };
    let status = loop {
        if let Ok(Some(s)) = child.try_wait() {
            break Some(s);
        }
        if start.elapsed() > limit {
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let kill = |sig: &str| {
        let _ = Command::new("kill")
            .args([sig, "--", &format!("-{}", child.id())])
            .status();
    };
    let tail = || {
        let t = std::fs::read_to_string(&log).unwrap_or_default();
        let lines: Vec<&str> = t.lines().collect();
        lines[lines.len().saturating_sub(15)..].join("\n")
    };
    match status {
        Some(s) if s.success() => {
            kill("-TERM");
            Outcome::Ran(start.elapsed().as_secs_f64())
        }
        Some(s) => {
            kill("-KILL");
            Outcome::Failed(format!("exit {:?}:\n{}", s.code(), tail()))
        }
        None => {
            kill("-KILL");
            let _ = child.wait();
            Outcome::Failed(format!("still running after {limit:?}:\n{}", tail()))
        }
    }
}

/// Catches a command in the README or `docs/` that no longer runs — a flag renamed, a
/// file moved, a subcommand that now fails on the documented input, a by-hand
/// multi-process recipe whose roles no longer meet — which the parse checks above cannot
/// see. Every `sh` block runs as a script in a folder laid out like a clone, in its
/// short form ([`short_form`]); the blocks of one page run in order in one folder (the
/// README's report commands read the main job's `out/run`). A synopsis block (optional
/// parts, placeholders) runs line by line ([`fill_synopsis`]); a single loop role
/// (`plant run`, `controller run`, `sensor-bridge run|monitor`) from a synopsis must
/// start and still run after 3 s — the by-hand blocks run the roles together. What is
/// not run is listed in [`NOT_RUN`] with its reason.
#[test]
fn every_quoted_command_runs_in_short_form() {
    let root = root();
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("doc-commands-{}", std::process::id()));
    let suffix = format!("d{}", std::process::id());
    let mut results: Vec<(String, String, Outcome)> = Vec::new();
    let mut used = vec![false; NOT_RUN.len()];
    for (page, text) in pages() {
        let rel = relative(&root, &page);
        let blocks = sh_blocks(&rel, &text);
        if blocks.is_empty() {
            continue;
        }
        let dir = base.join(rel.replace(['/', '.'], "_"));
        sandbox(&dir);
        let mut page_vars: Vec<String> = Vec::new();
        for b in blocks {
            let vars = page_vars.join("\n");
            let not_run = |line: &str, used: &mut Vec<bool>| {
                NOT_RUN.iter().enumerate().find_map(|(k, (p, start, why))| {
                    (*p == rel && line.starts_with(start)).then(|| {
                        used[k] = true;
                        *why
                    })
                })
            };
            let first = b.lines.first().map(|l| l.1.clone()).unwrap_or_default();
            if let Some(why) = not_run(&first, &mut used) {
                results.push((
                    format!("{}:{}", b.page, b.line),
                    first,
                    Outcome::NotRun(why),
                ));
                continue;
            }
            let synopsis = b
                .lines
                .iter()
                .any(|(_, l)| l.split_whitespace().any(is_synopsis_token));
            if !synopsis {
                let script: Vec<String> = b
                    .lines
                    .iter()
                    .map(|(_, l)| short_form(l, &suffix))
                    .collect();
                for l in &script {
                    page_vars.extend(assignments(l));
                }
                let script = format!("{vars}\n{}", script.join("\n"));
                let o = run_script(&dir, &script, Duration::from_secs(240));
                results.push((format!("{}:{}", b.page, b.line), script, o));
                continue;
            }
            for (no, l) in &b.lines {
                let origin = format!("{}:{no}", b.page);
                if let Some(why) = not_run(l, &mut used) {
                    results.push((origin, l.clone(), Outcome::NotRun(why)));
                    continue;
                }
                let instance = format!("doc-{no}");
                let cmd = short_form(&fill_synopsis(l, &instance), &suffix);
                let script = format!("{vars}\n{}", with_peers(&cmd));
                let o = run_script(&dir, &script, Duration::from_secs(120));
                results.push((origin, cmd, o));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&base);
    let mut failed = Vec::new();
    let (mut ran, mut skipped) = (0, 0);
    for (origin, cmd, o) in &results {
        match o {
            Outcome::Ran(s) => {
                ran += 1;
                eprintln!("ran   {origin} ({s:.1} s): {cmd}");
            }
            Outcome::NotRun(why) => {
                skipped += 1;
                eprintln!("not run {origin}: {why}");
            }
            Outcome::Failed(why) => failed.push(format!("{origin}: `{cmd}`: {why}")),
        }
    }
    eprintln!("{ran} ran, {skipped} not run, {} failed", failed.len());
    let stale: Vec<String> = NOT_RUN
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|((p, s, _), _)| format!("{p}: {s}"))
        .collect();
    assert!(
        stale.is_empty(),
        "NOT_RUN entries that match no quoted command: {stale:?}"
    );
    assert!(
        ran >= 30,
        "only {ran} quoted commands ran: the block reader lost them"
    );
    assert!(
        failed.is_empty(),
        "{} quoted commands fail:\n\n{}",
        failed.len(),
        failed.join("\n\n")
    );
}
