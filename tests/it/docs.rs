//! The documentation against the code: docs/wire.md's level table, reason-bit table and struct
//! layouts against `forewarn::wire` (names, values, bit numbers, type names, sizes, offsets,
//! field types), and every relative link and image in README.md, docs/ and models/ resolving
//! to a file (and, with `#anchor`, to a heading of it); and docs/architecture.md's rule that no
//! subcommand in `src/cli/` imports another.
//!
//! The Markdown is read with pulldown-cmark, so a table or a link inside a code block is text,
//! as it is on GitHub.

use std::mem::{offset_of, size_of};
use std::path::{Path, PathBuf};

use forewarn::wire::{HazardFlags, Level, PoseFrame, Prediction, RobotState, reason, type_names};
use pulldown_cmark::{Event, Options, Parser, Tag, TagEnd};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

// ---------------------------------------------------------------------------------------------
// Markdown: headings with the tables under them, links, anchors

/// A table's rows, the header row first; a cell's text with code spans unquoted.
type Table = Vec<Vec<String>>;

/// A heading's text and the tables between it and the next heading.
struct Section {
    heading: String,
    tables: Vec<Table>,
}

fn parser(md: &str) -> Parser<'_> {
    Parser::new_ext(md, Options::ENABLE_TABLES)
}

/// The file's sections in order; the first is what comes before any heading (heading "").
fn sections(md: &str) -> Vec<Section> {
    let mut out = vec![Section { heading: String::new(), tables: vec![] }];
    let (mut heading, mut table, mut cell) = (None::<String>, None::<Table>, None::<String>);
    for event in parser(md) {
        match event {
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::End(TagEnd::Heading(_)) => out.push(Section { heading: heading.take().unwrap_or_default(), tables: vec![] }),
            Event::Start(Tag::Table(_)) => table = Some(vec![]),
            Event::End(TagEnd::Table) => {
                let done = table.take().unwrap_or_default();
                out.last_mut().expect("the section before any heading").tables.push(done);
            }
            Event::Start(Tag::TableHead | Tag::TableRow) => table.iter_mut().for_each(|t| t.push(vec![])),
            Event::Start(Tag::TableCell) => cell = Some(String::new()),
            Event::End(TagEnd::TableCell) => {
                if let (Some(t), Some(c)) = (table.as_mut(), cell.take()) {
                    t.last_mut().expect("a cell is in a row").push(c.trim().to_string());
                }
            }
            Event::Text(s) | Event::Code(s) => {
                if let Some(c) = cell.as_mut() {
                    c.push_str(&s);
                } else if let Some(h) = heading.as_mut() {
                    h.push_str(&s);
                }
            }
            _ => {}
        }
    }
    out
}

/// The one section whose heading starts with `start`, and its one table.
fn table_under<'a>(doc: &'a [Section], start: &str) -> (&'a str, &'a Table) {
    let found: Vec<&Section> = doc.iter().filter(|s| s.heading.starts_with(start)).collect();
    assert_eq!(found.len(), 1, "docs/wire.md: one heading starting with {start:?}");
    let s = found[0];
    assert_eq!(s.tables.len(), 1, "docs/wire.md: one table under {:?}", s.heading);
    (&s.heading, &s.tables[0])
}

/// The anchors GitHub gives a file's headings: lower case, punctuation dropped, each space a
/// hyphen, `-1`, `-2`, … on repeats.
fn anchors(md: &str) -> Vec<String> {
    let mut bases: Vec<String> = vec![];
    let mut out = vec![];
    for s in sections(md).into_iter().skip(1) {
        let base: String = s
            .heading
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let repeats = bases.iter().filter(|b| **b == base).count();
        out.push(if repeats == 0 { base.clone() } else { format!("{base}-{repeats}") });
        bases.push(base);
    }
    out
}

/// Every link and image target of a file, with its line number.
fn links(md: &str) -> Vec<(usize, String)> {
    parser(md)
        .into_offset_iter()
        .filter_map(|(event, at)| match event {
            Event::Start(Tag::Link { dest_url, .. } | Tag::Image { dest_url, .. }) => {
                Some((md[..at.start].matches('\n').count() + 1, dest_url.to_string()))
            }
            _ => None,
        })
        .collect()
}

