use experiment::progress::*;

#[test]
fn collected_notes_are_kept_in_order_once_each_and_not_printed() {
    let (pb, notes) = ProgressBar::collecting();
    for m in ["b", "a", "b", "c", "a"] {
        pb.note(m);
    }
    pb.set_length(3);
    pb.inc(1);
    assert_eq!(notes.take(), vec!["b", "a", "c"]);
    assert!(notes.take().is_empty());
    let clone = pb.clone();
    std::thread::spawn(move || clone.note("from a thread"))
        .join()
        .expect("the thread");
    assert_eq!(notes.take(), vec!["from a thread"]);
}
