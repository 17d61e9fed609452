//! Layout files: text grids, one character a cell, first line = top row (SPEC 2).
//!
//! This module only turns text into a grid and decides which game it is; each game checks
//! the pieces it needs (`games::*::from_layout`). Reading files is the binaries' job: the
//! library takes the text and the name to quote in errors.

use std::fmt;

use thiserror::Error;

/// The built-in layouts of the paper, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("v2", include_str!("../configs/layouts/v2.lay")),
    ("v3", include_str!("../configs/layouts/v3.lay")),
    ("v4", include_str!("../configs/layouts/v4.lay")),
    ("p1", include_str!("../configs/layouts/p1.lay")),
    ("p2", include_str!("../configs/layouts/p2.lay")),
    ("b1", include_str!("../configs/layouts/b1.lay")),
    ("b2", include_str!("../configs/layouts/b2.lay")),
    ("b3", include_str!("../configs/layouts/b3.lay")),
];

/// The text of a built-in layout.
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTIN
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// The largest layout file read, in bytes: far above any real layout (the largest built-in
/// is under 1 KiB, and a layout's side is at most 250 cells), so that a device or a huge
/// file named as a layout is refused instead of read into memory.
pub const MAX_LAYOUT_BYTES: u64 = 64 * 1024;

/// Where a layout named on the command line or in a sweep file comes from: the one lookup
/// rule. A built-in name wins over a file of the same name (write `./v2` for a file called
/// `v2`); anything else is a file path, which the binaries read ([`MAX_LAYOUT_BYTES`] at
/// most, regular files only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutSource<'a> {
    Builtin(&'static str),
    File(&'a str),
}

impl<'a> LayoutSource<'a> {
    pub fn of(name: &'a str) -> LayoutSource<'a> {
        match builtin(name) {
            Some(text) => LayoutSource::Builtin(text),
            None => LayoutSource::File(name),
        }
    }
}

/// Whether a name that is no built-in layout is meant as a file (it has a folder, ends in
/// `.lay`, or exists: `exists`): if not, it is an unknown layout name rather than a missing file.
pub fn looks_like_path(name: &str, exists: bool) -> bool {
    name.contains('/')
        || name.contains(std::path::MAIN_SEPARATOR)
        || name.ends_with(".lay")
        || exists
}

/// A built-in layout, parsed: the resolver of a sweep that reads no files (tests, bindings).
pub fn builtin_layout(name: &str) -> Result<Layout, String> {
    let text = builtin(name).ok_or_else(|| unknown_layout(name))?;
    Layout::parse(name, text).map_err(|e| e.to_string())
}

/// The message for a name that is neither a built-in layout nor a file.
pub fn unknown_layout(name: &str) -> String {
    let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
    format!(
        "unknown layout {name:?}: not a built-in layout ({}) and no such file",
        names.join(", ")
    )
}

/// Which game a layout is for, inferred from the characters it uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GameKind {
    Pacman,
    Pong,
    Breakout,
}

impl fmt::Display for GameKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            GameKind::Pacman => "pacman",
            GameKind::Pong => "pong",
            GameKind::Breakout => "breakout",
        })
    }
}

/// A malformed layout: where (file or layout name, 1-based line and column) and what.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("{source_name}:{line}:{column}: {message}")]
pub struct LayoutError {
    pub source_name: String,
    pub line: usize,
    pub column: usize,
    pub message: String,
}

/// A cell position: `col` from the left, `row` from the top, both 0-based as in the text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pos {
    pub col: u8,
    pub row: u8,
}

impl fmt::Display for Pos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{}", self.col, self.row)
    }
}

/// A rectangular grid of characters whose border is all wall.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The name used in errors and reports: a built-in name or the file path given.
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub game: GameKind,
    cells: Vec<u8>,
    /// The text as parsed: what identifies the layout in run specs, job ids and stores.
    source: String,
}

/// Largest side a layout may have: positions are stored in a byte.
const MAX_SIDE: usize = 250;

