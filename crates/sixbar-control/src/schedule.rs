//! Gait schedules as data: a timetable of windows in which each bar extends (`+`), retracts
//! (`-`) or holds (`0`), as in Table 4 of the paper.
//!
//! A [`Schedule`] is validated on construction: a `-` on a bar that is not extended or a `+` on
//! one that already is are errors, as are an empty table, too many windows and bad lengths.
//! [`Schedule::parse`] reads the paper's own text form (rows `L1 + – 0 ...`, ASCII `-` or the
//! en dash `–`, tabs or spaces, the paper's `Time` header lines) and reports the line and
//! column of whatever it refuses. Fixed capacity ([`MAX_WINDOWS`]), no allocation.

use core::fmt;
use sixbar_hal::BAR_COUNT;

/// Most windows a schedule can hold.
pub const MAX_WINDOWS: usize = 64;

/// What one bar does during one window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Action {
    /// `0`: keep the length the bar has.
    #[default]
    Hold,
    /// `+`: extend from the retracted to the extended length over the window.
    Extend,
    /// `-`: retract from the extended to the retracted length over the window.
    Retract,
}

impl Action {
    /// The symbol of the paper's Table 4 (`+`, `-`, `0`).
    pub const fn symbol(self) -> char {
        match self {
            Self::Hold => '0',
            Self::Extend => '+',
            Self::Retract => '-',
        }
    }

    /// Reads one symbol: `+`, `0`, and for retract the ASCII hyphen-minus `-`, the en dash `–`
    /// (U+2013, what the paper prints) or the minus sign `−` (U+2212).
    pub const fn from_symbol(c: char) -> Option<Self> {
        match c {
            '+' => Some(Self::Extend),
            '-' | '\u{2013}' | '\u{2212}' => Some(Self::Retract),
            '0' => Some(Self::Hold),
            _ => None,
        }
    }
}

/// The actions of all bars `L1..L6` in one window.
pub type Window = [Action; BAR_COUNT];

/// Timing and lengths of a schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ScheduleParams {
    /// Length of every window (microseconds). Paper: 5 s.
    pub window_us: u64,
    /// Length of a retracted bar (metres). Paper: 0.18 m.
    pub retracted_length_m: f32,
    /// Length of an extended bar (metres). Paper: 0.26 m, a stroke of 0.08 m.
    ///
    /// Given as a length rather than as a stroke so that the extended command is exactly this
    /// `f32` (in `f32`, `0.18 + 0.08` rounds to one ulp above `0.26`).
    pub extended_length_m: f32,
}

impl Default for ScheduleParams {
    fn default() -> Self {
        Self {
            window_us: 5_000_000,
            retracted_length_m: 0.18,
            extended_length_m: 0.26,
        }
    }
}

impl ScheduleParams {
    /// Stroke of one `+` or `-` (metres), `extended - retracted`.
    pub fn stroke_m(&self) -> f32 {
        self.extended_length_m - self.retracted_length_m
    }

    /// Checks the window length and the two lengths.
    pub fn validate(&self) -> Result<(), ScheduleError> {
        if self.window_us == 0 {
            return Err(ScheduleError::ZeroWindow);
        }
        let (r, e) = (self.retracted_length_m, self.extended_length_m);
        if !(r.is_finite() && e.is_finite() && r > 0.0 && r < e) {
            return Err(ScheduleError::InvalidLengths {
                retracted_m: r,
                extended_m: e,
            });
        }
        Ok(())
    }
}