/// What is wrong with each relative link of `file`, one line each.
fn broken_links(file: &Path) -> Vec<String> {
    let md = read(file);
    let mut bad = vec![];
    for (line, dest) in links(&md) {
        if dest.contains("://") || dest.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = dest.split_once('#').unwrap_or((&dest, ""));
        let target = if path.is_empty() { file.to_path_buf() } else { file.parent().expect("a folder").join(path) };
        let at = format!("{}:{line}: ({dest})", file.strip_prefix(repo()).unwrap_or(file).display());
        if !target.exists() {
            bad.push(format!("{at}: no file {}", target.strip_prefix(repo()).unwrap_or(&target).display()));
        } else if !anchor.is_empty()
            && target.extension().is_some_and(|e| e == "md")
            && !anchors(&read(&target)).iter().any(|a| a == anchor)
        {
            bad.push(format!("{at}: no heading with the anchor #{anchor}"));
        }
    }
    bad
}

/// The Markdown files under `dir`, at any depth.
fn markdown_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("a folder entry").path();
        if path.is_dir() {
            markdown_under(&path, out);
        } else if path.extension().is_some_and(|e| e == "md") {
            out.push(path);
        }
    }
}

#[test]
fn every_relative_link_in_readme_docs_and_models_resolves() {
    let mut files = vec![repo().join("README.md")];
    markdown_under(&repo().join("docs"), &mut files);
    markdown_under(&repo().join("models"), &mut files);
    files.sort();
    assert!(files.len() > 3, "found the docs: {files:?}");
    let bad: Vec<String> = files.iter().flat_map(|f| broken_links(f)).collect();
    assert!(bad.is_empty(), "broken links:\n{}", bad.join("\n"));
}

#[test]
fn the_readme_stays_short() {
    // the README is the project's face and the facade's crate doc: what it is, the commands,
    // the data path, where to change what; measurements live in docs/status.md
    let lines = read(&repo().join("README.md")).lines().count();
    assert!(lines <= 150, "README.md has {lines} lines, at most 150: move detail into docs/");
}

