use experiment::suite::*;

/// The names are the command line's and the folders' as they were: every name reads back
/// to its suite, the list is in run order, and no two suites share a name.
#[test]
fn every_name_reads_back_to_its_suite() {
    for s in Suite::ALL {
        assert_eq!(s.to_string().parse::<Suite>(), Ok(s));
    }
    assert_eq!(
        Suite::NAMES.join(" "),
        "otcp-paper pp-paper otcp pp pp-robust pp-converged pp-learned baseline-feedforward \
         baseline-lqr baseline-lqr-pp baseline-ctpd baseline-ppc baseline-nmpc baseline-cbf \
         baseline-optimal known-lqr robustness plants"
    );
    let unique: std::collections::BTreeSet<&str> = Suite::NAMES.into_iter().collect();
    assert_eq!(unique.len(), Suite::ALL.len());
}

/// An unknown name is refused with the valid ones listed; a near miss is not accepted.
#[test]
fn an_unknown_name_is_refused_listing_the_suites() {
    for bad in ["ppp", "PP", "pp ", "baseline_lqr", ""] {
        let e = bad.parse::<Suite>().expect_err(bad).to_string();
        assert!(e.starts_with(&format!("unknown suite `{bad}`")), "{e}");
        assert!(e.ends_with(&Suite::NAMES.join(", ")), "{e}");
    }
}
