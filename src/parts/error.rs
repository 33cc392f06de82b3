//! Errors for part files: every one names the file, the line and column
//! where there is one, and what is wrong.

use std::fmt;

/// Where in which file a problem is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SourceLocation {
    /// The file, as the user named it (relative to the spec file's folder
    /// joined to the spec file's path).
    pub path: String,
    /// 1-based line and column, where the problem has one.
    pub position: Option<(usize, usize)>,
}

impl SourceLocation {
    /// A location with no line: the file as a whole.
    pub fn file(path: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            position: None,
        }
    }

    /// The location of the first occurrence of `needle` in `text`, or of the
    /// file as a whole when it does not occur.
    pub fn find(path: impl Into<String>, text: &str, needle: &str) -> Self {
        Self {
            path: path.into(),
            position: find_position(text, needle),
        }
    }
}

impl fmt::Display for SourceLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.position {
            Some((line, col)) => write!(f, "{}:{}:{}", self.path, line, col),
            None => write!(f, "{}", self.path),
        }
    }
}

/// 1-based line and column of the first occurrence of `needle` in `text`.
pub fn find_position(text: &str, needle: &str) -> Option<(usize, usize)> {
    find_nth_position(text, needle, 0)
}

/// 1-based line and column of occurrence `n` (0-based) of `needle` in `text`,
/// not counting occurrences in `//` comments.
pub fn find_nth_position(text: &str, needle: &str, n: usize) -> Option<(usize, usize)> {
    if needle.is_empty() {
        return None;
    }
    let in_comment = |at: usize| {
        let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
        let mut in_string = false;
        let mut prev = ' ';
        for c in text[line_start..at].chars() {
            match c {
                '"' if prev != '\\' => in_string = !in_string,
                '/' if prev == '/' && !in_string => return true,
                _ => {}
            }
            prev = c;
        }
        false
    };
    let (at, _) = text
        .match_indices(needle)
        .filter(|(at, _)| !in_comment(*at))
        .nth(n)?;
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    Some((line, col))
}

/// Anything that can go wrong reading an animal's part files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FaunaError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system or asset source said.
        message: String,
    },
    /// The file is not valid RON or does not have the expected shape.
    #[error("{path}:{}:{}: {}", .error.span.start.line, .error.span.start.col, .error.code)]
    Syntax {
        /// The file.
        path: String,
        /// RON's error, with its position.
        #[source]
        error: Box<ron::error::SpannedError>,
    },
    /// The file parsed but its content is wrong (an unknown name, a cycle, a
    /// bad number...).
    #[error("{location}: {problem}")]
    Invalid {
        /// Where.
        location: SourceLocation,
        /// What.
        problem: Problem,
    },
}

impl FaunaError {
    /// The file the error is about.
    pub fn path(&self) -> &str {
        match self {
            FaunaError::Io { path, .. } | FaunaError::Syntax { path, .. } => path,
            FaunaError::Invalid { location, .. } => &location.path,
        }
    }

    /// 1-based line and column, where known.
    pub fn position(&self) -> Option<(usize, usize)> {
        match self {
            FaunaError::Io { .. } => None,
            FaunaError::Syntax { error, .. } => Some((error.span.start.line, error.span.start.col)),
            FaunaError::Invalid { location, .. } => location.position,
        }
    }

    /// The semantic problem, for `Invalid` errors.
    pub fn problem(&self) -> Option<&Problem> {
        match self {
            FaunaError::Invalid { problem, .. } => Some(problem),
            _ => None,
        }
    }
}