#[test]
fn the_link_checker_finds_what_is_broken() {
    let dir = std::env::temp_dir().join(format!("forewarn-docs-links-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("sub")).expect("a temporary folder");
    std::fs::write(dir.join("sub/b.md"), "# Sub page\n## Sub page\n## `Code` — and (punctuation)\n").expect("write");
    let a = "# A\n[ok](sub/b.md) [ok](sub/b.md#sub-page-1) [ok](#a) [ok](sub/b.md#code--and-punctuation)\n\
             [web](https://example.com/x.md) ![gone](sub/gone.png)\n[gone](b.md) [anchor](sub/b.md#nope)\n\
             ```text\n[in a code block](nowhere.md)\n```\n";
    std::fs::write(dir.join("a.md"), a).expect("write");
    let bad = broken_links(&dir.join("a.md"));
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(bad.len(), 3, "{bad:#?}");
    assert!(bad[0].contains(":3: (sub/gone.png): no file"), "{bad:#?}");
    assert!(bad[1].contains(":4: (b.md): no file"), "{bad:#?}");
    assert!(bad[2].contains(":4: (sub/b.md#nope): no heading with the anchor #nope"), "{bad:#?}");
}

// ---------------------------------------------------------------------------------------------
// docs/wire.md against forewarn::wire

fn wire_md() -> Vec<Section> {
    sections(&read(&repo().join("docs/wire.md")))
}

#[test]
fn wire_md_level_table_is_the_code() {
    let doc = wire_md();
    let (_, table) = table_under(&doc, "Levels");
    assert_eq!(table[0][..2], ["value", "level"], "docs/wire.md, levels: the header");
    let mut listed = vec![];
    for row in &table[1..] {
        let name = &row[1];
        if let Ok(v) = row[0].parse::<u32>() {
            assert_eq!(Level::from_u32(v).name(), name, "docs/wire.md, level {v}");
            assert_eq!(Level::from_u32(v) as u32, v, "docs/wire.md, level {v} reads back as itself");
            listed.push(v);
        } else {
            // the fail-safe row: every value without a row of its own reads as STOP
            assert_eq!(row[0], "any other", "docs/wire.md, levels: a value or `any other`");
            assert_eq!(name, Level::Stop.name());
            for v in (0..64).chain([u32::MAX]).filter(|v| !listed.contains(v)) {
                assert_eq!(Level::from_u32(v), Level::Stop, "level {v}");
            }
        }
    }
    assert_eq!(listed, [Level::Clear as u32, Level::Slow as u32, Level::Stop as u32], "every level, in order");
    assert_eq!(table.last().expect("rows")[0], "any other", "the fail-safe row last");
}

#[test]
fn wire_md_reason_table_is_the_code() {
    // every constant of `forewarn::wire::reason`, in bit order (a new bit lengthens `NAMES`,
    // and then this list and the table must grow with it)
    let bits = [
        reason::PREDICTED_CONTACT,
        reason::SEPARATION_BELOW_PROTECTIVE,
        reason::POSE_STALE,
        reason::POSE_INVALID,
        reason::ROBOT_STATE_STALE,
        reason::ROBOT_STATE_INVALID,
        reason::PHASE_MATCH_POOR,
        reason::INTERNAL_OVERRUN,
        reason::SEQUENCE_ANOMALY,
        reason::TIMING_ANOMALY,
        reason::IMPLAUSIBLE_MOTION,
        reason::CONSERVATIVE_FORECAST,
        reason::WARMING_UP,
        reason::MARGIN_SMALL,
        reason::GEOMETRY_FAILURE,
        reason::PERSON_CAPACITY,
        reason::HEARTBEAT,
        reason::HYSTERESIS_HOLD,
        reason::PREDICTED_SEPARATION,
        reason::ANTICIPATED,
        reason::RESUMED_COLD,
    ];
    assert_eq!(bits.len(), reason::NAMES.len(), "a constant per name");
    for (i, b) in bits.iter().enumerate() {
        assert_eq!(*b, 1 << i, "reason bit {i} ({})", reason::NAMES[i]);
    }
    let doc = wire_md();
    let (_, table) = table_under(&doc, "Reason bits");
    assert_eq!(table[0][..2], ["bit", "name"], "docs/wire.md, reason bits: the header");
    let rows = &table[1..];
    let listed: Vec<(String, String)> = rows.iter().map(|r| (r[0].clone(), r[1].clone())).collect();
    let code: Vec<(String, String)> = reason::NAMES.iter().enumerate().map(|(i, n)| (i.to_string(), n.to_string())).collect();
    assert_eq!(listed, code, "docs/wire.md's reason bits against forewarn::wire::reason::NAMES");
    assert!(rows.iter().all(|r| r.len() > 2 && !r[2].is_empty()), "every bit says what it means");
}

/// A field as the code has it: name, offset, and its type written as the docs write it
/// (`u64`, `f32[10][3]`).
#[derive(Debug, PartialEq)]
struct Field {
    name: String,
    offset: usize,
    ty: String,
}

/// A wire field's type as docs/wire.md writes it: the scalar, then each array length, outer
/// first (`[[f32; 3]; 10]` is `f32[10][3]`).
trait DocType {
    fn scalar() -> &'static str;
    fn lengths(_out: &mut Vec<usize>) {}
}
impl DocType for u32 {
    fn scalar() -> &'static str {
        "u32"
    }
}
impl DocType for u64 {
    fn scalar() -> &'static str {
        "u64"
    }
}
impl DocType for f32 {
    fn scalar() -> &'static str {
        "f32"
    }
}
impl<T: DocType, const N: usize> DocType for [T; N] {
    fn scalar() -> &'static str {
        T::scalar()
    }
    fn lengths(out: &mut Vec<usize>) {
        out.push(N);
        T::lengths(out);
    }
}
fn doc_type<T: DocType>(_: &T) -> (String, usize) {
    let mut lengths = vec![];
    T::lengths(&mut lengths);
    let dims: String = lengths.iter().map(|n| format!("[{n}]")).collect();
    (format!("{}{dims}", T::scalar()), size_of::<T>())
}

/// The fields of a wire struct in declaration order, with the sum of their sizes.
macro_rules! fields {
    ($t:ty: $($f:ident),+ $(,)?) => {{
        let v = <$t>::default();
        let mut total = 0;
        let list = vec![$({
            let (ty, size) = doc_type(&v.$f);
            total += size;
            Field { name: stringify!($f).to_string(), offset: offset_of!($t, $f), ty }
        }),+];
        (list, total)
    }};
}

/// docs/wire.md's section for a struct: the heading says its type name and size, the table
/// its fields (offset, name, type) in order.
fn check_layout(doc: &[Section], name: &str, type_name: &str, size: usize, (code, total): (Vec<Field>, usize)) {
    // the list above names every field: the struct has no implicit padding, so the fields'
    // sizes add up to the struct's
    assert_eq!(total, size, "{name}: the test lists every field");
    let (heading, table) = table_under(doc, name);
    assert_eq!(heading, format!("{name} — type name {type_name}, {size} bytes"), "docs/wire.md's heading of {name}");
    assert_eq!(table[0][..3], ["offset", "field", "type"], "docs/wire.md, {name}: the header");
    let listed: Vec<Field> = table[1..]
        .iter()
        .map(|r| Field {
            name: r[1].clone(),
            offset: r[0].parse().unwrap_or_else(|_| panic!("docs/wire.md, {name}: offset {:?}", r[0])),
            ty: r[2].clone(),
        })
        .collect();
    assert_eq!(listed, code, "docs/wire.md's {name} against forewarn::wire::{name}");
}

