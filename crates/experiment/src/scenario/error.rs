//! Errors of scenario files: where (file, dotted key, 1-based line) and what, with the typed
//! error of the crate that rejected a value.

/// The typed error of the crate whose constructor rejected a value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CrateError {
    /// `control` (controller settings, costs, funnels, CARE, …).
    #[error(transparent)]
    Control(#[from] control::Error),
    /// `dynamics` (plant parameters, references).
    #[error(transparent)]
    Dynamics(#[from] dynamics::Error),
    /// `critic` (bases).
    #[error(transparent)]
    Critic(#[from] critic::Error),
    /// `sim` (integration settings).
    #[error(transparent)]
    Sim(#[from] sim::Error),
}

/// What is wrong with a scenario file. Every variant names the file and the key; `line` is
/// the 1-based line of the key (or of the table that lacks it), `None` for a scenario built in
/// code rather than read from text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The text is not TOML.
    #[error("{file}:{line}:{column}: TOML syntax error: {message}")]
    Syntax {
        /// File name.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A key the schema does not know.
    #[error("{}: unknown key `{key}`", at(file, *.line))]
    UnknownKey {
        /// File name.
        file: String,
        /// Dotted key (array elements 1-based).
        key: String,
        /// 1-based line of the key.
        line: Option<usize>,
    },
    /// A quoted key whose name holds a dot (`"run.horizon" = 5`): TOML reads it as one key of
    /// that name, unknown, not as the path it looks like.
    #[error("{}: unknown key `\"{key}\"`: a quoted key is one key whose name holds a dot, not the path `{key}`; write it unquoted (`{key} = …`) or inside its table", at(file, *.line))]
    QuotedKey {
        /// File name.
        file: String,
        /// The key's name, with its dots.
        key: String,
        /// 1-based line of the key.
        line: Option<usize>,
    },
    /// A required key is absent.
    #[error("{}: missing key `{key}`", at(file, *.line))]
    MissingKey {
        /// File name.
        file: String,
        /// Dotted key that is required.
        key: String,
        /// 1-based line of the table that lacks it.
        line: Option<usize>,
    },
    /// A value of the wrong type or shape, or out of the scenario's own domain.
    #[error("{}: invalid value for `{key}`: {message}", at(file, *.line))]
    InvalidValue {
        /// File name.
        file: String,
        /// Dotted key.
        key: String,
        /// 1-based line.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A value rejected by a crate's constructor, with that crate's typed error.
    #[error("{}: `{key}`: {error}", at(file, *.line))]
    Rejected {
        /// File name.
        file: String,
        /// Dotted key of the setting the crate rejected (`controller.cost.rho.3.rho_0`), or of
        /// the section that was being built (`controller`, `plant`, `run`, …) when the error
        /// names no setting of the file.
        key: String,
        /// 1-based line of that key.
        line: Option<usize>,
        /// The crate's error (boxed: it is large, and errors are cold).
        error: Box<CrateError>,
    },
    /// The file could not be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// File name.
        file: String,
        /// The OS message.
        message: String,
    },
}

/// `file:line`, or `file` alone where there is no line (a scenario built in code, a value
/// given by `--set`, whose "file" is the option itself).
fn at(file: &str, line: Option<usize>) -> String {
    line.map_or_else(|| file.to_string(), |l| format!("{file}:{l}"))
}

// `key` and `line` are the accessors the tests (and callers that report errors
// structurally) use.
#[allow(dead_code)]
impl ScenarioError {
    /// The dotted key the error is about (`None` for syntax and I/O errors).
    #[must_use]
    pub fn key(&self) -> Option<&str> {
        match self {
            ScenarioError::UnknownKey { key, .. }
            | ScenarioError::QuotedKey { key, .. }
            | ScenarioError::MissingKey { key, .. }
            | ScenarioError::InvalidValue { key, .. }
            | ScenarioError::Rejected { key, .. } => Some(key),
            ScenarioError::Syntax { .. } | ScenarioError::Io { .. } => None,
        }
    }

    /// Places the error at `file` and `line` (where the key really is, or the `--set` that
    /// gave its value).
    #[must_use]
    pub fn relocated(mut self, to_file: &str, to_line: Option<usize>) -> Self {
        match &mut self {
            ScenarioError::UnknownKey { file, line, .. }
            | ScenarioError::QuotedKey { file, line, .. }
            | ScenarioError::MissingKey { file, line, .. }
            | ScenarioError::InvalidValue { file, line, .. }
            | ScenarioError::Rejected { file, line, .. } => {
                *file = to_file.to_string();
                *line = to_line;
            }
            ScenarioError::Syntax { .. } | ScenarioError::Io { .. } => {}
        }
        self
    }

    /// The 1-based line, when known.
    #[must_use]
    pub fn line(&self) -> Option<usize> {
        match self {
            ScenarioError::Syntax { line, .. } => Some(*line),
            ScenarioError::UnknownKey { line, .. }
            | ScenarioError::QuotedKey { line, .. }
            | ScenarioError::MissingKey { line, .. }
            | ScenarioError::InvalidValue { line, .. }
            | ScenarioError::Rejected { line, .. } => *line,
            ScenarioError::Io { .. } => None,
        }
    }
}