/// Why a schedule was refused. Bar and window indices are 0-based (`bar: 0` is `L1`); the
/// `Display` text names them 1-based as the paper does.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ScheduleError {
    /// The window length is zero.
    ZeroWindow,
    /// Lengths not finite, not positive, or retracted not shorter than extended.
    InvalidLengths {
        /// Retracted length given (m).
        retracted_m: f32,
        /// Extended length given (m).
        extended_m: f32,
    },
    /// The schedule has no window.
    Empty,
    /// More windows than [`MAX_WINDOWS`].
    TooManyWindows {
        /// Number of windows given.
        found: usize,
    },
    /// The total duration does not fit in `u64` microseconds.
    DurationOverflow,
    /// `-` on a bar that is retracted at the start of that window.
    RetractNotExtended {
        /// Bar index (0-based).
        bar: usize,
        /// Window index (0-based).
        window: usize,
    },
    /// `+` on a bar that is already extended at the start of that window.
    ExtendAlreadyExtended {
        /// Bar index (0-based).
        bar: usize,
        /// Window index (0-based).
        window: usize,
    },
    /// A repeating gait needs a schedule that ends with every bar retracted (as it starts).
    NotClosed {
        /// Bit `i` set when bar `L{i+1}` is still extended at the end.
        extended_at_end: u8,
    },
}

impl fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ZeroWindow => f.write_str("window length must be > 0"),
            Self::InvalidLengths {
                retracted_m,
                extended_m,
            } => write!(
                f,
                "bar lengths must be finite with 0 < retracted < extended, got {retracted_m} m and {extended_m} m"
            ),
            Self::Empty => f.write_str("the schedule has no window"),
            Self::TooManyWindows { found } => {
                write!(f, "{found} windows, at most {MAX_WINDOWS} are supported")
            }
            Self::DurationOverflow => f.write_str("total duration overflows"),
            Self::RetractNotExtended { bar, window } => write!(
                f,
                "'-' for L{} in window {}: the bar is not extended",
                bar + 1,
                window + 1
            ),
            Self::ExtendAlreadyExtended { bar, window } => write!(
                f,
                "'+' for L{} in window {}: the bar is already extended",
                bar + 1,
                window + 1
            ),
            Self::NotClosed { extended_at_end } => write!(
                f,
                "cannot repeat: bars still extended at the end (mask {extended_at_end:#08b})"
            ),
        }
    }
}

impl core::error::Error for ScheduleError {}

/// A validated timetable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    params: ScheduleParams,
    windows: [Window; MAX_WINDOWS],
    /// Bit `i` of entry `k`: bar `i` is extended at the start of window `k` (entry `len`: at the end).
    extended: [u8; MAX_WINDOWS + 1],
    len: usize,
}

/// Table 4 of the paper, verbatim (tab separated, en dashes), header lines included.
pub const PAPER_TABLE4_TEXT: &str = "\
Time\t0\u{2013}30 s\t\t\t\t\t\t30\u{2013}60 s\t\t\t\t\t
\t0\u{2013}5\t5\u{2013}10\t10\u{2013}15\t15\u{2013}20\t20\u{2013}25\t25\u{2013}30\t30\u{2013}35\t35\u{2013}40\t40\u{2013}45\t45\u{2013}50\t50\u{2013}55\t55\u{2013}60
L_1\t+\t\u{2013}\t0\t0\t0\t0\t0\t0\t+\t\u{2013}\t0\t0
L_2\t0\t0\t+\t\u{2013}\t0\t0\t0\t0\t0\t0\t0\t0
L_3\t0\t0\t0\t0\t+\t\u{2013}\t0\t0\t+\t\u{2013}\t0\t0
L_4\t0\t0\t0\t0\t0\t0\t+\t\u{2013}\t0\t0\t+\t\u{2013}
L_5\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t+\t\u{2013}
L_6\t+\t\u{2013}\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0
";

const H: Action = Action::Hold;
const E: Action = Action::Extend;
const R: Action = Action::Retract;

/// Table 4 by window (columns of the paper's table), `[L1, ..., L6]` each.
const TABLE4: [Window; 12] = [
    [E, H, H, H, H, E],
    [R, H, H, H, H, R],
    [H, E, H, H, H, H],
    [H, R, H, H, H, H],
    [H, H, E, H, H, H],
    [H, H, R, H, H, H],
    [H, H, H, E, H, H],
    [H, H, H, R, H, H],
    [E, H, E, H, H, H],
    [R, H, R, H, H, H],
    [H, H, H, E, E, H],
    [H, H, H, R, R, H],
];