#[test]
fn wire_md_layouts_are_the_code() {
    let doc = wire_md();
    check_layout(
        &doc,
        "PoseFrame",
        type_names::POSE_FRAME,
        size_of::<PoseFrame>(),
        fields!(PoseFrame: seq, stamp_ns, person, valid, joints),
    );
    check_layout(
        &doc,
        "RobotState",
        type_names::ROBOT_STATE,
        size_of::<RobotState>(),
        fields!(RobotState: seq, stamp_ns, plan_start_ns, plan_dt_ns, n_joints, n_plan, robot, status, q, qd, plan),
    );
    check_layout(
        &doc,
        "HazardFlags",
        type_names::HAZARD_FLAGS,
        size_of::<HazardFlags>(),
        fields!(HazardFlags: seq, pose_seq, pose_stamp_ns, publish_ns, compute_ns, robot_seq, person, level,
            reasons, joints, limbs, links, phase_index, model_index, min_separation_m, protective_distance_m,
            time_to_contact_s, speed_scale, match_cost, phase, _reserved),
    );
    check_layout(
        &doc,
        "Prediction",
        type_names::PREDICTION,
        size_of::<Prediction>(),
        fields!(Prediction: seq, pose_seq, pose_stamp_ns, step_dt_ns, person, n_steps, level, _pad, current,
            current_radius, positions, radii),
    );
}

// ---------------------------------------------------------------------------------------------
// docs/architecture.md: no subcommand imports another

/// The places where one subcommand file of `src/cli/` names another subcommand's module
/// (`super::X` or `cli::X`), given the subcommand names and each file's (name, text).
fn cross_imports(subcommands: &[String], files: &[(String, String)]) -> Vec<String> {
    let mut out = Vec::new();
    for (name, text) in files {
        for (i, line) in text.lines().enumerate() {
            for other in subcommands.iter().filter(|o| *o != name) {
                let hit = ["super::", "cli::"].iter().any(|p| {
                    line.match_indices(&format!("{p}{other}")).any(|(at, m)| {
                        let next = line[at + m.len()..].chars().next();
                        !next.is_some_and(|c| c.is_alphanumeric() || c == '_')
                    })
                });
                if hit {
                    out.push(format!("src/cli/{name}.rs:{}: names subcommand `{other}`: {}", i + 1, line.trim()));
                }
            }
        }
    }
    out
}

/// The subcommand modules `src/cli/mod.rs` declares: every `pub mod X;` but the shared ones.
fn subcommand_modules(mod_rs: &str) -> Vec<String> {
    const SHARED: [&str; 2] = ["recording_args", "no_tools"];
    mod_rs
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod ")?.strip_suffix(';').map(str::to_string))
        .filter(|m| !SHARED.contains(&m.as_str()))
        .collect()
}

#[test]
fn no_subcommand_imports_another() {
    let cli = repo().join("src/cli");
    let subcommands = subcommand_modules(&read(&cli.join("mod.rs")));
    assert!(subcommands.len() >= 15 && subcommands.iter().any(|s| s == "cell"), "{subcommands:?}");
    let files: Vec<(String, String)> = subcommands.iter().map(|m| (m.clone(), read(&cli.join(format!("{m}.rs"))))).collect();
    let bad = cross_imports(&subcommands, &files);
    assert!(bad.is_empty(), "share it through the libraries or a module of flags instead:\n{}", bad.join("\n"));
}

#[test]
fn the_cross_import_check_finds_one() {
    let subs: Vec<String> = ["cell", "eval", "eval_extra"].iter().map(|s| s.to_string()).collect();
    let files = vec![
        ("cell".to_string(), "use super::eval::load_cycles;\nuse super::eval_extra;\nuse super::evaluate;\n".to_string()),
        ("eval".to_string(), "use crate::cli::cell::Args;\nuse super::raw_config;\n".to_string()),
    ];
    let bad = cross_imports(&subs, &files);
    assert_eq!(bad.len(), 3, "{bad:#?}");
    assert!(bad[0].starts_with("src/cli/cell.rs:1: names subcommand `eval`"), "{bad:#?}");
    assert!(bad[1].starts_with("src/cli/cell.rs:2: names subcommand `eval_extra`"), "{bad:#?}");
    assert!(bad[2].starts_with("src/cli/eval.rs:1: names subcommand `cell`"), "{bad:#?}");
}