/// What is wrong in a part file that parsed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    /// A segment name that the tree file does not define.
    #[error("unknown segment \"{0}\"")]
    UnknownSegment(String),
    /// A joint name that is not a non-root segment of the tree.
    #[error("unknown joint \"{0}\" (a joint is named by its distal segment; the root has none)")]
    UnknownJoint(String),
    /// Two entries of one kind with the same name.
    #[error("{kind} \"{name}\" is defined twice")]
    Duplicate {
        /// "segment", "bone", ...
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// Following parents from this segment comes back to it.
    #[error("the tree has a cycle through segment \"{0}\"")]
    Cycle(String),
    /// More than one segment has no parent.
    #[error("the tree has a second root \"{second}\" (the first is \"{first}\"); give it a parent")]
    SecondRoot {
        /// The first parentless segment.
        first: String,
        /// Another parentless segment.
        second: String,
    },
    /// No segment, or no parentless segment.
    #[error("the tree has no root segment")]
    NoRoot,
    /// A muscle must cross at least one joint, from proximal to distal.
    #[error(
        "muscle \"{muscle}\": insertion segment \"{insertion}\" is not distal to origin segment \"{origin}\""
    )]
    NotDistal {
        /// The muscle.
        muscle: String,
        /// Its origin segment.
        origin: String,
        /// Its insertion segment.
        insertion: String,
    },
    /// A length that must be at least [`crate::ellipsoid::MIN_AXIS`] and at
    /// most [`crate::parts::MAX_COORDINATE`] is not.
    #[error("{what} must be finite and between 1e-5 and 1e4, got {}", show(*.value))]
    NotPositive {
        /// Which number, e.g. `bone "femur" ellipsoid 2 axes`.
        what: String,
        /// The value given.
        value: f32,
    },
    /// A coordinate or angle that must be finite is not, or is beyond
    /// [`crate::parts::MAX_COORDINATE`].
    #[error("{what} must be finite and within ±10 km (±1e4), got {}", show(*.value))]
    NotFinite {
        /// Which number.
        what: String,
        /// The value given.
        value: f32,
    },
    /// A segment of the tree has no entry in the geometry file.
    #[error("segment \"{0}\" has no entry in the geometry file")]
    MissingGeometry(String),
    /// A default bone or muscle needs a segment length, and it is zero.
    #[error(
        "segment \"{0}\" has zero length (no child joints and no `tip`): give it a `tip` in the geometry file"
    )]
    ZeroLength(String),
    /// A muscle's origin and insertion coincide in the rest pose.
    #[error("muscle \"{0}\": origin and insertion coincide in the rest pose")]
    ZeroLengthMuscle(String),
    /// A bone is three ellipsoids (§2.2).
    #[error("bone \"{bone}\" must have exactly 3 ellipsoids, it has {count}")]
    BoneEllipsoids {
        /// The bone.
        bone: String,
        /// How many it has.
        count: usize,
    },
    /// A muscle's shape proportions (eq. 1–3) must sum to 1.
    #[error("muscle \"{muscle}\": shape proportions must sum to 1, they sum to {sum}")]
    ProportionsSum {
        /// The muscle.
        muscle: String,
        /// What they sum to.
        sum: f32,
    },
    /// A clip's key times must be finite, non-negative and increasing.
    #[error(
        "clip \"{clip}\": key times must be finite, non-negative and increasing; got {time} after {after}"
    )]
    KeyTime {
        /// The clip.
        clip: String,
        /// The key's time.
        time: f32,
        /// The time of the key before it (−∞ for the first).
        after: f32,
    },
    /// A key later than a clip may last ([`crate::animation::MAX_CLIP_SECONDS`]).
    #[error("clip \"{clip}\": a key at {time:e} s (a clip lasts at most {max} s)")]
    KeyTooLate {
        /// The clip.
        clip: String,
        /// The key's time.
        time: f32,
        /// The longest a clip may last, in seconds.
        max: f32,
    },
    /// A clip with no keys.
    #[error("clip \"{0}\" has no keys")]
    NoKeys(String),
    /// A muscle's activation in a clip key must be between 0 and 1.
    #[error("clip \"{clip}\" muscle \"{muscle}\": activation must be between 0 and 1, got {value}")]
    Activation {
        /// The clip.
        clip: String,
        /// The muscle.
        muscle: String,
        /// The activation given.
        value: f32,
    },
    /// A clip keys a muscle its anatomy does not have (or was read without
    /// an anatomy).
    #[error("clip \"{clip}\": unknown muscle \"{muscle}\"{}", if *.anatomy { "" } else { " (read without its anatomy)" })]
    UnknownMuscle {
        /// The clip.
        clip: String,
        /// The muscle named.
        muscle: String,
        /// Whether the clip was read with an anatomy to find it in.
        anatomy: bool,
    },
    /// The skin's parameters cannot grow a skin.
    #[error(transparent)]
    Skin(#[from] crate::skin::SkinError),
    /// A baked skin file that cannot be read.
    #[error(transparent)]
    Baked(#[from] crate::skin::bake::BakeError),
    /// A part file that is not UTF-8 text.
    #[error("not UTF-8 text: byte 0x{byte:02x} is not a character")]
    NotUtf8 {
        /// The first byte that is not part of a character.
        byte: u8,
    },
    /// A chain of `base` files that loops or is too deep.
    #[error("its chain of base files loops or is deeper than {max} (at {at})")]
    BaseChain {
        /// The base file the chain was at.
        at: String,
        /// The deepest chain allowed.
        max: usize,
    },
    /// A model a part file names cannot be used.
    #[error("{path}: {why}")]
    Model {
        /// The model's path.
        path: String,
        /// What is wrong with it.
        why: String,
    },
    /// Something this build of the crate leaves out (a cargo feature).
    #[error("{what}: build bevy_fauna with the `{feature}` feature")]
    NeedsFeature {
        /// What needs it.
        what: &'static str,
        /// The feature.
        feature: &'static str,
    },
    /// Any other rule a value breaks.
    #[error("{0}")]
    Other(String),
}

/// A number as a user would write it: huge and tiny ones in exponent form.
fn show(v: f32) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Shorthand for the `Result` of part-file operations.
pub type Result<T, E = FaunaError> = std::result::Result<T, E>;
