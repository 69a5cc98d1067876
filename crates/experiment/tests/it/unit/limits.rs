use experiment::limits::*;

/// `RAYON_NUM_THREADS` is bounded: 100,000 threads exhausted the machine.
#[test]
fn the_thread_count_is_bounded() {
    assert_eq!(thread_count(Some("3")), Ok(3));
    assert_eq!(thread_count(Some(" 1024 ")), Ok(1024));
    assert!(thread_count(Some("0")).is_ok_and(|n| n >= 1));
    assert!(thread_count(None).is_ok_and(|n| n >= 1));
    let e = thread_count(Some("100000")).expect_err("too many");
    assert!(
        e.contains("RAYON_NUM_THREADS=100000") && e.contains("1024"),
        "{e}"
    );
    assert!(thread_count(Some("many")).is_err());
    assert!(thread_count(Some("-1")).is_err());
}

/// Reads stop at the limit, whatever the source claims its size is.
#[test]
fn reads_are_bounded() {
    assert_eq!(read_limited(&b"abc"[..], 3).expect("fits"), "abc");
    assert!(matches!(
        read_limited(&b"abcd"[..], 3),
        Err(Limited::TooBig(4))
    ));
    assert!(matches!(
        read_limited(std::io::repeat(0), 1000),
        Err(Limited::TooBig(1001))
    ));
    assert!(
        matches!(read_limited(&[0xff_u8, 0xfe][..], 10), Err(Limited::Io(m)) if m.contains("UTF-8"))
    );
}

#[test]
fn keys_and_runs_are_bounded() {
    assert!(check_key("controller.cost.alpha.1").is_ok());
    let deep = vec!["a"; 20_000].join(".");
    let e = check_key(&deep).expect_err("too long");
    assert!(e.contains("limit is 512"), "{e}");
    let many = vec!["a"; 40].join(".");
    assert!(check_key(&many)
        .expect_err("too deep")
        .contains("limit is 32"));
    assert_eq!(check_runs(&[10, 10], 3), Ok(300));
    assert_eq!(check_runs(&[], 1), Ok(1));
    assert!(check_runs(&[1_000_000_000], 1).is_err());
    assert!(check_runs(&[usize::MAX, 2], 2).is_err(), "overflow");
    // 100 s at 1 ms with 23 weights: 100 000 steps x 8 B x 26 = 20.8 MB, and 10 001 rows
    // x (8 B x 47 + 6 x 24 B) = 5.2 MB.
    let b = run_bytes(1e5, 10_001.0, 23);
    assert!((b - 26_000_520.0).abs() < 1e-6, "{b}");
}