impl Layout {
    /// Parses layout text. `name` is what errors quote as the file.
    pub fn parse(name: &str, text: &str) -> Result<Layout, LayoutError> {
        let err = |line: usize, column: usize, message: String| LayoutError {
            source_name: name.to_string(),
            line,
            column,
            message,
        };
        let mut rows: Vec<&[u8]> = text
            .split('\n')
            .map(|l| l.strip_suffix('\r').unwrap_or(l).as_bytes())
            .collect();
        while rows
            .last()
            .is_some_and(|r| r.iter().all(|c| c.is_ascii_whitespace()))
        {
            rows.pop();
        }
        if rows.is_empty() {
            return Err(err(1, 1, "the layout is empty".into()));
        }
        if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| !r.is_ascii()) {
            let col = row.iter().position(|c| !c.is_ascii()).unwrap_or(0);
            return Err(err(
                i + 1,
                col + 1,
                "only ASCII characters are allowed".into(),
            ));
        }
        // Trailing blanks are not cells: a row ends at its last non-blank character.
        let rows: Vec<&[u8]> = rows.iter().map(|r| r.trim_ascii_end()).collect();
        // A blank row would be read as a row of no cells (a border of spaces as "0 x N").
        if let Some(i) = rows.iter().position(|r| r.is_empty()) {
            return Err(err(
                i + 1,
                1,
                format!(
                    "row {} is blank: every row is cells, the first and the last a border of wall '%' (blanks at a row's end are not cells)",
                    i + 1
                ),
            ));
        }
        let width = rows[0].len();
        let height = rows.len();
        if width < 3 || height < 3 {
            return Err(err(
                1,
                1,
                format!("a layout needs at least 3 x 3 cells, this one is {width} x {height}"),
            ));
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(err(
                1,
                1,
                format!(
                    "a layout may be at most {MAX_SIDE} cells on a side, this one is {width} x {height}"
                ),
            ));
        }
        for (i, row) in rows.iter().enumerate() {
            if row.len() != width {
                return Err(err(
                    i + 1,
                    row.len().min(width) + 1,
                    format!(
                        "row has {} cells but the first row has {width}: every cell must be defined",
                        row.len()
                    ),
                ));
            }
        }
        let mut cells = Vec::with_capacity(width * height);
        for row in &rows {
            // A TAB, like any character without a meaning, is an empty cell.
            cells.extend(row.iter().map(|&c| if c == b'\t' { b' ' } else { c }));
        }
        for (i, row) in rows.iter().enumerate() {
            for (j, &c) in row.iter().enumerate() {
                let border = i == 0 || j == 0 || i == height - 1 || j == width - 1;
                if border && c != b'%' {
                    return Err(err(
                        i + 1,
                        j + 1,
                        format!("the border must be wall '%', found {:?}", c as char),
                    ));
                }
            }
        }
        let game = infer_game(name, &rows)?;
        Ok(Layout {
            name: name.to_string(),
            width,
            height,
            game,
            cells,
            source: text.to_string(),
        })
    }

    /// The text the layout was parsed from, as written.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The same layout with its canonical text ([`Layout::text`]) as its source: how
    /// `indoor train` has always identified its layout, whatever the file's blanks.
    pub fn canonical(&self) -> Layout {
        Layout {
            source: self.text(),
            ..self.clone()
        }
    }

    /// The grid as text, one line a row (TABs as spaces): a canonical form of the layout.
    pub fn text(&self) -> String {
        let mut out = String::with_capacity((self.width + 1) * self.height);
        for row in self.cells.chunks(self.width) {
            out.extend(row.iter().map(|&c| c as char));
            out.push('\n');
        }
        out
    }

    /// The character at a cell.
    pub fn at(&self, p: Pos) -> u8 {
        self.cells[p.row as usize * self.width + p.col as usize]
    }

    pub fn is_wall(&self, p: Pos) -> bool {
        self.at(p) == b'%'
    }

    /// All cells in reading order (row by row, left to right).
    pub fn positions(&self) -> impl Iterator<Item = Pos> + '_ {
        (0..self.height).flat_map(move |r| {
            (0..self.width).map(move |c| Pos {
                col: c as u8,
                row: r as u8,
            })
        })
    }

    /// Cells holding character `c`, in reading order.
    pub fn find(&self, c: u8) -> Vec<Pos> {
        self.positions().filter(|&p| self.at(p) == c).collect()
    }

    /// An error at a cell of this layout.
    pub fn error_at(&self, p: Pos, message: impl Into<String>) -> LayoutError {
        LayoutError {
            source_name: self.name.clone(),
            line: p.row as usize + 1,
            column: p.col as usize + 1,
            message: message.into(),
        }
    }

    /// An error about the layout as a whole (quoted at line 1, column 1).
    pub fn error(&self, message: impl Into<String>) -> LayoutError {
        self.error_at(Pos { col: 0, row: 0 }, message)
    }
}

/// The game is told by its pieces: `P`/`G` PacMan, `|` Pong, `B`/`_` Breakout (`.` and `%`
/// are shared).
fn infer_game(name: &str, rows: &[&[u8]]) -> Result<GameKind, LayoutError> {
    let mut found: Vec<(GameKind, usize, usize, u8)> = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        for (j, &c) in row.iter().enumerate() {
            let kind = match c {
                b'P' | b'G' => GameKind::Pacman,
                b'|' => GameKind::Pong,
                b'B' | b'_' => GameKind::Breakout,
                _ => continue,
            };
            if let Some(&(other, li, co, oc)) = found.first()
                && other != kind
            {
                return Err(LayoutError {
                    source_name: name.to_string(),
                    line: i + 1,
                    column: j + 1,
                    message: format!(
                        "{:?} is a {kind} piece but {:?} at line {}, column {} is a {other} piece: a layout is for one game",
                        c as char,
                        oc as char,
                        li + 1,
                        co + 1
                    ),
                });
            }
            found.push((kind, i, j, c));
        }
    }
    match found.first() {
        Some(&(kind, ..)) => Ok(kind),
        None => Err(LayoutError {
            source_name: name.to_string(),
            line: 1,
            column: 1,
            message: "no game pieces: a layout needs 'P' (PacMan), '|' (Pong paddles) or '_._' (Breakout paddle)"
                .into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_with_their_game() {
        for (name, text) in BUILTIN {
            let l = Layout::parse(name, text).unwrap();
            let want = match &name[..1] {
                "v" => GameKind::Pacman,
                "p" => GameKind::Pong,
                _ => GameKind::Breakout,
            };
            assert_eq!(l.game, want, "{name}");
        }
    }

    #[test]
    fn ragged_rows_are_named() {
        let e = Layout::parse("x.lay", "%%%%%\n%P .%\n%%%%\n").unwrap_err();
        assert_eq!((e.line, e.column), (3, 5));
        assert!(
            e.to_string().starts_with("x.lay:3:5: row has 4 cells"),
            "{e}"
        );
    }

    #[test]
    fn open_border_is_an_error() {
        let e = Layout::parse("x.lay", "%%%%%\n P .%\n%%%%%\n").unwrap_err();
        assert_eq!((e.line, e.column), (2, 1));
    }

    #[test]
    fn mixed_games_are_an_error() {
        let e = Layout::parse("x.lay", "%%%%%\n%P|.%\n%%%%%\n").unwrap_err();
        assert_eq!((e.line, e.column), (2, 3));
        assert!(e.message.contains("one game"));
    }
}
