//! The suites of the reproduction (SPEC §7) by name: [`Suite`]. Its [`Display`] and
//! [`FromStr`] forms are the names the command line takes (`--suite NAME`), the folders of
//! `DIR/` and `REPORT.md` write, so code matches on a variant and a misspelt name is a compile
//! error, not a suite that silently never runs.
//!
//! [`Display`]: std::fmt::Display

use std::fmt;
use std::str::FromStr;

/// One suite of `cargo xtask reproduce`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Suite {
    /// `otcp-paper`: the quadratic-cost learner with the paper's literal settings.
    OtcpPaper,
    /// `pp-paper`: the prescribed-performance learner with the paper's literal settings.
    PpPaper,
    /// `otcp`: the quadratic-cost learner, working configuration (SPEC §10).
    Otcp,
    /// `pp`: the prescribed-performance learner, working configuration (SPEC §10).
    Pp,
    /// `pp-robust`: `pp` with online identification and the funnel guard.
    PpRobust,
    /// `pp-converged`: the configuration that converges, with the tried configurations.
    PpConverged,
    /// `pp-learned`: policy iteration with evaluated switches.
    PpLearned,
    /// `baseline-feedforward`: `u = nu`.
    BaselineFeedforward,
    /// `baseline-lqr`: the fixed projected-LQR critic.
    BaselineLqr,
    /// `baseline-lqr-pp`: the fixed LQR critic designed for the PP cost.
    BaselineLqrPp,
    /// `baseline-ctpd`: computed torque + PD.
    BaselineCtpd,
    /// `baseline-ppc`: model-free PPC.
    BaselinePpc,
    /// `baseline-nmpc`: NMPC of the PP cost.
    BaselineNmpc,
    /// `baseline-cbf`: the LQR-PP critic behind a CBF-QP filter.
    BaselineCbf,
    /// `baseline-optimal`: the optimum `J*` of the PP cost (SPEC §15).
    BaselineOptimal,
    /// `known-lqr`: the known answers (SPEC §8).
    KnownLqr,
    /// `robustness`: the Monte Carlo study (SPEC §11).
    Robustness,
    /// `plants`: the shipped plant scenarios (SPEC §16).
    Plants,
}

impl Suite {
    /// Every suite, in the order the reproduction runs and lists them.
    pub const ALL: [Suite; 18] = [
        Suite::OtcpPaper,
        Suite::PpPaper,
        Suite::Otcp,
        Suite::Pp,
        Suite::PpRobust,
        Suite::PpConverged,
        Suite::PpLearned,
        Suite::BaselineFeedforward,
        Suite::BaselineLqr,
        Suite::BaselineLqrPp,
        Suite::BaselineCtpd,
        Suite::BaselinePpc,
        Suite::BaselineNmpc,
        Suite::BaselineCbf,
        Suite::BaselineOptimal,
        Suite::KnownLqr,
        Suite::Robustness,
        Suite::Plants,
    ];

    /// The suite's name (`--suite NAME`, its folder `DIR/NAME/`).
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Suite::OtcpPaper => "otcp-paper",
            Suite::PpPaper => "pp-paper",
            Suite::Otcp => "otcp",
            Suite::Pp => "pp",
            Suite::PpRobust => "pp-robust",
            Suite::PpConverged => "pp-converged",
            Suite::PpLearned => "pp-learned",
            Suite::BaselineFeedforward => "baseline-feedforward",
            Suite::BaselineLqr => "baseline-lqr",
            Suite::BaselineLqrPp => "baseline-lqr-pp",
            Suite::BaselineCtpd => "baseline-ctpd",
            Suite::BaselinePpc => "baseline-ppc",
            Suite::BaselineNmpc => "baseline-nmpc",
            Suite::BaselineCbf => "baseline-cbf",
            Suite::BaselineOptimal => "baseline-optimal",
            Suite::KnownLqr => "known-lqr",
            Suite::Robustness => "robustness",
            Suite::Plants => "plants",
        }
    }

    /// Every suite's name, in [`Suite::ALL`]'s order.
    pub const NAMES: [&'static str; 18] = {
        let mut names = [""; 18];
        let mut i = 0;
        while i < names.len() {
            names[i] = Suite::ALL[i].as_str();
            i += 1;
        }
        names
    };
}

impl fmt::Display for Suite {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is none of the suites'.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownSuite(pub String);

impl fmt::Display for UnknownSuite {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown suite `{}`; known suites: {}",
            self.0,
            Suite::NAMES.join(", ")
        )
    }
}

impl std::error::Error for UnknownSuite {}

impl FromStr for Suite {
    type Err = UnknownSuite;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Suite::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownSuite(s.to_string()))
    }
}
