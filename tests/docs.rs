//! The README and `docs/` stay usable: the README stays a short front door, every
//! relative link and every `docs/…` path they name resolves to a file, `docs/README.md`
//! indexes every page, and every command they quote for `bench`, `plant`, `controller`
//! or `sensor-bridge` names a subcommand and flags that the binary's `--help` still has.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
        let rel = page
            .strip_prefix(&root)
            .unwrap_or(&page)
            .display()
            .to_string();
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
        let rel = page
            .strip_prefix(&root)
            .unwrap_or(&page)
            .display()
            .to_string();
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