impl Schedule {
    /// Builds and validates a schedule; every bar starts retracted.
    pub fn new(params: ScheduleParams, windows: &[Window]) -> Result<Self, ScheduleError> {
        params.validate()?;
        if windows.is_empty() {
            return Err(ScheduleError::Empty);
        }
        if windows.len() > MAX_WINDOWS {
            return Err(ScheduleError::TooManyWindows {
                found: windows.len(),
            });
        }
        params
            .window_us
            .checked_mul(windows.len() as u64)
            .ok_or(ScheduleError::DurationOverflow)?;
        let mut s = Self {
            params,
            windows: [[Action::Hold; BAR_COUNT]; MAX_WINDOWS],
            extended: [0; MAX_WINDOWS + 1],
            len: windows.len(),
        };
        let mut ext: u8 = 0;
        let slots = s.windows.iter_mut().zip(s.extended.iter_mut());
        for (k, (w, (slot, ext_at_start))) in windows.iter().zip(slots).enumerate() {
            *slot = *w;
            *ext_at_start = ext;
            for (bar, a) in w.iter().enumerate() {
                let bit = 1u8 << bar;
                match a {
                    Action::Hold => {}
                    Action::Extend if ext & bit != 0 => {
                        return Err(ScheduleError::ExtendAlreadyExtended { bar, window: k });
                    }
                    Action::Extend => ext |= bit,
                    Action::Retract if ext & bit == 0 => {
                        return Err(ScheduleError::RetractNotExtended { bar, window: k });
                    }
                    Action::Retract => ext &= !bit,
                }
            }
        }
        // `len <= MAX_WINDOWS` was checked above; `get_mut` keeps the panic path out of the image.
        if let Some(end) = s.extended.get_mut(s.len) {
            *end = ext;
        }
        Ok(s)
    }

    /// The paper's Table 4 (12 windows of 5 s, 0.18 <-> 0.26 m).
    pub fn paper_table4() -> Self {
        match Self::new(ScheduleParams::default(), &TABLE4) {
            Ok(s) => s,
            // Unreachable (checked by a test); a valid fallback instead of a panic path.
            Err(_) => Self {
                params: ScheduleParams::default(),
                windows: [[Action::Hold; BAR_COUNT]; MAX_WINDOWS],
                extended: [0; MAX_WINDOWS + 1],
                len: 1,
            },
        }
    }

    /// Parses a table in the paper's `+ - 0` text form (also described in `docs/control.md`):
    ///
    /// * one row per bar, `L1`..`L6` (also `L_1`, `l1`, `L1:`), each exactly once, any order;
    /// * then one symbol per window, `+`, `-`/`–`/`−` or `0`, separated by any whitespace or not
    ///   at all (`L1 +-00` is the same as `L1 + - 0 0`);
    /// * `#` starts a comment; blank lines and header lines (starting with `Time`, or with a time
    ///   range such as `0–5`) are skipped; a leading byte-order mark (editors on Windows write
    ///   one) is ignored.
    pub fn parse(text: &str, params: ScheduleParams) -> Result<Self, ParseError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        /// One bar's row: its line (0 = not seen yet), its symbols.
        #[derive(Clone, Copy)]
        struct Row {
            line: usize,
            len: usize,
            actions: [Action; MAX_WINDOWS],
        }
        let mut rows = [Row {
            line: 0,
            len: 0,
            actions: [Action::Hold; MAX_WINDOWS],
        }; BAR_COUNT];
        let mut expected: Option<usize> = None;

        for (idx, raw) in text.lines().enumerate() {
            let line_no = idx + 1;
            let line = raw.split('#').next().unwrap_or("");
            let Some((col, first)) = first_token(line) else {
                continue;
            };
            if is_header(first) {
                continue;
            }
            let (bar, row) = match label(first) {
                Label::Bar(n) => {
                    let bar = (n as usize).wrapping_sub(1);
                    match rows.get_mut(bar) {
                        Some(row) => (bar, row),
                        None => {
                            let kind = ParseErrorKind::UnknownBar { number: n };
                            return Err(ParseError::at(line_no, col, kind));
                        }
                    }
                }
                Label::NotALabel => {
                    return Err(ParseError::at(line_no, col, ParseErrorKind::BadLabel));
                }
            };
            if row.line != 0 {
                let kind = ParseErrorKind::DuplicateBar {
                    bar,
                    first_line: row.line,
                };
                return Err(ParseError::at(line_no, col, kind));
            }
            row.line = line_no;
            for (c_col, c) in symbols(line) {
                let Some(a) = Action::from_symbol(c) else {
                    return Err(ParseError::at(
                        line_no,
                        c_col,
                        ParseErrorKind::UnknownSymbol(c),
                    ));
                };
                let Some(slot) = row.actions.get_mut(row.len) else {
                    return Err(ParseError::at(
                        line_no,
                        c_col,
                        ParseErrorKind::TooManyWindows,
                    ));
                };
                *slot = a;
                row.len += 1;
            }
            let found = row.len;
            match expected {
                None => expected = Some(found),
                Some(e) if e != found => {
                    let kind = ParseErrorKind::RowLength {
                        bar,
                        expected: e,
                        found,
                    };
                    return Err(ParseError::at(line_no, 0, kind));
                }
                Some(_) => {}
            }
        }
        if let Some(bar) = rows.iter().position(|r| r.line == 0) {
            return Err(ParseError::at(0, 0, ParseErrorKind::MissingBar { bar }));
        }
        let len = expected.unwrap_or(0);
        let mut windows = [[Action::Hold; BAR_COUNT]; MAX_WINDOWS];
        for (k, w) in windows.iter_mut().enumerate() {
            for (a, row) in w.iter_mut().zip(&rows) {
                *a = row.actions.get(k).copied().unwrap_or(Action::Hold);
            }
        }
        Self::new(params, windows.get(..len).unwrap_or(&[])).map_err(|e| {
            let (line, column) = match e {
                ScheduleError::RetractNotExtended { bar, window }
                | ScheduleError::ExtendAlreadyExtended { bar, window } => rows
                    .get(bar)
                    .map_or((0, 0), |r| locate(text, r.line, window)),
                _ => (0, 0),
            };
            ParseError::at(line, column, ParseErrorKind::Invalid(e))
        })
    }

    /// Timing and lengths.
    pub fn params(&self) -> &ScheduleParams {
        &self.params
    }

    /// The windows, in order.
    pub fn windows(&self) -> &[Window] {
        self.windows.get(..self.len).unwrap_or(&[])
    }

    /// Number of windows (at least 1).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a schedule has at least one window.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Duration of one pass through the schedule (microseconds).
    pub fn duration_us(&self) -> u64 {
        self.params.window_us.saturating_mul(self.len as u64)
    }

    /// Bars extended at the start of window `k` (bit `i` = `L{i+1}`); `k = len()` gives the
    /// state at the end, larger `k` too.
    pub fn extended_before(&self, k: usize) -> u8 {
        self.extended.get(k.min(self.len)).copied().unwrap_or(0)
    }

    /// Whether every bar ends retracted, so that the schedule can be repeated.
    pub fn is_closed(&self) -> bool {
        self.extended_before(self.len) == 0
    }

    /// Number of `+`/`-` marks (paper, eq. 31: 18 for Table 4).
    pub fn event_count(&self) -> usize {
        self.windows()
            .iter()
            .flatten()
            .filter(|a| **a != Action::Hold)
            .count()
    }

    /// Length of bar `bar` while it holds at the start of window `k` (metres); a bar index
    /// outside `0..BAR_COUNT` reads as retracted (no shift overflow).
    pub fn resting_length_m(&self, k: usize, bar: usize) -> f32 {
        if bar < BAR_COUNT && self.extended_before(k) & (1 << bar) != 0 {
            self.params.extended_length_m
        } else {
            self.params.retracted_length_m
        }
    }
}

impl fmt::Display for Schedule {
    /// Writes the table in the text form that [`Schedule::parse`] reads (ASCII symbols).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for bar in 0..BAR_COUNT {
            write!(f, "L{}", bar + 1)?;
            for w in self.windows() {
                write!(f, " {}", w[bar].symbol())?;
            }
            f.write_str("\n")?;
        }
        Ok(())
    }
}

/// What is wrong at a place in a schedule text.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParseErrorKind {
    /// A character that is not `+`, `-`, `–`, `−` or `0`.
    UnknownSymbol(char),
    /// The row does not start with a bar label such as `L1` (nor is it a header).
    BadLabel,
    /// A label for a bar the robot does not have (`L0`, `L7`...).
    UnknownBar {
        /// The number after `L`.
        number: u32,
    },
    /// A bar has two rows.
    DuplicateBar {
        /// Bar index (0-based).
        bar: usize,
        /// Line of its first row.
        first_line: usize,
    },
    /// A bar has no row.
    MissingBar {
        /// Bar index (0-based).
        bar: usize,
    },
    /// Rows of different lengths.
    RowLength {
        /// Bar index (0-based).
        bar: usize,
        /// Windows in the first row.
        expected: usize,
        /// Windows in this row.
        found: usize,
    },
    /// More than [`MAX_WINDOWS`] symbols in a row.
    TooManyWindows,
    /// The table parsed but is not a valid schedule.
    Invalid(ScheduleError),
}

/// A schedule text was refused: where (1-based line and character column; 0 when the error is
/// not tied to a line or column) and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParseError {
    /// 1-based line, 0 for the text as a whole.
    pub line: usize,
    /// 1-based column in characters, 0 for the line as a whole.
    pub column: usize,
    /// What is wrong.
    pub kind: ParseErrorKind,
}

impl ParseError {
    const fn at(line: usize, column: usize, kind: ParseErrorKind) -> Self {
        Self { line, column, kind }
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (0, _) => {}
            (l, 0) => write!(f, "line {l}: ")?,
            (l, c) => write!(f, "line {l}, column {c}: ")?,
        }
        match self.kind {
            ParseErrorKind::UnknownSymbol(c) => {
                write!(f, "unknown symbol {c:?} (expected '+', '-' or '0')")
            }
            ParseErrorKind::BadLabel => f.write_str("expected a bar label such as L1"),
            ParseErrorKind::UnknownBar { number } => {
                write!(f, "no bar L{number} (the robot has L1..L{BAR_COUNT})")
            }
            ParseErrorKind::DuplicateBar { bar, first_line } => {
                write!(
                    f,
                    "second row for L{} (first on line {first_line})",
                    bar + 1
                )
            }
            ParseErrorKind::MissingBar { bar } => write!(f, "no row for L{}", bar + 1),
            ParseErrorKind::RowLength {
                bar,
                expected,
                found,
            } => write!(
                f,
                "L{} has {found} windows, the first row has {expected}",
                bar + 1
            ),
            ParseErrorKind::TooManyWindows => write!(f, "more than {MAX_WINDOWS} windows"),
            ParseErrorKind::Invalid(e) => fmt::Display::fmt(&e, f),
        }
    }
}

impl core::error::Error for ParseError {}

/// The first whitespace-separated token of a line, with its 1-based character column.
fn first_token(line: &str) -> Option<(usize, &str)> {
    let trimmed = line.trim_start();
    let skipped = line.len() - trimmed.len();
    let col = line.get(..skipped).map_or(0, |s| s.chars().count()) + 1;
    let tok = trimmed
        .split(char::is_whitespace)
        .next()
        .filter(|t| !t.is_empty())?;
    Some((col, tok))
}

/// The symbol characters after the label, with their 1-based character column.
fn symbols(line: &str) -> impl Iterator<Item = (usize, char)> + '_ {
    let mut seen_label = false;
    let mut in_label = false;
    line.chars().enumerate().filter_map(move |(i, c)| {
        if c.is_whitespace() {
            in_label = false;
            return None;
        }
        if !seen_label {
            seen_label = true;
            in_label = true;
        }
        if in_label { None } else { Some((i + 1, c)) }
    })
}

/// Line and column of the `window`-th symbol on line `line`.
fn locate(text: &str, line: usize, window: usize) -> (usize, usize) {
    let col = text
        .lines()
        .nth(line.wrapping_sub(1))
        .and_then(|l| symbols(l.split('#').next().unwrap_or("")).nth(window))
        .map_or(0, |(c, _)| c);
    (line, col)
}

enum Label {
    Bar(u32),
    NotALabel,
}

/// `L1`, `L_1`, `l1`, `L1:`.
fn label(tok: &str) -> Label {
    let tok = tok.strip_suffix(':').unwrap_or(tok);
    let Some(rest) = tok.strip_prefix('L').or_else(|| tok.strip_prefix('l')) else {
        return Label::NotALabel;
    };
    let digits = rest.strip_prefix('_').unwrap_or(rest);
    if digits.is_empty() || digits.len() > 9 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Label::NotALabel;
    }
    digits.parse().map_or(Label::NotALabel, Label::Bar)
}

/// Header tokens: `Time`, or a time range such as `0–5`, `30-60`.
fn is_header(tok: &str) -> bool {
    if tok.eq_ignore_ascii_case("time") {
        return true;
    }
    let mut parts = tok.split(['-', '\u{2013}']);
    let (Some(a), Some(b), None) = (parts.next(), parts.next(), parts.next()) else {
        return false;
    };
    let num = |s: &str| !s.is_empty() && s.bytes().all(|c| c.is_ascii_digit() || c == b'.');
    num(a) && num(b.trim_end_matches('s'))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn paper_table4_parses_verbatim() {
        let parsed = Schedule::parse(PAPER_TABLE4_TEXT, ScheduleParams::default()).unwrap();
        assert_eq!(parsed, Schedule::paper_table4());
        assert_eq!(parsed.len(), 12);
        assert_eq!(parsed.duration_us(), 60_000_000);
        assert_eq!(parsed.event_count(), 18, "eq. (31): 18 +/- marks");
        assert!(parsed.is_closed());
        // L1 extends in window 1 and 9, L4 in 7 and 11 (Table 4)
        let w = parsed.windows();
        assert_eq!((w[0][0], w[1][0], w[8][0], w[9][0]), (E, R, E, R));
        assert_eq!((w[6][3], w[7][3], w[10][3], w[11][3]), (E, R, E, R));
        assert_eq!(
            parsed.extended_before(1),
            0b10_0001,
            "L1 and L6 extended after window 1"
        );
        // the same text saved with a byte-order mark
        let mut bom = std::string::String::from("\u{feff}");
        bom.push_str(PAPER_TABLE4_TEXT);
        assert_eq!(Schedule::parse(&bom, ScheduleParams::default()), Ok(parsed));
    }

    /// The embedded text is the paper's, when the paper is at hand (`../shared` of the repo).
    #[test]
    fn embedded_table4_is_the_papers_text() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/paper/six-bar-tensegrity-bar-length-modulation.txt"
        );
        let Ok(paper) = std::fs::read_to_string(path) else {
            std::eprintln!("paper not found at {path}; comparison skipped");
            return;
        };
        let start = paper
            .find("Time\t0\u{2013}30 s")
            .expect("Table 4 header in the paper");
        let table: std::vec::Vec<&str> = paper[start..].lines().take(8).collect();
        let ours: std::vec::Vec<&str> = PAPER_TABLE4_TEXT.lines().collect();
        assert_eq!(table, ours);
    }

    #[test]
    fn ascii_spaces_compact_comments_and_any_row_order() {
        let text = "# my table\n\nL6 + - 0\nL1  +  -  0   # L1 too\nL_2\t0\t0\t+\nl3: 000\nL4 0 0 0\nL5 0 - 0\n";
        let e = Schedule::parse(text, ScheduleParams::default()).unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::Invalid(ScheduleError::RetractNotExtended { bar: 4, window: 1 })
        );
        assert_eq!((e.line, e.column), (8, 6), "points at the '-' of L5");
        let text = text.replace("L5 0 - 0", "L5 0+0");
        let s = Schedule::parse(&text, ScheduleParams::default()).unwrap();
        assert_eq!(
            s.windows(),
            &[[E, H, H, H, H, E], [R, H, H, H, E, R], [H, E, H, H, H, H]]
        );
        assert!(!s.is_closed());
        assert_eq!(s.extended_before(3), 0b01_0010);
        assert_eq!(s.resting_length_m(3, 1), 0.26);
        assert_eq!(s.resting_length_m(3, 0), 0.18);
        assert_eq!(
            s.resting_length_m(3, 8),
            0.18,
            "bad bar index: retracted, no panic"
        );
    }

    #[test]
    fn display_round_trips() {
        let s = Schedule::paper_table4();
        let mut buf = [0u8; 256];
        let mut w = Buf {
            buf: &mut buf,
            len: 0,
        };
        core::fmt::write(&mut w, format_args!("{s}")).unwrap();
        let len = w.len;
        let text = core::str::from_utf8(&buf[..len]).unwrap();
        assert!(text.starts_with("L1 + - 0 0 0 0 0 0 + - 0 0\n"));
        assert_eq!(Schedule::parse(text, *s.params()).unwrap(), s);
    }

    struct Buf<'a> {
        buf: &'a mut [u8],
        len: usize,
    }
    impl core::fmt::Write for Buf<'_> {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            let end = self.len + s.len();
            self.buf
                .get_mut(self.len..end)
                .ok_or(core::fmt::Error)?
                .copy_from_slice(s.as_bytes());
            self.len = end;
            Ok(())
        }
    }

    fn six_rows(l1: &str) -> std::string::String {
        std::format!("{l1}\nL2 0 0\nL3 0 0\nL4 0 0\nL5 0 0\nL6 0 0\n")
    }

    #[test]
    fn errors_name_line_and_column() {
        let p = ScheduleParams::default();
        let e = Schedule::parse(&six_rows("L1 + x"), p).unwrap_err();
        assert_eq!(e, ParseError::at(1, 6, ParseErrorKind::UnknownSymbol('x')));
        assert_eq!(
            std::format!("{e}"),
            "line 1, column 6: unknown symbol 'x' (expected '+', '-' or '0')"
        );

        let e = Schedule::parse(&six_rows("L1 + +"), p).unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::Invalid(ScheduleError::ExtendAlreadyExtended { bar: 0, window: 1 })
        );
        assert_eq!((e.line, e.column), (1, 6));
        assert_eq!(
            std::format!("{e}"),
            "line 1, column 6: '+' for L1 in window 2: the bar is already extended"
        );

        let e = Schedule::parse(&six_rows("L1 - 0"), p).unwrap_err();
        assert_eq!(
            e.kind,
            ParseErrorKind::Invalid(ScheduleError::RetractNotExtended { bar: 0, window: 0 })
        );
        assert_eq!((e.line, e.column), (1, 4));

        let e = Schedule::parse(&six_rows("L1 + - 0"), p).unwrap_err();
        assert_eq!(
            e,
            ParseError::at(
                2,
                0,
                ParseErrorKind::RowLength {
                    bar: 1,
                    expected: 3,
                    found: 2
                }
            )
        );

        let e = Schedule::parse(&six_rows("X1 + -"), p).unwrap_err();
        assert_eq!(e, ParseError::at(1, 1, ParseErrorKind::BadLabel));

        let e = Schedule::parse(&(six_rows("L1 0 0") + "  L7 0 0\n"), p).unwrap_err();
        assert_eq!(
            e,
            ParseError::at(7, 3, ParseErrorKind::UnknownBar { number: 7 })
        );

        let e = Schedule::parse(&(six_rows("L1 0 0") + "L2 0 0\n"), p).unwrap_err();
        assert_eq!(
            e,
            ParseError::at(
                7,
                1,
                ParseErrorKind::DuplicateBar {
                    bar: 1,
                    first_line: 2
                }
            )
        );

        let e = Schedule::parse("L1 0\nL2 0\nL3 0\nL4 0\nL6 0\n", p).unwrap_err();
        assert_eq!(
            e,
            ParseError::at(0, 0, ParseErrorKind::MissingBar { bar: 4 })
        );
        assert_eq!(std::format!("{e}"), "no row for L5");

        let e = Schedule::parse("", p).unwrap_err();
        assert_eq!(e.kind, ParseErrorKind::MissingBar { bar: 0 });

        let e = Schedule::parse("L1\nL2\nL3\nL4\nL5\nL6\n", p).unwrap_err();
        assert_eq!(e.kind, ParseErrorKind::Invalid(ScheduleError::Empty));

        let long = "0".repeat(MAX_WINDOWS + 1);
        let e = Schedule::parse(&six_rows(&std::format!("L1 {long}")), p).unwrap_err();
        assert_eq!(
            e,
            ParseError::at(1, 4 + MAX_WINDOWS, ParseErrorKind::TooManyWindows)
        );
    }

    #[test]
    fn params_are_validated() {
        let w = [[H; BAR_COUNT]];
        let bad = |params| Schedule::new(params, &w).unwrap_err();
        let d = ScheduleParams::default();
        assert_eq!(
            bad(ScheduleParams { window_us: 0, ..d }),
            ScheduleError::ZeroWindow
        );
        for (r, e) in [
            (0.26, 0.18),
            (0.2, 0.2),
            (0.0, 0.1),
            (f32::NAN, 0.2),
            (0.18, f32::INFINITY),
        ] {
            let p = ScheduleParams {
                retracted_length_m: r,
                extended_length_m: e,
                ..d
            };
            assert!(
                matches!(bad(p), ScheduleError::InvalidLengths { .. }),
                "{r} {e}"
            );
        }
        assert_eq!(
            Schedule::new(
                ScheduleParams {
                    window_us: u64::MAX / 2,
                    ..d
                },
                &[w[0]; 3]
            )
            .unwrap_err(),
            ScheduleError::DurationOverflow
        );
        assert_eq!(Schedule::new(d, &[]).unwrap_err(), ScheduleError::Empty);
        assert_eq!(
            Schedule::new(d, &[w[0]; MAX_WINDOWS + 1]).unwrap_err(),
            ScheduleError::TooManyWindows {
                found: MAX_WINDOWS + 1
            }
        );
        assert_eq!(
            Schedule::new(d, &[w[0]; MAX_WINDOWS]).unwrap().len(),
            MAX_WINDOWS
        );
        assert!((d.stroke_m() - 0.08).abs() < 1e-7);
    }

    #[test]
    fn header_detection() {
        assert!(is_header("Time"));
        assert!(is_header("0\u{2013}30"));
        assert!(is_header("5-10"));
        assert!(is_header("0.5-1.0s"));
        assert!(!is_header("+"));
        assert!(!is_header("0"));
        assert!(!is_header("-"));
        assert!(!is_header("L1"));
    }

    proptest! {
        /// Arbitrary text never panics the parser.
        #[test]
        fn parse_never_panics(text in "\\PC{0,200}") {
            let _ = Schedule::parse(&text, ScheduleParams::default());
        }

        /// Random well-formed tables: valid ones round-trip through Display, invalid ones point
        /// at a '+' or '-' symbol.
        #[test]
        fn random_tables(cells in proptest::collection::vec(0u8..3, BAR_COUNT * 4)) {
            let mut text = std::string::String::new();
            for bar in 0..BAR_COUNT {
                text += &std::format!("L{}", bar + 1);
                for k in 0..4 {
                    text.push(' ');
                    text.push(['0', '+', '\u{2013}'][cells[bar * 4 + k] as usize]);
                }
                text.push('\n');
            }
            match Schedule::parse(&text, ScheduleParams::default()) {
                Ok(s) => {
                    let shown = std::format!("{s}");
                    prop_assert_eq!(Schedule::parse(&shown, *s.params()).unwrap(), s);
                }
                Err(e) => {
                    let sym = text.lines().nth(e.line - 1).unwrap().chars().nth(e.column - 1).unwrap();
                    prop_assert!(sym == '+' || sym == '\u{2013}', "{e}");
                }
            }
        }
    }
}
